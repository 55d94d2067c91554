//! The configuration of the shipped systems (`systems/flexarm.toml`): one tuning rule for every
//! arm and controller, turned here into the start values of the three FMUs. The gains and the
//! DOB's nominal inertia scale with each joint's inertia M_ii at the start pose, from the
//! controller's own rigid model (`rigid_arm`'s CRBA, checked against Pinocchio by the tests).

use arm::ArmDescription;
use rigid_arm::{JointVector, PayloadParameters, RigidArm};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

pub const JOINTS: usize = 9;

#[derive(Debug, Deserialize)]
pub struct SystemConfig {
    pub system_controller: String,
    pub run: RunSection,
    pub gains: Gains,
    pub dob: BTreeMap<String, f64>,
    pub controllers: BTreeMap<String, ControllerSection>,
    pub arms: BTreeMap<String, ArmSection>,
}

#[derive(Debug, Deserialize)]
pub struct RunSection {
    /// The communication step of the system, s.
    pub step: f64,
    pub q0: [f64; JOINTS],
}

#[derive(Debug, Deserialize)]
pub struct Gains {
    pub null_gain: f64,
    pub lambda: f64,
    pub damping_rate: f64,
    pub adaptation_rate: f64,
    pub eta: f64,
    pub integral_rate: f64,
}

#[derive(Debug, Deserialize)]
pub struct ControllerSection {
    pub mode: String,
    pub enable_dob: bool,
}

#[derive(Debug, Deserialize)]
pub struct ArmSection {
    pub rho: f64,
    pub period: f64,
    pub null_amplitude: f64,
    pub amplitude: f64,
}

/// A start value as the SSP parameter set writes it.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Real(f64),
    Boolean(bool),
    String(String),
}

/// Start values of one element (FMU) of the system, in order.
pub type Parameters = Vec<(String, Value)>;

impl SystemConfig {
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The start values of the plant, the DOB and the controller for `arm` with the
    /// system's controller in the `track` scenario.
    pub fn parameters(&self, arm: &str) -> Result<BTreeMap<&'static str, Parameters>, String> {
        let section = self
            .arms
            .get(arm)
            .ok_or_else(|| format!("arm '{arm}' has no [arms.{arm}] section"))?;
        let controller = self
            .controllers
            .get(&self.system_controller)
            .ok_or_else(|| {
                format!(
                    "system_controller '{}' has no [controllers] section",
                    self.system_controller
                )
            })?;
        let inertia = joint_inertias(arm, &self.q0())?;
        let per_joint = |name: &str, values: &dyn Fn(usize) -> f64| -> Parameters {
            (0..JOINTS)
                .map(|i| (format!("{name}[{}]", i + 1), Value::Real(values(i))))
                .collect()
        };
        let g = &self.gains;
        let damping = |i: usize| g.damping_rate * inertia[i];
        let stiffness = |i: usize| g.lambda * damping(i);

        let mut plant = vec![("arm".to_string(), Value::String(arm.into()))];
        plant.extend(per_joint("q0", &|i| self.run.q0[i]));

        let mut dob = vec![
            ("arm".to_string(), Value::String(arm.into())),
            (
                "enable_dob".to_string(),
                Value::Boolean(controller.enable_dob),
            ),
        ];
        dob.extend(per_joint("J_n", &|i| inertia[i]));
        for (name, value) in &self.dob {
            dob.extend(per_joint(name, &|_| *value));
        }

        let mut law = vec![
            ("arm".to_string(), Value::String(arm.into())),
            ("mode".to_string(), Value::String(controller.mode.clone())),
            ("scenario".to_string(), Value::String("track".into())),
        ];
        for (name, value) in [
            ("amplitude", section.amplitude),
            ("period", section.period),
            ("null_amplitude", section.null_amplitude),
            ("null_gain", g.null_gain),
            ("adaptation_rate", g.adaptation_rate),
            ("rho", section.rho),
            ("eta", g.eta),
        ] {
            law.push((name.to_string(), Value::Real(value)));
        }
        law.extend(per_joint("Lambda", &|_| g.lambda));
        law.extend(per_joint("E", &damping));
        law.extend(per_joint("Kp", &stiffness));
        law.extend(per_joint("Kd", &damping));
        law.extend(per_joint("Ki", &|i| g.integral_rate * stiffness(i)));

        Ok(BTreeMap::from([
            ("plant", plant),
            ("dob", dob),
            ("controller", law),
        ]))
    }

    fn q0(&self) -> JointVector {
        JointVector::from_column_slice(&self.run.q0)
    }
}

/// M_ii at `q`: the diagonal of the rigid-equivalent arm's joint-space mass matrix (rotor
/// armature and the description's payload included, base fixed).
pub fn joint_inertias(arm: &str, q: &JointVector) -> Result<[f64; JOINTS], String> {
    let description =
        ArmDescription::load(arm, arm::shipped_dir().parent()).map_err(|e| e.to_string())?;
    let payload = PayloadParameters::from_description(&description, description.payload.mass)?;
    let model = RigidArm::new(&description, &payload)?;
    let mut ws = model.workspace();
    let m = model.crba(&mut ws, q);
    Ok(std::array::from_fn(|i| m[(i, i)]))
}
