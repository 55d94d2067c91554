//! The binaries in `src/bin` and what they share: each reads one JSON request from stdin and writes
//! one JSON answer to stdout, for the Python tests to compare the physics libraries with
//! Pinocchio, scipy and python-control.

use arm::{shipped_dir, ArmDescription, SHIPPED};
use nalgebra::{Dim, Matrix, Storage};
use rigid_arm::PayloadParameters;
use serde::de::DeserializeOwned;
use std::io::{Read, Write};
use std::process::ExitCode;

/// A matrix as a list of rows, as the answers give matrices.
pub fn rows<R: Dim, C: Dim, S: Storage<f64, R, C>>(m: &Matrix<f64, R, C, S>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// The request of the probes that evaluate a model of one arm at given states: the arm (a
/// shipped arm's name or a TOML file), its payload mass (the description's if absent), and
/// the states, of the probe's own shape.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields, bound = "S: DeserializeOwned")]
pub struct ArmRequest<S> {
    pub arm: String,
    #[serde(default)]
    pub payload_mass: Option<f64>,
    pub states: Vec<S>,
}

impl<S> ArmRequest<S> {
    /// The arm's description and payload ([`arm_and_payload`]).
    pub fn arm(&self) -> Result<(ArmDescription, PayloadParameters), String> {
        arm_and_payload(&self.arm, self.payload_mass)
    }
}

/// The request on stdin.
pub fn read_request<T: DeserializeOwned>() -> Result<T, String> {
    let mut text = String::new();
    std::io::stdin()
        .read_to_string(&mut text)
        .map_err(|e| format!("stdin: {e}"))?;
    serde_json::from_str(&text).map_err(|e| format!("request: {e}"))
}

/// The answer on stdout.
pub fn write_answer(answer: &serde_json::Value) -> Result<(), String> {
    writeln!(std::io::stdout().lock(), "{answer}").map_err(|e| format!("stdout: {e}"))
}

/// The description of `arm` (a shipped arm's name, or the path of a TOML file) and its
/// payload, of `payload_mass` or else the description's.
pub fn arm_and_payload(
    arm: &str,
    payload_mass: Option<f64>,
) -> Result<(ArmDescription, PayloadParameters), String> {
    let description = if SHIPPED.contains(&arm) {
        ArmDescription::load(arm, shipped_dir().parent())
    } else {
        ArmDescription::load(arm, None)
    }
    .map_err(|e| e.to_string())?;
    let mass = payload_mass.unwrap_or(description.payload.mass);
    let payload = PayloadParameters::from_description(&description, mass)?;
    Ok((description, payload))
}

/// A probe's exit: its error on stderr, named, with exit code 1.
pub fn exit(probe: &str, outcome: Result<(), String>) -> ExitCode {
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{probe}: {e}");
            ExitCode::FAILURE
        }
    }
}
