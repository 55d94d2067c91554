//! The deformed placement and the static equilibrium: constraints exact through deflected
//! joint points, and lab9 started in its equilibrium stays at rest when its motors are held
//! with the holding currents (where the undeformed start drops by centimetres).

use arm::ArmDescription;
use multibody::integrate::{PlantState, StepInputs, Tolerances};
use multibody::kinematics::{Deformation, Placement};
use multibody::{ArmModel, Loads, ModelOptions, Solver, Stabilization};
use nalgebra::DVector;
use std::path::Path;

fn arm(name: &str) -> ArmDescription {
    ArmDescription::load(
        name,
        Some(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../arm"))),
    )
    .unwrap()
}

/// The plant's defaults: 2 modes per direction, compliant joints, friction, damping 0.01.
fn lab9(payload_mass: f64, rigid_joints: bool) -> ArmModel {
    let options = ModelOptions {
        payload_mass,
        rigid_joints,
        ..ModelOptions::default()
    };
    ArmModel::new(&arm("lab9"), options, &multibody::beam::CLAMPED_FREE).unwrap()
}

const BENT: [f64; 9] = [0.2, 0.3, -0.1, 0.6, 0.2, 0.1, -0.4, 0.3, 0.1];

const NO_STABILIZATION: Stabilization = Stabilization {
    alpha: 0.0,
    beta: 0.0,
};

fn at(angles: &[f64], rates: &[f64]) -> Placement {
    Placement {
        joint_angle: angles.to_vec(),
        joint_rate: rates.to_vec(),
        ..Placement::default()
    }
}

/// Largest |Φ̇| of the joint constraints, J v summed over the Jacobian's parts: the
/// velocity-level residual.
fn constraint_rate(model: &ArmModel, c: &multibody::Coordinates, angles: &[f64]) -> f64 {
    let mut worst: f64 = 0.0;
    for (j, angle) in angles.iter().enumerate() {
        let block = model.joint_terms(c, j, *angle).block;
        let mut rate = DVector::zeros(block.value.len());
        for (column, jacobian) in &block.parts {
            rate += jacobian * c.velocity.rows(*column, jacobian.ncols());
        }
        worst = worst.max(rate.amax());
    }
    worst
}

#[test]
fn a_deformed_placement_satisfies_every_constraint_and_keeps_the_joint_angles() {
    for name in ["lab9", "orbit9"] {
        let model = ArmModel::new(
            &arm(name),
            ModelOptions::default(),
            &multibody::beam::CLAMPED_FREE,
        )
        .unwrap();
        let n = model.total_modes();
        assert_eq!(n, 8);
        // Deflections of 1-2 % of the boom lengths, far beyond the static sag, in every mode.
        let modal = DVector::from_fn(n, |k, _| 0.01 * ((k as f64 * 1.7).sin() + 0.3));
        let rates = [0.1, -0.2, 0.3, 0.15, -0.1, 0.25, -0.3, 0.2, 0.1];
        let deformation = Deformation {
            modal_coordinates: modal.clone(),
            rotor_offset: (0..9).map(|j| 1e-3 * j as f64).collect(),
        };
        let p = Placement {
            base_twist: if model.first_link == 1 {
                [0.01, -0.02, 0.03, 0.02, -0.01, 0.015]
            } else {
                [0.0; 6]
            },
            ..at(&BENT, &rates)
        };
        let c = model.place_deformed(&p, &deformation).unwrap();
        let loads = Loads {
            motor_current: vec![0.0; 9],
            ..Loads::default()
        };
        let e = model
            .evaluate(&c, &loads, &BENT, Solver::Auto, NO_STABILIZATION)
            .unwrap();
        assert!(
            e.constraint_violation < 1e-12,
            "{name}: constraint violation {:.1e}",
            e.constraint_violation
        );
        let rate_residual = constraint_rate(&model, &c, &BENT);
        assert!(
            rate_residual < 1e-12,
            "{name}: velocity constraint residual {rate_residual:.1e}"
        );
        for (what, measured, placed, bound) in [
            ("angle", &e.joint_angle, &BENT, 1e-14),
            ("rate", &e.joint_rate, &rates, 1e-13),
        ] {
            for j in 0..9 {
                assert!(
                    (measured[j] - placed[j]).abs() < bound,
                    "{name}: joint {} {what} {} placed at {}",
                    j + 1,
                    measured[j],
                    placed[j]
                );
            }
        }
        for (j, angle) in BENT.iter().enumerate() {
            assert_eq!(c.rotor_angle[j], angle + 1e-3 * j as f64);
        }
        // The modal coordinates are written as given, their rates zero.
        let mut k = 0;
        for body in model.layout.bodies() {
            for i in 0..body.modal_count {
                assert_eq!(c.position[body.modal_position() + i], modal[k]);
                assert_eq!(c.velocity[body.modal_velocity() + i], 0.0);
                k += 1;
            }
        }
        // And the deflection is really there: the end effector moved.
        let rigid = model.place(&p).unwrap();
        let moved = (model.end_effector(&c).0 - model.end_effector(&rigid).0).norm();
        assert!(
            moved > 1e-2,
            "{name}: end effector moved by only {moved:.1e} m"
        );
    }
}

#[test]
fn an_undeformed_placement_is_the_rigid_placement_bit_for_bit() {
    let model = lab9(0.5, false);
    let rates = [0.1, -0.2, 0.3, 0.15, -0.1, 0.25, -0.3, 0.2, 0.1];
    let p = at(&BENT, &rates);
    let zero = Deformation {
        modal_coordinates: DVector::zeros(model.total_modes()),
        rotor_offset: vec![0.0; 9],
    };
    assert_eq!(
        model.place_deformed(&p, &zero).unwrap(),
        model.place(&p).unwrap()
    );
}

/// One second from `start` with the inputs `current` held: the largest end-effector
/// displacement from the start, the largest joint rate and the largest constraint violation.
fn hold(model: &ArmModel, start: &PlantState, current: &[f64]) -> (f64, f64, f64) {
    let mut state = start.clone();
    let ee0 = model.end_effector(&state.coordinates()).0;
    let inputs = StepInputs {
        current_command: current.to_vec(),
        ..StepInputs::default()
    };
    // The plant's default tolerances.
    let tol = Tolerances {
        relative: 1e-6,
        absolute: 1e-8,
    };
    let (mut drift, mut rate, mut violation) = (0.0f64, 0.0f64, 0.0f64);
    let loads = Loads {
        motor_current: current.to_vec(),
        ..Loads::default()
    };
    for _ in 0..100 {
        let r = model
            .advance(&mut state, 0.01, &inputs, &tol, Solver::Auto)
            .unwrap();
        violation = violation.max(r.constraint_violation);
        let c = state.coordinates();
        drift = drift.max((model.end_effector(&c).0 - ee0).norm());
        let e = model
            .evaluate(
                &c,
                &loads,
                &state.angle_reference,
                Solver::Auto,
                NO_STABILIZATION,
            )
            .unwrap();
        rate = rate.max(e.joint_rate.iter().fold(0.0, |m, x| m.max(x.abs())));
    }
    (drift, rate, violation)
}

#[test]
fn lab9_started_in_equilibrium_stays_at_rest_under_the_holding_currents() {
    for (pose, payload, rigid_joints) in [
        ([0.0; 9], 0.5, false),
        (BENT, 0.5, false),
        (BENT, 0.0, true),
    ] {
        let model = lab9(payload, rigid_joints);
        let p = at(&pose, &[0.0; 9]);
        let eq = model.static_equilibrium(&p).unwrap();
        let c = model.place_deformed(&p, &eq.deformation).unwrap();
        let e = model
            .evaluate(
                &c,
                &Loads {
                    motor_current: eq.holding_current.clone(),
                    ..Loads::default()
                },
                &pose,
                Solver::Auto,
                NO_STABILIZATION,
            )
            .unwrap();
        assert!(
            e.constraint_violation < 1e-12,
            "constraint violation {:.1e}",
            e.constraint_violation
        );
        // Every acceleration vanishes, rotors' too, down to the rounding floor (about 1e-9:
        // the stiff joint springs act on angles rounded to 1e-16 rad), and the joints carry
        // the static torque.
        let worst = e.acceleration.amax();
        assert!(
            worst < 1e-8,
            "acceleration left at the equilibrium: {worst:.1e}"
        );
        for (j, angle) in pose.iter().enumerate() {
            assert!((e.joint_angle[j] - angle).abs() < 1e-14);
            assert!(
                (e.joint_torque[j] - eq.joint_torque[j]).abs()
                    < 1e-9 * (1.0 + eq.joint_torque[j].abs()),
                "joint {}: transmits {} N m, static torque {}",
                j + 1,
                e.joint_torque[j],
                eq.joint_torque[j]
            );
        }
        // Gravity loads the pitch joints (2, 4, 7 at zero angles) and bends the booms.
        assert!(
            eq.joint_torque[1].abs() > 10.0,
            "joint 2 torque {}",
            eq.joint_torque[1]
        );
        let sag = eq.deformation.modal_coordinates.amax();
        assert!(sag > 1e-4, "boom deflection {sag:.1e} m");

        let mut start = PlantState::new(&c, &pose);
        start.current.copy_from_slice(&eq.holding_current);
        let (drift, rate, violation) = hold(&model, &start, &eq.holding_current);
        println!(
            "pose {pose:?} payload {payload} rigid {rigid_joints}: {} Newton iterations, residual {:.1e}, \
             largest acceleration {worst:.1e}, \
             sag {sag:.2e} m; at rest over 1 s: end effector {drift:.1e} m, joint rates {rate:.1e} rad/s, \
             constraint violation {violation:.1e}",
            eq.iterations, eq.residual
        );
        assert!(drift < 1e-6, "end effector moved by {drift:.1e} m");
        assert!(rate < 1e-5, "joint rate {rate:.1e} rad/s");
        assert!(violation < 1e-9, "constraint violation {violation:.1e}");

        // The same currents from the undeformed start (the plant's old start): the booms
        // drop and ring. This is what the test would see if the equilibrium were wrong.
        let old = model.place(&p).unwrap();
        let mut old_start = PlantState::new(&old, &pose);
        old_start.current.copy_from_slice(&eq.holding_current);
        let (old_drift, old_rate, _) = hold(&model, &old_start, &eq.holding_current);
        println!(
            "  undeformed start under the same currents: end effector moves {old_drift:.1e} m, \
             joint rates reach {old_rate:.1e} rad/s"
        );
        assert!(
            old_drift > 1e-3 && old_rate > 0.1,
            "the undeformed start moved only {old_drift:.1e} m at {old_rate:.1e} rad/s"
        );
    }
}

#[test]
fn without_gravity_the_equilibrium_is_the_undeformed_arm_exactly() {
    let model = ArmModel::new(
        &arm("orbit9"),
        ModelOptions {
            payload_mass: 200.0,
            ..ModelOptions::default()
        },
        &multibody::beam::CLAMPED_FREE,
    )
    .unwrap();
    let p = at(&BENT, &[0.1; 9]);
    let eq = model.static_equilibrium(&p).unwrap();
    assert_eq!(eq.iterations, 0);
    assert!(eq.joint_torque.iter().all(|t| *t == 0.0));
    assert!(eq.holding_current.iter().all(|i| *i == 0.0));
    assert_eq!(
        model.place_deformed(&p, &eq.deformation).unwrap(),
        model.place(&p).unwrap()
    );
}

/// A free-floating arm under gravity falls as a whole: uniform gravity stresses nothing in
/// free fall, so its static equilibrium (joint and modal accelerations zero) is the
/// undeformed, unloaded arm. The solver must find that, not some deflection.
#[test]
fn a_free_floating_arm_in_gravity_falls_undeformed() {
    let mut description = arm("orbit9");
    description.gravity = [0.0, 0.0, -9.81];
    let model = ArmModel::new(
        &description,
        ModelOptions {
            payload_mass: 200.0,
            ..ModelOptions::default()
        },
        &multibody::beam::CLAMPED_FREE,
    )
    .unwrap();
    let eq = model.static_equilibrium(&at(&BENT, &[0.0; 9])).unwrap();
    let deflection = eq.deformation.modal_coordinates.amax();
    let torque = eq.joint_torque.iter().fold(0.0f64, |m, t| m.max(t.abs()));
    println!(
        "free fall: {} iterations, deflection {deflection:.1e} m, torque {torque:.1e} N m",
        eq.iterations
    );
    assert!(
        deflection < 1e-12,
        "deflection {deflection:.1e} m in free fall"
    );
    assert!(torque < 1e-9, "joint torque {torque:.1e} N m in free fall");
}
