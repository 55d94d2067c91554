//! The evaluation against its definition: each output is the dot product of its coefficient
//! row with the input's features summed in eight lanes, to the bit, whichever clone of the
//! products the CPU runs, whatever the number of inputs taken at once and the outputs each
//! wants.

use functional_link::{Basis, Model, Term};
use nalgebra::DMatrix;

/// Three smooth inputs and two factor inputs, degree 8: 990 features, more than one block of
/// the dot products and not a whole number of their lanes.
fn model(outputs: usize) -> Model {
    let basis = Basis {
        input_low: vec![-0.3, 0.1, -1.1, -0.5, -1.0],
        input_high: vec![0.3, 0.7, -0.5, 0.5, 1.0],
        smooth: vec![0, 1, 2],
        terms: vec![
            Term {
                factors: vec![],
                degree: 8,
            },
            Term {
                factors: vec![vec![3, 4]],
                degree: 8,
            },
            Term {
                factors: vec![vec![3, 4], vec![3, 4]],
                degree: 8,
            },
        ],
    };
    let n = basis.feature_count().unwrap();
    assert_eq!((n, n % 8), (990, 6));
    // Coefficients of both signs and many magnitudes, as a fit's are.
    let coefficients = DMatrix::from_fn(outputs, n, |j, i| {
        let x = ((i * 7919 + j * 104_729) % 1000) as f64 / 1000.0;
        (x - 0.5) * 10f64.powi((i % 7) as i32 - 3)
    });
    Model::new(basis, coefficients).unwrap()
}

fn input(k: usize) -> Vec<f64> {
    let t = k as f64 + 1.0;
    vec![
        0.25 * (0.7 * t).sin(),
        0.4 + 0.25 * (1.3 * t).cos(),
        -0.8 + 0.2 * (0.9 * t).sin(),
        0.45 * (2.1 * t).cos(),
        0.9 * (0.4 * t).sin(),
    ]
}

/// The dot product as the evaluation defines it: product i into lane i mod 8 over the whole
/// chunks of eight, in order; the lanes added in order; then the products after the last
/// whole chunk, added in order.
fn in_lanes(row: &[f64], features: &[f64]) -> f64 {
    let whole = row.len() / 8 * 8;
    let mut lanes = [0.0f64; 8];
    for i in 0..whole {
        lanes[i % 8] += row[i] * features[i];
    }
    let tail: f64 = (whole..row.len()).map(|i| row[i] * features[i]).sum();
    lanes.iter().sum::<f64>() + tail
}

#[test]
fn each_output_is_the_bits_of_its_rows_dot_product_in_lanes_alone_or_together() {
    let model = model(5);
    let inputs: Vec<Vec<f64>> = (0..4).map(input).collect();
    let lengths = [5, 5, 3, 1];
    let mut together = [[f64::NAN; 5]; 4];
    {
        let mut ws = model.workspace(4);
        let points: Vec<&[f64]> = inputs.iter().map(|x| &x[..]).collect();
        let mut views: Vec<&mut [f64]> = together
            .iter_mut()
            .zip(lengths)
            .map(|(o, len)| &mut o[..len])
            .collect();
        model.evaluate(&mut ws, &points, &mut views).unwrap();
    }
    let mut ws = model.workspace(1);
    let mut features = vec![0.0; model.feature_count()];
    for (k, x) in inputs.iter().enumerate() {
        let mut alone = [0.0; 5];
        model.evaluate(&mut ws, &[x], &mut [&mut alone]).unwrap();
        model.features(&mut ws, x, &mut features);
        for (j, row) in model.coefficient_rows().enumerate() {
            let want = in_lanes(row, &features).to_bits();
            assert_eq!(alone[j].to_bits(), want, "input {k} alone, output {j}");
            if j < lengths[k] {
                assert_eq!(
                    together[k][j].to_bits(),
                    want,
                    "input {k} together, output {j}"
                );
            } else {
                assert!(together[k][j].is_nan(), "input {k} did not want output {j}");
            }
        }
    }
}
