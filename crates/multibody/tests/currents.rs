//! The amplifier lags are taken exactly: over a call with the command held, each current is
//! i(t) = c + (i(0) − c) e^(−t/τ), whatever the steps; and with the command changing at every
//! communication step, as a controller's does, the motion at the default tolerances stays
//! within 1e-5 (rad, m) of a run at tolerances four orders tighter, with either method.

use arm::ArmDescription;
use multibody::beam::CLAMPED_FREE;
use multibody::integrate::{Method, PlantState, StepInputs, Tolerances};
use multibody::kinematics::Placement;
use multibody::{ArmModel, ModelOptions, Solver};
use std::path::Path;

fn model(arm: &str) -> ArmModel {
    let description = ArmDescription::load(
        arm,
        Some(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../arm"))),
    )
    .unwrap();
    let options = ModelOptions {
        payload_mass: description.payload.mass,
        ..ModelOptions::default()
    };
    ArmModel::new(&description, options, &CLAMPED_FREE).unwrap()
}

fn start(model: &ArmModel) -> PlantState {
    let placement = Placement {
        joint_angle: vec![0.0, 0.4, 0.0, -0.8, 0.0, 0.0, 0.4, 0.0, 0.0],
        joint_rate: vec![0.05, 0.0, 0.0, -0.05, 0.0, 0.0, 0.0, 0.0, 0.0],
        ..Placement::default()
    };
    PlantState::new(&model.place(&placement).unwrap(), &placement.joint_angle)
}

const DEFAULT: Tolerances = Tolerances {
    relative: 1e-6,
    absolute: 1e-8,
};
const TIGHT: Tolerances = Tolerances {
    relative: 1e-10,
    absolute: 1e-12,
};

#[test]
fn a_held_command_gives_the_lags_exact_solution() {
    for (arm, method) in [
        ("lab9", Method::DormandPrince),
        ("orbit9", Method::DormandPrince),
        ("lab9", Method::BogackiShampine),
        ("orbit9", Method::BogackiShampine),
    ] {
        let model = model(arm);
        let mut state = start(&model);
        let command: Vec<f64> = (0..9).map(|j| 0.3 * (j as f64 - 4.0) / 4.0).collect();
        let inputs = StepInputs {
            current_command: command.clone(),
            ..StepInputs::default()
        };
        let mut it = model.integrator_with(method);
        let mut elapsed = 0.0;
        for duration in [1e-4, 1e-3, 2.5e-3] {
            model
                .advance_with(
                    &mut it,
                    &mut state,
                    duration,
                    &inputs,
                    &DEFAULT,
                    Solver::Auto,
                )
                .unwrap();
            elapsed += duration;
            for (j, joint) in model.joints.iter().enumerate() {
                let exact = command[j] * (1.0 - (-elapsed / joint.drive.current_lag).exp());
                assert!(
                    (state.current[j] - exact).abs() <= 1e-14 * (1.0 + exact.abs()),
                    "{arm} {method:?} joint {}: {} A after {elapsed} s, the lag gives {exact}",
                    j + 1,
                    state.current[j]
                );
            }
        }
    }
}

/// Joint angles and end-effector positions at every millisecond of two seconds with the
/// command changing at each.
fn changing_commands(model: &ArmModel, method: Method, tolerances: &Tolerances) -> Vec<Vec<f64>> {
    let mut state = start(model);
    let mut it = model.integrator_with(method);
    let mut inputs = StepInputs {
        current_command: vec![0.0; 9],
        ..StepInputs::default()
    };
    let mut samples = Vec::new();
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        for (j, c) in inputs.current_command.iter_mut().enumerate() {
            *c = 0.2 * (std::f64::consts::TAU * 2.0 * t + j as f64).sin();
        }
        model
            .advance_with(&mut it, &mut state, 1e-3, &inputs, tolerances, Solver::Auto)
            .unwrap();
        let c = state.coordinates();
        let mut sample = model.joint_angles(&c, &state.angle_reference);
        sample.extend(model.end_effector(&c).0.iter());
        samples.push(sample);
    }
    samples
}

#[test]
fn a_command_changing_every_step_keeps_the_motion_within_1e_5_of_a_tight_run() {
    for arm in ["lab9", "orbit9"] {
        let model = model(arm);
        let tight = changing_commands(&model, Method::DormandPrince, &TIGHT);
        for method in [Method::DormandPrince, Method::BogackiShampine] {
            let default = changing_commands(&model, method, &DEFAULT);
            let worst = default
                .iter()
                .zip(&tight)
                .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
                .fold(0.0, f64::max);
            println!("{arm} {method:?}: {worst:.2e} (rad or m) from the tight run");
            assert!(
                worst <= 1e-5,
                "{arm} {method:?}: {worst:e} (rad or m) from the tight run"
            );
        }
    }
}
