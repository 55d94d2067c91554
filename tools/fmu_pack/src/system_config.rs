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
    pub controllers: BTreeMap<String, ControllerSection>,
    pub arms: BTreeMap<String, ArmSection>,
}

#[derive(Debug, Deserialize)]
pub struct RunSection {
    /// The communication step of the system, s.
    pub step: f64,
    pub q0: [f64; JOINTS],
}

#[derive(Clone, Debug, Deserialize)]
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
    /// Gains of this arm that replace `[gains]`.
    #[serde(default)]
    pub gains: GainOverrides,
    /// joint_dob's parameters for this arm, by name: one value or one per joint.
    #[serde(default)]
    pub joint_layer: BTreeMap<String, PerJoint>,
}

/// Any of [`Gains`], for one arm.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainOverrides {
    pub null_gain: Option<f64>,
    pub lambda: Option<f64>,
    pub damping_rate: Option<f64>,
    pub adaptation_rate: Option<f64>,
    pub eta: Option<f64>,
    pub integral_rate: Option<f64>,
}

/// A joint-layer parameter: the same for every joint, or one value per joint.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum PerJoint {
    Real(f64),
    Reals([f64; JOINTS]),
    Boolean(bool),
    Booleans([bool; JOINTS]),
}

impl PerJoint {
    pub fn of(&self, joint: usize) -> Value {
        match self {
            Self::Real(value) => Value::Real(*value),
            Self::Reals(values) => Value::Real(values[joint]),
            Self::Boolean(value) => Value::Boolean(*value),
            Self::Booleans(values) => Value::Boolean(values[joint]),
        }
    }
}

impl Gains {
    fn with(&self, o: &GainOverrides) -> Self {
        Self {
            null_gain: o.null_gain.unwrap_or(self.null_gain),
            lambda: o.lambda.unwrap_or(self.lambda),
            damping_rate: o.damping_rate.unwrap_or(self.damping_rate),
            adaptation_rate: o.adaptation_rate.unwrap_or(self.adaptation_rate),
            eta: o.eta.unwrap_or(self.eta),
            integral_rate: o.integral_rate.unwrap_or(self.integral_rate),
        }
    }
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
        let g = &self.gains.with(&section.gains);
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
        for (name, value) in &section.joint_layer {
            dob.extend((0..JOINTS).map(|i| (format!("{name}[{}]", i + 1), value.of(i))));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// joint_dob's defaults are the shipped lab9 tuning, so that an FMU wired by hand with
    /// its defaults gets the joint layer the experiments use.
    #[test]
    fn joint_dob_defaults_are_the_lab9_tuning() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../systems/flexarm.toml");
        let config = SystemConfig::load(&root).unwrap();
        let layer = &config.arms["lab9"].joint_layer;
        let expected = [
            ("servo_bandwidth", joint_dob::DEFAULT_SERVO_BANDWIDTH),
            ("servo_damping", joint_dob::DEFAULT_SERVO_DAMPING),
            ("observer_pole", joint_dob::DEFAULT_OBSERVER_POLE),
            ("qf_cutoff", joint_dob::DEFAULT_QF_CUTOFF),
        ];
        assert_eq!(layer.len(), expected.len(), "{:?}", layer.keys());
        for (name, default) in expected {
            for joint in 0..JOINTS {
                assert_eq!(
                    layer[name].of(joint),
                    Value::Real(default),
                    "{name}[{}]",
                    joint + 1
                );
            }
        }
    }
}
