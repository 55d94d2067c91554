//! Training (Steps 1-8): convergence and generalisation on a known smooth
//! function, bit-for-bit reproducibility, the stopping rules, and refusals.

mod common;

use rbf_bp::{train, Architecture, Error, Samples, TrainingConfig};

const ARCHITECTURE: Architecture = Architecture {
    inputs: 2,
    rbf_units: 25,
    hidden_units: 12,
    outputs: 2,
};

#[test]
fn learns_a_smooth_function_and_generalises_to_held_out_points() {
    // 11 × 11 grid on [-1.5, 1.5]², held out: the 10 × 10 cell midpoints.
    let training_set = common::grid_samples(11, -1.5, 0.3);
    let held_out = common::grid_samples(10, -1.35, 0.3);
    let config = TrainingConfig {
        seed: 7,
        max_epochs: 3_000,
        target_sse: 1e-3,
        learning_rate: 1.0,
        momentum: 0.9,
        batch_size: Some(8),
        ..TrainingConfig::default()
    };
    let trained = train(ARCHITECTURE, &training_set, &config, |_, _| {}).expect("training runs");
    assert!(trained.report.converged, "{:?}", trained.report);
    assert!(trained.report.final_sse <= config.target_sse);
    assert!(trained.report.initial_sse > 100.0 * trained.report.final_sse);

    // The truth is the analytic function itself. y1 spans [-1, 1] and y2
    // spans [-2.25, 2.25]; SSE 1e-3 corresponds to an RMS error of about 0.4 %
    // of each span, and a held-out point may be off by a few times that.
    let evaluation = trained.network.evaluate(&held_out).expect("valid samples");
    assert!(evaluation.rms_error[0] < 0.02, "{evaluation:?}");
    assert!(evaluation.rms_error[1] < 0.04, "{evaluation:?}");
    assert!(evaluation.max_abs_error[0] < 0.05, "{evaluation:?}");
    assert!(evaluation.max_abs_error[1] < 0.15, "{evaluation:?}");

    // Evaluate by hand through `forward` at one interior point as well.
    let mut workspace = trained.network.workspace();
    let mut output = [0.0; 2];
    trained
        .network
        .forward(&mut workspace, &[0.45, -0.75], &mut output)
        .expect("valid lengths");
    let truth = common::smooth_function(0.45, -0.75);
    assert!(
        (output[0] - truth[0]).abs() < 0.05 && (output[1] - truth[1]).abs() < 0.15,
        "{output:?} vs {truth:?}"
    );
}

fn short_config(seed: u64) -> TrainingConfig {
    TrainingConfig {
        seed,
        max_epochs: 40,
        target_sse: 0.0,
        ..TrainingConfig::default()
    }
}

#[test]
fn the_same_seed_gives_bit_identical_weights_and_another_seed_does_not() {
    let samples = common::grid_samples(7, -1.5, 0.5);
    let architecture = Architecture {
        rbf_units: 9,
        hidden_units: 6,
        ..ARCHITECTURE
    };
    let first = train(architecture, &samples, &short_config(42), |_, _| {}).expect("training runs");
    let second =
        train(architecture, &samples, &short_config(42), |_, _| {}).expect("training runs");
    let other = train(architecture, &samples, &short_config(43), |_, _| {}).expect("training runs");

    assert_eq!(
        common::parameter_bits(&first.network),
        common::parameter_bits(&second.network)
    );
    assert_eq!(
        first.report.final_sse.to_bits(),
        second.report.final_sse.to_bits()
    );
    assert_eq!(first.network, second.network);
    assert_ne!(
        common::parameter_bits(&first.network),
        common::parameter_bits(&other.network)
    );
}

#[test]
fn a_falling_learning_rate_is_reproducible_and_settles_lower_than_a_constant_one() {
    let samples = common::grid_samples(7, -1.5, 0.5);
    let architecture = Architecture {
        rbf_units: 9,
        hidden_units: 6,
        ..ARCHITECTURE
    };
    let config = |fraction| TrainingConfig {
        max_epochs: 400,
        target_sse: 0.0,
        learning_rate: 2.0,
        final_learning_rate_fraction: fraction,
        ..TrainingConfig::default()
    };
    let constant = train(architecture, &samples, &config(1.0), |_, _| {}).expect("training runs");
    let falling = train(architecture, &samples, &config(0.05), |_, _| {}).expect("training runs");
    let again = train(architecture, &samples, &config(0.05), |_, _| {}).expect("training runs");
    assert_eq!(
        common::parameter_bits(&falling.network),
        common::parameter_bits(&again.network)
    );
    assert_ne!(
        common::parameter_bits(&falling.network),
        common::parameter_bits(&constant.network)
    );
    assert!(
        falling.report.final_sse < constant.report.final_sse,
        "falling {} vs constant {}",
        falling.report.final_sse,
        constant.report.final_sse
    );
}

#[test]
fn full_batch_training_is_reproducible_and_descends() {
    let samples = common::grid_samples(6, -1.0, 0.4);
    let architecture = Architecture {
        rbf_units: 8,
        hidden_units: 5,
        ..ARCHITECTURE
    };
    let config = TrainingConfig {
        batch_size: None,
        learning_rate: 2.0,
        momentum: 0.5,
        ..short_config(3)
    };
    let mut history = Vec::new();
    let first = train(architecture, &samples, &config, |epoch, sse| {
        history.push((epoch, sse))
    })
    .expect("training runs");
    let second = train(architecture, &samples, &config, |_, _| {}).expect("training runs");
    assert_eq!(
        common::parameter_bits(&first.network),
        common::parameter_bits(&second.network)
    );
    assert!(
        first.report.final_sse < 0.5 * first.report.initial_sse,
        "{:?}",
        first.report
    );
    let epochs: Vec<usize> = history.iter().map(|&(epoch, _)| epoch).collect();
    assert_eq!(epochs, (0..=config.max_epochs).collect::<Vec<_>>());
}

#[test]
fn progress_reports_every_epoch_and_the_final_sse_is_the_networks() {
    let samples = common::grid_samples(6, -1.0, 0.4);
    let mut history = Vec::new();
    let trained = train(ARCHITECTURE, &samples, &short_config(5), |epoch, sse| {
        history.push((epoch, sse))
    })
    .expect("training runs");
    assert_eq!(trained.report.epochs, 40);
    assert!(!trained.report.converged);
    assert_eq!(history.len(), 41);
    assert_eq!(history[0], (0, trained.report.initial_sse));
    assert_eq!(history[40], (40, trained.report.final_sse));
    // The SSE that training reports is exactly that of the returned network.
    let sse = trained.network.sse(&samples).expect("valid samples");
    assert_eq!(sse.to_bits(), trained.report.final_sse.to_bits());
}

#[test]
fn training_stops_as_soon_as_the_target_is_met() {
    let samples = common::grid_samples(6, -1.0, 0.4);
    let generous_target = TrainingConfig {
        target_sse: 0.5,
        max_epochs: 1_000,
        ..short_config(9)
    };
    let mut last_epoch = 0;
    let trained = train(ARCHITECTURE, &samples, &generous_target, |epoch, _| {
        last_epoch = epoch
    })
    .expect("training runs");
    assert!(trained.report.converged);
    assert!(trained.report.epochs < 1_000);
    assert_eq!(last_epoch, trained.report.epochs);

    let no_epochs = TrainingConfig {
        max_epochs: 0,
        ..short_config(9)
    };
    let untrained = train(ARCHITECTURE, &samples, &no_epochs, |_, _| {}).expect("training runs");
    assert_eq!(untrained.report.epochs, 0);
    assert_eq!(untrained.report.final_sse, untrained.report.initial_sse);
}

#[test]
fn refuses_bad_configuration_and_data_naming_the_parameter() {
    let samples = common::grid_samples(4, -1.0, 0.5);
    let cases: [(&str, TrainingConfig); 8] = [
        (
            "final_learning_rate_fraction",
            TrainingConfig {
                final_learning_rate_fraction: 0.0,
                ..TrainingConfig::default()
            },
        ),
        (
            "final_learning_rate_fraction",
            TrainingConfig {
                final_learning_rate_fraction: 1.5,
                ..TrainingConfig::default()
            },
        ),
        (
            "learning_rate",
            TrainingConfig {
                learning_rate: -1.0,
                ..TrainingConfig::default()
            },
        ),
        (
            "momentum",
            TrainingConfig {
                momentum: 1.0,
                ..TrainingConfig::default()
            },
        ),
        (
            "target_sse",
            TrainingConfig {
                target_sse: f64::NAN,
                ..TrainingConfig::default()
            },
        ),
        (
            "batch_size",
            TrainingConfig {
                batch_size: Some(0),
                ..TrainingConfig::default()
            },
        ),
        (
            "width_factor",
            TrainingConfig {
                width_factor: 0.0,
                ..TrainingConfig::default()
            },
        ),
        (
            "kmeans_max_iterations",
            TrainingConfig {
                kmeans_max_iterations: 0,
                ..TrainingConfig::default()
            },
        ),
    ];
    let small = Architecture {
        rbf_units: 4,
        hidden_units: 3,
        ..ARCHITECTURE
    };
    for (parameter, config) in cases {
        let message = train(small, &samples, &config, |_, _| {})
            .expect_err(parameter)
            .to_string();
        assert!(message.contains(parameter), "{message}");
    }

    let zero_hidden = Architecture {
        hidden_units: 0,
        ..small
    };
    let message = train(zero_hidden, &samples, &TrainingConfig::default(), |_, _| {})
        .expect_err("zero hidden units")
        .to_string();
    assert!(message.contains("hidden_units"), "{message}");

    // More kernels than distinct training inputs.
    let too_many_kernels = Architecture {
        rbf_units: 17,
        ..small
    };
    let error = train(
        too_many_kernels,
        &samples,
        &TrainingConfig::default(),
        |_, _| {},
    )
    .expect_err("17 > 16 points");
    assert!(matches!(error, Error::InvalidSamples(_)), "{error}");

    let wrong_shape = Samples::new(3, 2).expect("valid dimensions");
    assert!(matches!(
        train(small, &wrong_shape, &TrainingConfig::default(), |_, _| {}),
        Err(Error::InvalidSamples(_))
    ));
    let mut empty_ok_shape = Samples::new(2, 2).expect("valid dimensions");
    assert!(train(
        small,
        &empty_ok_shape,
        &TrainingConfig::default(),
        |_, _| {}
    )
    .is_err());
    assert!(empty_ok_shape
        .push(&[1.0, f64::INFINITY], &[0.0, 0.0])
        .is_err());
    assert!(empty_ok_shape.push(&[1.0], &[0.0, 0.0]).is_err());
}

#[test]
fn a_too_large_learning_rate_is_reported_as_divergence_or_stalls_finitely() {
    // Sigmoids bound every activation, so even a huge step cannot overflow;
    // the SSE must stay finite and training must not panic.
    let samples = common::grid_samples(5, -1.0, 0.5);
    let config = TrainingConfig {
        learning_rate: 1e6,
        ..short_config(1)
    };
    match train(
        Architecture {
            rbf_units: 5,
            hidden_units: 4,
            ..ARCHITECTURE
        },
        &samples,
        &config,
        |_, _| {},
    ) {
        Ok(trained) => assert!(trained.report.final_sse.is_finite()),
        Err(error) => assert!(matches!(error, Error::Diverged { .. }), "{error}"),
    }
}

#[test]
fn forward_refuses_wrong_lengths_and_foreign_workspaces() {
    let samples = common::grid_samples(4, -1.0, 0.5);
    let small = Architecture {
        rbf_units: 4,
        hidden_units: 3,
        ..ARCHITECTURE
    };
    let network = train(small, &samples, &short_config(1), |_, _| {})
        .expect("training runs")
        .network;
    let mut workspace = network.workspace();
    let mut output = [0.0; 2];
    assert!(matches!(
        network.forward(&mut workspace, &[0.0], &mut output),
        Err(Error::LengthMismatch {
            argument: "input",
            expected: 2,
            actual: 1
        })
    ));
    assert!(matches!(
        network.forward(&mut workspace, &[0.0, 0.0], &mut [0.0; 3]),
        Err(Error::LengthMismatch {
            argument: "output",
            expected: 2,
            actual: 3
        })
    ));
    let other = train(
        Architecture {
            hidden_units: 2,
            ..small
        },
        &samples,
        &short_config(1),
        |_, _| {},
    )
    .expect("training runs")
    .network;
    assert!(matches!(
        network.forward(&mut other.workspace(), &[0.0, 0.0], &mut output),
        Err(Error::WorkspaceMismatch)
    ));
    assert!(matches!(
        network.evaluate(&common::random_samples(3, 1)),
        Err(Error::InvalidSamples(_))
    ));
    // Inputs outside the training range extrapolate without NaN.
    network
        .forward(&mut workspace, &[1e6, -1e6], &mut output)
        .expect("valid lengths");
    assert!(output.iter().all(|value| value.is_finite()));
}

#[test]
fn samples_give_pairs_back_in_order_and_none_past_the_end() {
    let samples = common::grid_samples(2, 0.0, 1.0);
    assert_eq!(samples.len(), 4);
    assert_eq!(
        samples.get(3),
        Some((&[1.0, 1.0][..], &common::smooth_function(1.0, 1.0)[..]))
    );
    assert_eq!(samples.get(4), None);
    assert_eq!(samples.get(usize::MAX), None);
    assert_eq!(samples.iter().count(), 4);
    assert!(Samples::new(0, 1).is_err() && Samples::new(1, 0).is_err());
}
