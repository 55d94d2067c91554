//! What the plant's default integrator (Bogacki-Shampine 3(2) at the FMU's default
//! tolerances rtol 1e-6, atol 1e-8) keeps of the physics, on the free-floating orbit9 made
//! conservative (no joint or modal damping, no friction): the momentum, the energy (never
//! rising), the first boom mode's vibration (the damping the integrator adds), and the
//! constraints; beside Dormand-Prince at the same tolerances.

use arm::ArmDescription;
use multibody::beam::CLAMPED_FREE;
use multibody::integrate::{Method, PlantState, StepInputs, Tolerances};
use multibody::kinematics::{Deformation, Placement};
use multibody::{ArmModel, ModelOptions, Solver};
use nalgebra::DVector;
use std::path::Path;

const DEFAULT: Tolerances = Tolerances {
    relative: 1e-6,
    absolute: 1e-8,
};

fn conservative_orbit9() -> ArmModel {
    let mut description = ArmDescription::load(
        "orbit9",
        Some(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../arm"))),
    )
    .unwrap();
    for b in &mut description.bodies {
        b.drive.joint_damping = 0.0;
    }
    let options = ModelOptions {
        payload_mass: description.payload.mass,
        modal_damping: 0.0,
        friction: false,
        ..ModelOptions::default()
    };
    ArmModel::new(&description, options, &CLAMPED_FREE).unwrap()
}

/// The start: a bent pose with the joints and the base moving, and boom 1 deflected by
/// `tip` m in its first y mode.
fn start(model: &ArmModel, tip: f64) -> PlantState {
    let placement = Placement {
        joint_angle: vec![0.2, 0.5, -0.1, -0.9, 0.1, 0.3, 0.4, -0.2, 0.1],
        joint_rate: vec![0.02, -0.01, 0.0, 0.02, 0.0, 0.01, 0.0, 0.0, -0.01],
        base_twist: [0.001, -0.002, 0.0, 0.0005, 0.0, -0.0004],
        ..Placement::default()
    };
    let mut modal = DVector::zeros(model.total_modes());
    modal[0] = tip;
    let deformation = Deformation {
        modal_coordinates: modal,
        rotor_offset: Vec::new(),
    };
    let c = model.place_deformed(&placement, &deformation).unwrap();
    PlantState::new(&c, &placement.joint_angle)
}

struct Run {
    energy: Vec<f64>,
    momentum: Vec<[f64; 6]>,
    worst_violation: f64,
}

/// `seconds` of 1 ms communication steps with the currents held at zero.
fn run(model: &ArmModel, method: Method, tip: f64, seconds: f64) -> Run {
    let mut state = start(model, tip);
    let mut it = model.integrator_with(method);
    let inputs = StepInputs {
        current_command: vec![0.0; 9],
        ..StepInputs::default()
    };
    let mut out = Run {
        energy: Vec::new(),
        momentum: Vec::new(),
        worst_violation: 0.0,
    };
    let steps = (seconds / 1e-3).round() as usize;
    for _ in 0..steps {
        let report = model
            .advance_with(&mut it, &mut state, 1e-3, &inputs, &DEFAULT, Solver::Auto)
            .unwrap();
        out.worst_violation = out.worst_violation.max(report.constraint_violation);
        let c = state.coordinates();
        out.energy.push(model.energy(&c, &state.angle_reference));
        out.momentum.push(model.momentum(&c));
    }
    out
}

/// Twenty seconds of the undamped arm coasting: the energy never rises above its start
/// and, with the default method, falls at every step (Dormand-Prince's rises by about 1e-8
/// in some); the constraints hold to 1e-9; the momentum about the inertial origin drifts by
/// truncation error, which here (the released boom rings in the fast modes, and r × P
/// carries the centre of mass's position error) is 2.8e-8 of its largest component for
/// Bogacki-Shampine and 1.8e-8 for Dormand-Prince; at rtol 5e-7 Bogacki-Shampine gives
/// 1.2e-8. (The FMU's coasting run in tests/test_plant.py keeps its `momentum` output,
/// linear and about the centre of mass, to 7e-10, and asserts 1e-8.)
#[test]
fn the_default_integrator_keeps_the_momentum_and_never_adds_energy() {
    let model = conservative_orbit9();
    let start_state = start(&model, 0.01);
    let c0 = start_state.coordinates();
    let (e0, m0) = (
        model.energy(&c0, &start_state.angle_reference),
        model.momentum(&c0),
    );
    let scale = m0.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut drifts = Vec::new();
    for method in [Method::BogackiShampine, Method::DormandPrince] {
        let r = run(&model, method, 0.01, 20.0);
        let drift = r
            .momentum
            .iter()
            .flat_map(|m| m.iter().zip(&m0).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f64::max)
            / scale;
        let rise = r.energy.iter().map(|e| e - e0).fold(f64::MIN, f64::max) / e0.abs();
        let step_rise = r
            .energy
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::MIN, f64::max)
            / e0.abs();
        println!(
            "{method:?}: momentum drift {drift:.2e} of its largest component, energy {:.3e} J -> {:.3e} J, largest rise {rise:.2e} over the start and {step_rise:.2e} over a step, constraint violation {:.1e}",
            e0,
            r.energy.last().unwrap(),
            r.worst_violation
        );
        // Rounding's size above the start, never more.
        assert!(rise < 1e-12, "{method:?}: the energy rose by {rise:e}");
        if method == Method::BogackiShampine {
            assert!(
                step_rise < 1e-12,
                "{method:?}: the energy rose by {step_rise:e} in a step"
            );
        }
        assert!(
            r.worst_violation < 1e-9,
            "{method:?}: constraint violation {:e}",
            r.worst_violation
        );
        drifts.push(drift);
    }
    assert!(
        drifts[0] < 5e-8 && drifts[0] < 2.0 * drifts[1],
        "the default method's momentum drift {:e} against Dormand-Prince's {:e}",
        drifts[0],
        drifts[1]
    );
}

/// The damping ratio the integrator gives the first boom mode of the undamped arm: a
/// smooth one-second current pulse (2 A at its peak) on joint 2 sets boom 1 vibrating
/// (its first out-of-plane modal coordinate swings at 6.2 Hz with the joints free), then
/// the arm coasts for nine seconds. ζ = ln(A_ref / A) / (ω t) from the vibration's RMS amplitude A over the last two
/// seconds against a reference run at rtol 1e-10 (Dormand-Prince, whose own damping is
/// then below 1e-9), ω from the reference's zero crossings, t from the pulse's end to the
/// window's middle.
#[test]
fn the_default_integrator_damps_the_first_boom_mode_by_less_than_1e_3() {
    let model = conservative_orbit9();
    let boom = model.layout.bodies()[model.first_link + 2];
    // The first out-of-plane (z) mode of boom 1.
    let coordinate = boom.modal_position() + boom.modal_count / 2;
    let vibration = |method: Method, tolerances: Tolerances| -> Vec<f64> {
        let placement = Placement {
            joint_angle: vec![0.0, 0.3, 0.0, -0.6, 0.0, 0.3, 0.0, 0.0, 0.0],
            joint_rate: vec![0.0; 9],
            ..Placement::default()
        };
        let c = model.place(&placement).unwrap();
        let mut state = PlantState::new(&c, &placement.joint_angle);
        let mut it = model.integrator_with(method);
        let mut inputs = StepInputs {
            current_command: vec![0.0; 9],
            ..StepInputs::default()
        };
        let mut samples = Vec::new();
        for k in 0..10_000 {
            let t = k as f64 * 1e-3;
            inputs.current_command[1] = if t < 1.0 {
                1.0 - (std::f64::consts::TAU * t).cos()
            } else {
                0.0
            };
            model
                .advance_with(
                    &mut it,
                    &mut state,
                    1e-3,
                    &inputs,
                    &tolerances,
                    Solver::Auto,
                )
                .unwrap();
            samples.push(state.position[coordinate]);
        }
        samples
    };
    let reference = vibration(
        Method::DormandPrince,
        Tolerances {
            relative: 1e-10,
            absolute: 1e-12,
        },
    );
    let coast = &reference[1000..];
    let crossings: Vec<usize> = coast
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] * w[1] < 0.0)
        .map(|(k, _)| k)
        .collect();
    assert!(
        crossings.len() > 10,
        "the boom does not vibrate: {} crossings",
        crossings.len()
    );
    let period = 2.0 * (crossings.last().unwrap() - crossings[0]) as f64 * 1e-3
        / (crossings.len() - 1) as f64;
    let omega = std::f64::consts::TAU / period;
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let window = 8000..10_000;
    let elapsed = 8.0;
    for method in [Method::BogackiShampine, Method::DormandPrince] {
        let run = vibration(method, DEFAULT);
        let zeta =
            (rms(&reference[window.clone()]) / rms(&run[window.clone()])).ln() / (omega * elapsed);
        println!(
            "{method:?}: first out-of-plane mode of boom 1 at {:.3} Hz, RMS {:.4e} m against the reference's {:.4e} m: damping ratio {zeta:.2e}",
            omega / std::f64::consts::TAU,
            rms(&run[window.clone()]),
            rms(&reference[window.clone()])
        );
        assert!(
            zeta.abs() < 1e-3,
            "{method:?}: numerical damping ratio {zeta:e}"
        );
    }
}
