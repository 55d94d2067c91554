//! Evaluates the rigid model at given states, for comparison with rigid-body tools
//! (tests/test_rigid_arm.py against Pinocchio). Reads one JSON request from stdin and writes
//! one JSON answer to stdout:
//!
//! request `{"arm": "lab9" | "orbit9" | "path.toml", "payload_mass": 0.5 (optional, default
//! the description's), "states": [{"q": [..9], "dq": [..9], "v": [..9], "a": [..9]}]}`;
//!
//! answer `{"theta": [..10], "payload": {"mass", "com", "inertia"}, "armature": [..9],
//! "results": [{"mass_matrix": 9x9, "coriolis_matrix": 9x9, "gravity": [..9],
//! "rnea": rnea(q, dq, a), "slotine_li": M a + C v + g, "without_payload": [..9],
//! "regressor": 9x10, "ee_position": [3], "ee_rotation": 3x3, "jacobian": 6x9,
//! "jacobian_dot_dq": [6], "body_positions": 9x3}]}`. Matrices are lists of rows.
//! Errors go to stderr with exit code 1.

use probes::rows;
use rigid_arm::{JointVector, RigidArm};
use serde::{Deserialize, Serialize};
use std::process::ExitCode;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    q: Vec<f64>,
    dq: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
}

#[derive(Serialize)]
struct Answer {
    mass_matrix: Vec<Vec<f64>>,
    coriolis_matrix: Vec<Vec<f64>>,
    gravity: Vec<f64>,
    rnea: Vec<f64>,
    slotine_li: Vec<f64>,
    without_payload: Vec<f64>,
    regressor: Vec<Vec<f64>>,
    ee_position: Vec<f64>,
    ee_rotation: Vec<Vec<f64>>,
    jacobian: Vec<Vec<f64>>,
    jacobian_dot_dq: Vec<f64>,
    body_positions: Vec<Vec<f64>>,
}

fn joint_vector(values: &[f64], what: &str) -> Result<JointVector, String> {
    if values.len() != rigid_arm::JOINTS {
        return Err(format!(
            "{what} has {} entries, the arm has {} joints",
            values.len(),
            rigid_arm::JOINTS
        ));
    }
    if values.iter().any(|x| !x.is_finite()) {
        return Err(format!("{what} must be finite"));
    }
    Ok(JointVector::from_column_slice(values))
}

fn run() -> Result<(), String> {
    let request: probes::ArmRequest<State> = probes::read_request()?;
    let (description, payload) = request.arm()?;
    let model = RigidArm::new(&description, &payload)?;
    let mut ws = model.workspace();
    let mut results = Vec::with_capacity(request.states.len());
    for (k, s) in request.states.iter().enumerate() {
        let q = joint_vector(&s.q, &format!("states[{k}].q"))?;
        let dq = joint_vector(&s.dq, &format!("states[{k}].dq"))?;
        let v = joint_vector(&s.v, &format!("states[{k}].v"))?;
        let a = joint_vector(&s.a, &format!("states[{k}].a"))?;
        let regression = model.payload_regressor(&mut ws, &q, &dq, &v, &a);
        let jacobian = model.end_effector_jacobian(&mut ws, &q);
        let (bodies, ee) = model.frame_placements(&mut ws, &q);
        results.push(Answer {
            mass_matrix: rows(&model.crba(&mut ws, &q)),
            coriolis_matrix: rows(&model.coriolis_matrix(&mut ws, &q, &dq)),
            gravity: model.generalized_gravity(&mut ws, &q).as_slice().to_vec(),
            rnea: model.rnea(&mut ws, &q, &dq, &a).as_slice().to_vec(),
            slotine_li: model
                .slotine_li(&mut ws, &q, &dq, &v, &a)
                .as_slice()
                .to_vec(),
            without_payload: regression.without_payload.as_slice().to_vec(),
            regressor: rows(&regression.regressor),
            ee_position: ee.translation.vector.as_slice().to_vec(),
            ee_rotation: rows(ee.rotation.matrix()),
            jacobian: rows(&jacobian),
            jacobian_dot_dq: model
                .jacobian_dot_times_velocity(&mut ws, &q, &dq)
                .as_slice()
                .to_vec(),
            body_positions: bodies
                .iter()
                .map(|b| b.translation.vector.as_slice().to_vec())
                .collect(),
        });
    }
    let answer = serde_json::json!({
        "theta": model.payload_parameters().as_slice(),
        "payload": model.payload(),
        "armature": model.armature().as_slice(),
        "results": results,
    });
    probes::write_answer(&answer)
}

fn main() -> ExitCode {
    probes::exit("rigid_probe", run())
}
