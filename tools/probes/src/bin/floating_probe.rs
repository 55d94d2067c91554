//! Evaluates the floating-base rigid model (`rigid_arm::floating`) at given states, for
//! comparison with Pinocchio's free-flyer model (tests/test_rigid_floating.py). Reads one
//! JSON request from stdin and writes one JSON answer to stdout:
//!
//! request `{"arm": "lab9" | "orbit9" | "path.toml", "payload_mass": 0.5 (optional, default
//! the description's), "states": [{"base_position": [3], "base_orientation": [x, y, z, w],
//! "q": [..9], "v": [..15], "a": [..15]}]}`: Pinocchio's free-flyer coordinates (quaternion
//! scalar last, `v = [base twist in base axes; q̇]`, `a = v̇`);
//!
//! answer `{"total_mass": kg, "base_inertia": {"mass", "first_moment", "rotational"},
//! "results": [{"mass_matrix": 15x15, "rnea": [..15], "momentum": [6],
//! "centroidal_map": 6x15, "centre_of_mass": [3], "jacobian": 6x15,
//! "generalized_jacobian": 6x9, "zero_momentum_base_twist": [6] (for q̇ = v[6..]),
//! "ee_position": [3], "free_floating_torque": [9], "free_floating_base_twist": [6],
//! "free_floating_base_acceleration": [6] (the free-floating inverse dynamics at q̇ = v[6..],
//! q̈ = a[6..]), "generalized_inertia": 9x9}]}`. Matrices are lists of rows. Errors go to stderr with exit code 1.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use probes::rows;
use rigid_arm::floating::{joint_part, FLOATING_DOF};
use rigid_arm::{FloatingArm, FloatingConfiguration, FloatingVector, JointVector};
use serde::{Deserialize, Serialize};
use std::process::ExitCode;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    base_position: Vec<f64>,
    base_orientation: Vec<f64>,
    q: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
}

#[derive(Serialize)]
struct Answer {
    mass_matrix: Vec<Vec<f64>>,
    rnea: Vec<f64>,
    momentum: Vec<f64>,
    centroidal_map: Vec<Vec<f64>>,
    centre_of_mass: Vec<f64>,
    jacobian: Vec<Vec<f64>>,
    generalized_jacobian: Vec<Vec<f64>>,
    zero_momentum_base_twist: Vec<f64>,
    ee_position: Vec<f64>,
    free_floating_torque: Vec<f64>,
    free_floating_base_twist: Vec<f64>,
    free_floating_base_acceleration: Vec<f64>,
    generalized_inertia: Vec<Vec<f64>>,
}

fn finite(values: &[f64], len: usize, what: &str) -> Result<(), String> {
    if values.len() != len {
        return Err(format!(
            "{what} has {} entries, expected {len}",
            values.len()
        ));
    }
    if values.iter().any(|x| !x.is_finite()) {
        return Err(format!("{what} must be finite"));
    }
    Ok(())
}

fn configuration(s: &State, k: usize) -> Result<FloatingConfiguration, String> {
    finite(&s.base_position, 3, &format!("states[{k}].base_position"))?;
    finite(
        &s.base_orientation,
        4,
        &format!("states[{k}].base_orientation"),
    )?;
    finite(&s.q, rigid_arm::JOINTS, &format!("states[{k}].q"))?;
    let [x, y, z, w] = [
        s.base_orientation[0],
        s.base_orientation[1],
        s.base_orientation[2],
        s.base_orientation[3],
    ];
    let quaternion = Quaternion::new(w, x, y, z);
    // A pose that is not a rotation would be silently normalized: refuse it instead, so that
    // both sides of a comparison see the same attitude.
    if (quaternion.norm() - 1.0).abs() > 1e-9 {
        return Err(format!(
            "states[{k}].base_orientation has norm {}, not 1",
            quaternion.norm()
        ));
    }
    Ok(FloatingConfiguration {
        base_position: Vector3::from_column_slice(&s.base_position),
        base_orientation: UnitQuaternion::from_quaternion(quaternion),
        joints: JointVector::from_column_slice(&s.q),
    })
}

fn run() -> Result<(), String> {
    let request: probes::ArmRequest<State> = probes::read_request()?;
    let (description, payload) = request.arm()?;
    let model = FloatingArm::new(&description, &payload)?;
    let mut ws = model.arm().workspace();
    let mut results = Vec::with_capacity(request.states.len());
    for (k, s) in request.states.iter().enumerate() {
        let config = configuration(s, k)?;
        finite(&s.v, FLOATING_DOF, &format!("states[{k}].v"))?;
        finite(&s.a, FLOATING_DOF, &format!("states[{k}].a"))?;
        let v = FloatingVector::from_column_slice(&s.v);
        let a = FloatingVector::from_column_slice(&s.a);
        let q = &config.joints;
        let free = model.free_floating_inverse_dynamics(
            &mut ws,
            &config,
            &joint_part(&v),
            &joint_part(&a),
        );
        results.push(Answer {
            mass_matrix: rows(&model.crba(&mut ws, q)),
            rnea: model.rnea(&mut ws, &config, &v, &a).as_slice().to_vec(),
            momentum: model.momentum(&mut ws, &config, &v).as_slice().to_vec(),
            centroidal_map: rows(&model.centroidal_map(&mut ws, &config)),
            centre_of_mass: model.centre_of_mass(&mut ws, &config).as_slice().to_vec(),
            jacobian: rows(&model.end_effector_jacobian(&mut ws, &config)),
            generalized_jacobian: rows(&model.generalized_jacobian(&mut ws, &config)),
            zero_momentum_base_twist: model
                .momentum_conserving_base_twist(&mut ws, q, &joint_part(&v))
                .as_slice()
                .to_vec(),
            ee_position: model
                .end_effector_placement(&mut ws, &config)
                .translation
                .vector
                .as_slice()
                .to_vec(),
            free_floating_torque: free.torque.as_slice().to_vec(),
            free_floating_base_twist: free.base_twist.as_slice().to_vec(),
            free_floating_base_acceleration: free.base_acceleration.as_slice().to_vec(),
            generalized_inertia: rows(&model.generalized_inertia(&mut ws, q)),
        });
    }
    let base = model.base_inertia();
    let answer = serde_json::json!({
        "total_mass": model.total_mass(),
        "base_inertia": {
            "mass": base.mass,
            "first_moment": base.first_moment.as_slice(),
            "rotational": rows(&base.rotational),
        },
        "results": results,
    });
    probes::write_answer(&answer)
}

fn main() -> ExitCode {
    probes::exit("floating_probe", run())
}
