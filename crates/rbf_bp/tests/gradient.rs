//! The analytic gradient of the SSE (31) against finite differences of the
//! forward pass, for every parameter of every group.

mod common;

use rbf_bp::{train, Architecture, Network, ParameterGroup, Samples, TrainingConfig};

/// `E` after setting one parameter to `value`.
fn sse_with(
    network: &mut Network,
    group: ParameterGroup,
    index: usize,
    value: f64,
    samples: &Samples,
) -> f64 {
    let saved = network.parameters_mut(group)[index];
    network.parameters_mut(group)[index] = value;
    let sse = network.sse(samples).expect("valid samples");
    network.parameters_mut(group)[index] = saved;
    sse
}

/// Central difference with one Richardson extrapolation step: the O(h²) terms
/// cancel, so the remaining truncation error is O(h⁴) ~ 1e-12 at h = 1e-3,
/// well below the 1e-6 relative tolerance, while the rounding error
/// (~1e-16 · E / h) stays around 1e-13.
fn finite_difference(
    network: &mut Network,
    group: ParameterGroup,
    index: usize,
    samples: &Samples,
) -> f64 {
    let centre = network.parameters().group(group)[index];
    let mut central = |step: f64| {
        (sse_with(network, group, index, centre + step, samples)
            - sse_with(network, group, index, centre - step, samples))
            / (2.0 * step)
    };
    let step = 1e-3;
    let coarse = central(step);
    let fine = central(step / 2.0);
    (4.0 * fine - coarse) / 3.0
}

fn check_every_parameter(network: &mut Network, samples: &Samples) {
    let (_, gradient) = network.sse_gradient(samples).expect("valid samples");
    for group in ParameterGroup::ALL {
        let analytic = gradient.group(group).to_vec();
        assert_eq!(analytic.len(), network.parameters().group(group).len());
        for (index, &exact) in analytic.iter().enumerate() {
            let numeric = finite_difference(network, group, index, samples);
            // Relative 1e-6, with an absolute floor for components that
            // vanish (|∂E/∂w| elsewhere is 1e-4 .. 1).
            let tolerance = 1e-6 * exact.abs().max(numeric.abs()) + 1e-11;
            assert!(
                (exact - numeric).abs() <= tolerance,
                "{}[{index}]: analytic {exact:e}, finite difference {numeric:e}",
                group.name()
            );
        }
    }
}

#[test]
fn analytic_gradient_matches_finite_differences_for_every_group() {
    let samples = common::random_samples(40, 11);
    let architecture = Architecture {
        inputs: 3,
        rbf_units: 6,
        hidden_units: 5,
        outputs: 2,
    };
    // A few epochs move every group (biases included) away from its
    // initial value, so no component is trivially zero.
    let config = TrainingConfig {
        max_epochs: 25,
        target_sse: 0.0,
        ..TrainingConfig::default()
    };
    let mut network = train(architecture, &samples, &config, |_, _| {})
        .expect("training runs")
        .network;
    assert!(network
        .parameters()
        .group(ParameterGroup::HiddenBiases)
        .iter()
        .all(|&bias| bias != 0.0));
    check_every_parameter(&mut network, &samples);
}

#[test]
fn analytic_gradient_matches_finite_differences_with_one_kernel_and_one_output() {
    let mut samples = Samples::new(1, 1).expect("valid dimensions");
    for step in 0..15 {
        let x = f64::from(step) * 0.2;
        samples
            .push(&[x], &[(2.0 * x).sin()])
            .expect("finite sample");
    }
    let architecture = Architecture {
        inputs: 1,
        rbf_units: 1,
        hidden_units: 1,
        outputs: 1,
    };
    let config = TrainingConfig {
        max_epochs: 5,
        target_sse: 0.0,
        ..TrainingConfig::default()
    };
    let mut network = train(architecture, &samples, &config, |_, _| {})
        .expect("training runs")
        .network;
    check_every_parameter(&mut network, &samples);
}

#[test]
fn gradient_sse_equals_forward_sse() {
    let samples = common::random_samples(20, 5);
    let architecture = Architecture {
        inputs: 3,
        rbf_units: 4,
        hidden_units: 3,
        outputs: 2,
    };
    let config = TrainingConfig {
        max_epochs: 3,
        target_sse: 0.0,
        ..TrainingConfig::default()
    };
    let network = train(architecture, &samples, &config, |_, _| {})
        .expect("training runs")
        .network;
    let (sse_from_gradient, _) = network.sse_gradient(&samples).expect("valid samples");
    let sse = network.sse(&samples).expect("valid samples");
    assert!(
        (sse_from_gradient - sse).abs() <= 1e-14 * sse,
        "{sse_from_gradient} vs {sse}"
    );
}
