//! Data sets and helpers shared by the integration tests.

#![allow(dead_code)] // each test binary uses a different subset

use rbf_bp::{Network, ParameterGroup, Samples, Xoshiro256StarStar};

/// The smooth test function y = [sin(x1) cos(x2), x1 x2].
pub fn smooth_function(x1: f64, x2: f64) -> [f64; 2] {
    [x1.sin() * x2.cos(), x1 * x2]
}

/// `smooth_function` on the `count × count` grid with the given first point and spacing.
pub fn grid_samples(count: usize, first: f64, spacing: f64) -> Samples {
    let mut samples = Samples::new(2, 2).expect("valid dimensions");
    for row in 0..count {
        for column in 0..count {
            let x1 = first + spacing * row as f64;
            let x2 = first + spacing * column as f64;
            samples
                .push(&[x1, x2], &smooth_function(x1, x2))
                .expect("finite sample");
        }
    }
    samples
}

/// Random inputs in [-1, 2]^3 with two smooth, non-polynomial targets.
pub fn random_samples(count: usize, seed: u64) -> Samples {
    let mut rng = Xoshiro256StarStar::from_seed(seed);
    let mut samples = Samples::new(3, 2).expect("valid dimensions");
    for _ in 0..count {
        let input = [
            rng.uniform(-1.0, 2.0),
            rng.uniform(-1.0, 2.0),
            rng.uniform(-1.0, 2.0),
        ];
        let target = [
            (input[0] + 0.5 * input[1]).tanh() + 0.1 * input[2],
            (input[1] * input[2]).cos() * 3.0 - 1.0,
        ];
        samples.push(&input, &target).expect("finite sample");
    }
    samples
}

/// Every parameter of `network` as raw bits, group by group.
pub fn parameter_bits(network: &Network) -> Vec<u64> {
    ParameterGroup::ALL
        .iter()
        .flat_map(|&group| {
            network
                .parameters()
                .group(group)
                .iter()
                .map(|value| value.to_bits())
        })
        .collect()
}
