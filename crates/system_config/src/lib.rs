//! The configuration of the shipped system (`systems/flexarm.toml`) and its one tuning rule,
//! in one place for everything that needs them: the packager writes each arm's parameter
//! set into the `.ssp` files from it, and the FMUs take their default start values from the
//! same file, built into them ([`SystemConfig::shipped`]), so that the FMUs wired by hand
//! with their defaults run the system the `.ssp` file describes.
//!
//! The rule ([`SystemConfig::joint_gains`]): the gains scale with each joint's inertia M_ii
//! at the start pose ([`joint_inertias`], the diagonal of the rigid-equivalent arm's
//! joint-space mass matrix with the rotors' armature and the description's payload, base
//! fixed): Lambda_i = lambda, E_i = damping_rate M_ii, Kp_i = lambda E_i, Kd_i = E_i,
//! Ki_i = integral_rate Kp_i, with an arm's `[arms.<arm>.gains]` replacing any of the three
//! rates; and the cutoff of the law's velocity filter (`velocity_cutoff`, per joint). An arm's `[arms.<arm>.joint_layer]` holds joint_dob's parameters for it.
//!
//! The reference's acceleration bound ([`SystemConfig::reference_acceleration`]): joint i's
//! reference may accelerate at `reference_torque_share` τ_max,i / H_ii, the share of its
//! drive's torque that accelerates the joint's own inertia at the start pose on the arm's
//! own base ([`effective_joint_inertias`]: M_ii on a fixed base, the generalized inertia
//! H*_ii on a free-floating one); the rest of the torque is left to the feedback and the
//! model's other terms.

use arm::{ArmDescription, BaseKind};
use rigid_arm::{FloatingArm, JointVector, PayloadParameters, RigidArm};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

pub use arm::JOINTS;

/// How far below `damping_rate` the rule keeps `integral_rate`. The distributed PID on a
/// rigid joint of inertia M_ii closes M s^3 + Kd s^2 + Kp s + Ki, which with the rule's gains
/// is M_ii (s^3 + d s^2 + lambda d s + i lambda d) for d = damping_rate, i = integral_rate:
/// by Routh's criterion it is stable exactly when i < d. A quarter keeps the loop's gain
/// margin on its integral at 4 (orbit9's 0.5 against d = 0.1 had poles at +0.06 +- 0.21j 1/s,
/// and its PID's error grew through every run).
pub const INTEGRAL_RATE_MARGIN: f64 = 4.0;

/// `systems/flexarm.toml` as it was when this crate was built.
pub const SHIPPED_TOML: &str = include_str!("../../../systems/flexarm.toml");

#[derive(Clone, Debug, Deserialize)]
pub struct SystemConfig {
    /// The controller (a key of `controllers`) of the `.ssp` files, unless an arm's section
    /// names its own ([`ArmSection::system_controller`]).
    pub system_controller: String,
    /// The reference scenario of the `.ssp` files.
    pub system_scenario: String,
    pub run: RunSection,
    pub gains: Gains,
    pub controllers: BTreeMap<String, ControllerSection>,
    pub arms: BTreeMap<String, ArmSection>,
    /// The coupling schemes of the experiment matrix, by name.
    #[serde(default)]
    pub couplings: BTreeMap<String, CouplingSection>,
    /// Joint-layer tunings for other sample times, by name, then by arm: joint_dob's
    /// parameters that replace the arm's `[arms.<arm>.joint_layer]` ones of the same name.
    #[serde(default)]
    pub joint_layers: BTreeMap<String, BTreeMap<String, BTreeMap<String, PerJoint>>>,
}

/// A coupling scheme of the experiment matrix: the master's scheme and step, the DOB's
/// sample time and the joint-layer tuning it runs with (a `[joint_layers]` name).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSection {
    pub scheme: String,
    /// The communication step, s.
    pub step: f64,
    /// joint_dob's T_s, s.
    pub dob_sample_time: f64,
    #[serde(default)]
    pub joint_layer: Option<String>,
    /// The coupling this one's runs are compared with (the experiment's concern).
    #[serde(default)]
    pub reference: Option<String>,
}

/// The system at another communication step than `[run] step`: what the couplings at that
/// step share, written as a system file of its own (a master takes its step from the file
/// and cannot choose a joint layer).
#[derive(Clone, Debug, PartialEq)]
pub struct StepVariant {
    /// The communication step, s.
    pub step: f64,
    /// joint_dob's T_s, s.
    pub dob_sample_time: f64,
    pub joint_layer: Option<String>,
}

impl StepVariant {
    /// The step in milliseconds as a file name shows it (`2`, `0.5`).
    pub fn label(&self) -> String {
        format!("{}ms", (self.step * 1e9).round() / 1e6)
    }
}

/// Schemes a coupling may name: those of `scripts/master.py`.
const SCHEMES: [&str; 2] = ["gauss-seidel", "jacobi"];

#[derive(Clone, Debug, Deserialize)]
pub struct RunSection {
    /// The communication step of the system, s.
    pub step: f64,
    /// The start pose, rad.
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
    /// The cutoff of the outer law's velocity filter, Hz (0: the rates unfiltered).
    #[serde(default)]
    pub velocity_cutoff: RealPerJoint,
    /// The share of each drive's torque the reference's acceleration may ask for (0: no
    /// bound).
    #[serde(default)]
    pub reference_torque_share: f64,
}

/// A real number for every joint, or one per joint.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum RealPerJoint {
    Every(f64),
    Each([f64; JOINTS]),
}

impl Default for RealPerJoint {
    fn default() -> Self {
        Self::Every(0.0)
    }
}

impl RealPerJoint {
    pub fn values(&self) -> [f64; JOINTS] {
        match self {
            Self::Every(x) => [*x; JOINTS],
            Self::Each(values) => *values,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
pub struct ControllerSection {
    pub mode: String,
    pub enable_dob: bool,
}

/// What differs between the arms: the reference's pace, the switching term's bound, the
/// rates of the gain rule where the arm needs others, and the joint layer's tuning.
#[derive(Clone, Debug, Deserialize)]
pub struct ArmSection {
    /// The controller of this arm's `.ssp` files, where it is not the configuration's
    /// `system_controller`.
    #[serde(default)]
    pub system_controller: Option<String>,
    pub rho: f64,
    pub period: f64,
    pub null_amplitude: f64,
    pub amplitude: f64,
    #[serde(default)]
    pub gains: RateOverrides,
    /// joint_dob's parameters, by name: one value for every joint or one per joint.
    #[serde(default)]
    pub joint_layer: BTreeMap<String, PerJoint>,
}

/// The rates of the gain rule that an arm replaces.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateOverrides {
    pub lambda: Option<f64>,
    pub damping_rate: Option<f64>,
    pub integral_rate: Option<f64>,
    pub velocity_cutoff: Option<RealPerJoint>,
    pub reference_torque_share: Option<f64>,
}

/// A joint-layer parameter: the same for every joint, or one value per joint.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum PerJoint {
    Real(f64),
    Reals([f64; JOINTS]),
    Boolean(bool),
    Booleans([bool; JOINTS]),
}

/// One joint's value of a [`PerJoint`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointValue {
    Real(f64),
    Boolean(bool),
}

impl PerJoint {
    /// The value of joint `joint` (0-based).
    pub fn of(&self, joint: usize) -> JointValue {
        match self {
            Self::Real(value) => JointValue::Real(*value),
            Self::Reals(values) => JointValue::Real(values[joint]),
            Self::Boolean(value) => JointValue::Boolean(*value),
            Self::Booleans(values) => JointValue::Boolean(values[joint]),
        }
    }
}

/// The per-joint gains of the rule, for both laws.
#[derive(Clone, Debug, PartialEq)]
pub struct JointGains {
    /// Lambda of the adaptive law, 1/s.
    pub lambda: [f64; JOINTS],
    /// E of the adaptive law, N m s/rad.
    pub damping: [f64; JOINTS],
    /// PID gains: N m/rad, N m/(rad s), N m s/rad.
    pub kp: [f64; JOINTS],
    pub ki: [f64; JOINTS],
    pub kd: [f64; JOINTS],
    /// The cutoff of the velocity filter, Hz (0: none).
    pub velocity_cutoff: [f64; JOINTS],
}

impl SystemConfig {
    /// The configuration built into this crate (`systems/flexarm.toml`).
    pub fn shipped() -> Result<Self, String> {
        Self::parse(SHIPPED_TOML, "systems/flexarm.toml (built in)")
    }

    /// Reads and checks the configuration file `path` (a regular file of at most
    /// `regular_file::SIZE_LIMIT` bytes: a FIFO or a device is refused, not opened).
    pub fn load(path: &Path) -> Result<Self, String> {
        let text =
            regular_file::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and checks a configuration; `origin` names it in error messages.
    pub fn parse(text: &str, origin: &str) -> Result<Self, String> {
        let config: Self = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        config
            .system_controller()
            .map_err(|e| format!("{origin}: {e}"))?;
        for arm in config.arms.keys() {
            config
                .system_controller_of(arm)
                .map_err(|e| format!("{origin}: {e}"))?;
        }
        if !config.q0().iter().all(|x| x.is_finite()) {
            return Err(format!("{origin}: run.q0 must be finite"));
        }
        let arms = config.arms.keys().map(String::as_str);
        for arm in std::iter::once("").chain(arms) {
            let g = config.gains_for(arm);
            let section = if arm.is_empty() {
                "[gains]".to_string()
            } else {
                format!("arm {arm}")
            };
            let rates = [g.lambda, g.damping_rate, g.integral_rate];
            if !rates.iter().all(|x| x.is_finite() && *x > 0.0) {
                return Err(format!(
                    "{origin}: the lambda, damping_rate and integral_rate of {section} must be positive and finite, not {rates:?}"
                ));
            }
            if g.integral_rate * INTEGRAL_RATE_MARGIN > g.damping_rate {
                return Err(format!(
                    "{origin}: {section}: integral_rate = {} is more than damping_rate / {INTEGRAL_RATE_MARGIN} = {}: the distributed PID the rule tunes is stable only for integral_rate < damping_rate (Routh), and the rule keeps a margin of {INTEGRAL_RATE_MARGIN}",
                    g.integral_rate,
                    g.damping_rate / INTEGRAL_RATE_MARGIN
                ));
            }
        }
        config
            .check_couplings()
            .map_err(|e| format!("{origin}: {e}"))?;
        for arm in config.arms.keys() {
            let cutoff = config.gains_for(arm).velocity_cutoff.values();
            if !cutoff.iter().all(|f| f.is_finite() && *f >= 0.0) {
                return Err(format!(
                    "{origin}: the velocity_cutoff of arm {arm} must be finite and >= 0 (0: no filter), not {cutoff:?}"
                ));
            }
        }
        for (arm, share) in std::iter::once(("every arm", config.gains.reference_torque_share))
            .chain(
                config
                    .arms
                    .keys()
                    .map(|arm| (arm.as_str(), config.gains_for(arm).reference_torque_share)),
            )
        {
            if !(0.0..=1.0).contains(&share) {
                return Err(format!(
                    "{origin}: reference_torque_share = {share} ({arm}) must be within [0, 1] (0: no bound on the reference's acceleration)"
                ));
            }
        }
        Ok(config)
    }

    /// Refuses a coupling that names an unknown scheme, joint layer or reference, a step or
    /// T_s that is not a positive whole multiple, couplings at one step that disagree on T_s
    /// or joint layer, and a joint layer for an arm that has no section.
    fn check_couplings(&self) -> Result<(), String> {
        for (name, c) in &self.couplings {
            if !SCHEMES.contains(&c.scheme.as_str()) {
                return Err(format!(
                    "coupling '{name}': scheme '{}' is not one of {SCHEMES:?}",
                    c.scheme
                ));
            }
            let ratio = c.step / c.dob_sample_time;
            if !(c.step.is_finite() && c.step > 0.0 && c.dob_sample_time > 0.0)
                || (ratio - ratio.round()).abs() > 1e-9 * ratio
                || ratio.round() < 1.0
            {
                return Err(format!(
                    "coupling '{name}': step = {} s must be positive and a whole multiple of dob_sample_time = {} s",
                    c.step, c.dob_sample_time
                ));
            }
            if let Some(layer) = &c.joint_layer {
                if !self.joint_layers.contains_key(layer) {
                    return Err(format!(
                        "coupling '{name}': joint_layer '{layer}' has no [joint_layers.\"{layer}\"] table"
                    ));
                }
            }
            if let Some(reference) = &c.reference {
                if !self.couplings.contains_key(reference) {
                    return Err(format!(
                        "coupling '{name}': reference '{reference}' is not a coupling"
                    ));
                }
            }
        }
        for (layer, arms) in &self.joint_layers {
            if let Some(arm) = arms.keys().find(|arm| !self.arms.contains_key(*arm)) {
                return Err(format!(
                    "[joint_layers.\"{layer}\".{arm}]: there is no [arms.{arm}] section"
                ));
            }
        }
        self.step_variants().map(|_| ())
    }

    /// The systems at the couplings' other steps, one per step, in the order of the steps.
    pub fn step_variants(&self) -> Result<Vec<StepVariant>, String> {
        let mut variants: Vec<(&str, StepVariant)> = Vec::new();
        for (name, c) in &self.couplings {
            if (c.step - self.run.step).abs() <= 1e-9 * self.run.step {
                continue;
            }
            let variant = StepVariant {
                step: c.step,
                dob_sample_time: c.dob_sample_time,
                joint_layer: c.joint_layer.clone(),
            };
            match variants.iter().find(|(_, v)| v.step == c.step) {
                Some((other, v)) if *v != variant => {
                    return Err(format!(
                        "couplings '{other}' and '{name}' share the step {} s but not dob_sample_time and joint_layer: a system file at that step holds one joint layer",
                        c.step
                    ))
                }
                Some(_) => {}
                None => variants.push((name, variant)),
            }
        }
        let mut variants: Vec<StepVariant> = variants.into_iter().map(|(_, v)| v).collect();
        variants.sort_by(|a, b| a.step.total_cmp(&b.step));
        Ok(variants)
    }

    /// joint_dob's parameters of `arm` in `variant` (the arm's own without one): the arm's
    /// `[arms.<arm>.joint_layer]` with the variant's joint layer replacing what it names.
    pub fn joint_layer(
        &self,
        arm: &str,
        variant: Option<&StepVariant>,
    ) -> Result<BTreeMap<String, PerJoint>, String> {
        let mut layer = self.arm(arm)?.joint_layer.clone();
        if let Some(name) = variant.and_then(|v| v.joint_layer.as_ref()) {
            let tuning = self
                .joint_layers
                .get(name)
                .ok_or_else(|| format!("no [joint_layers.\"{name}\"] table"))?;
            if let Some(values) = tuning.get(arm) {
                layer.extend(values.clone());
            }
        }
        Ok(layer)
    }

    /// Per joint, whether the outer law compensates the drive's friction: where the arm's
    /// joint layer has no disturbance observer on the joint (`dob_active` off; orbit9's).
    /// Where it has one, the friction is the observer's to estimate (both at once fought:
    /// orbit9 `hold` with the wrist's observers, y error 8.3 mm against 0.65 mm without
    /// them), and a controller run without the DOB (`adaptive`, the paper's "only adaptive
    /// control") is left without it, as the paper's baseline.
    pub fn friction_compensation(
        &self,
        arm: &str,
        variant: Option<&StepVariant>,
    ) -> Result<[bool; JOINTS], String> {
        let observer = self.joint_layer(arm, variant)?.get("dob_active").cloned();
        let mut compensation = [true; JOINTS];
        for (i, c) in compensation.iter_mut().enumerate() {
            let active = match observer.as_ref().map(|v| v.of(i)) {
                None => true,
                Some(JointValue::Boolean(active)) => active,
                Some(JointValue::Real(_)) => {
                    return Err(format!("arm {arm}: dob_active must be Boolean"))
                }
            };
            *c = !active;
        }
        Ok(compensation)
    }

    /// The controller section of the `.ssp` files' controller (of an arm that names none of
    /// its own; the FMUs' defaults are lab9's).
    pub fn system_controller(&self) -> Result<&ControllerSection, String> {
        self.controller_section(&self.system_controller, "system_controller")
    }

    /// The name and section of the controller of `arm`'s `.ssp` files: its section's
    /// `system_controller`, else the configuration's.
    pub fn system_controller_of(&self, arm: &str) -> Result<(&str, &ControllerSection), String> {
        let name = match self.arm(arm)?.system_controller.as_deref() {
            Some(name) => name,
            None => self.system_controller.as_str(),
        };
        let what = format!("[arms.{arm}] system_controller");
        Ok((name, self.controller_section(name, &what)?))
    }

    fn controller_section(&self, name: &str, what: &str) -> Result<&ControllerSection, String> {
        self.controllers
            .get(name)
            .ok_or_else(|| format!("{what} '{name}' has no [controllers] section"))
    }

    /// The section of a shipped arm.
    pub fn arm(&self, name: &str) -> Result<&ArmSection, String> {
        self.arms
            .get(name)
            .ok_or_else(|| format!("arm '{name}' has no [arms.{name}] section"))
    }

    /// The start pose run.q0.
    pub fn q0(&self) -> JointVector {
        JointVector::from_column_slice(&self.run.q0)
    }

    /// The rates of the rule for `arm`: `[gains]` with the arm's replacements (an arm
    /// without a section, e.g. one from a file, takes `[gains]`).
    pub fn gains_for(&self, arm: &str) -> Gains {
        let mut g = self.gains.clone();
        if let Some(section) = self.arms.get(arm) {
            let o = &section.gains;
            g.lambda = o.lambda.unwrap_or(g.lambda);
            g.damping_rate = o.damping_rate.unwrap_or(g.damping_rate);
            g.integral_rate = o.integral_rate.unwrap_or(g.integral_rate);
            g.velocity_cutoff = o.velocity_cutoff.unwrap_or(g.velocity_cutoff);
            g.reference_torque_share = o.reference_torque_share.unwrap_or(g.reference_torque_share);
        }
        g
    }

    /// The reference's acceleration bound of each joint of `description` (module
    /// documentation), rad/s^2; zeros (no bound) where `reference_torque_share` is 0.
    pub fn reference_acceleration(
        &self,
        arm: &str,
        description: &ArmDescription,
    ) -> Result<[f64; JOINTS], String> {
        let share = self.gains_for(arm).reference_torque_share;
        let inertia = effective_joint_inertias(description, &self.q0())?;
        Ok(std::array::from_fn(|i| {
            share * description.bodies[i].drive.torque_limit() / inertia[i]
        }))
    }

    /// The rule: the gains of `arm` for joint inertias `inertia` (M_ii at the start pose).
    pub fn joint_gains(&self, arm: &str, inertia: &[f64; JOINTS]) -> JointGains {
        let g = &self.gains_for(arm);
        let damping: [f64; JOINTS] = std::array::from_fn(|i| g.damping_rate * inertia[i]);
        let kp: [f64; JOINTS] = std::array::from_fn(|i| g.lambda * damping[i]);
        JointGains {
            lambda: [g.lambda; JOINTS],
            damping,
            kp,
            ki: std::array::from_fn(|i| g.integral_rate * kp[i]),
            kd: damping,
            velocity_cutoff: g.velocity_cutoff.values(),
        }
    }
}

/// M_ii at `q` of `model`: the diagonal of its joint-space mass matrix.
pub fn joint_inertias(model: &RigidArm, q: &JointVector) -> [f64; JOINTS] {
    let m = model.crba(&mut model.workspace(), q);
    std::array::from_fn(|i| m[(i, i)])
}

/// The inertia a joint's torque accelerates at `q` on the arm's own base: M_ii of the
/// rigid-equivalent arm on a fixed base; on a free-floating one the diagonal of the
/// generalized inertia H* = H_m - H_bmᵀ H_b⁻¹ H_bm, which the base's reaction lightens (on
/// orbit9's shoulder to a twelfth of M_ii).
pub fn effective_joint_inertias(
    description: &ArmDescription,
    q: &JointVector,
) -> Result<[f64; JOINTS], String> {
    let model = rigid_model(description)?;
    match description.base.kind {
        BaseKind::Fixed => Ok(joint_inertias(&model, q)),
        BaseKind::FreeFloating => {
            let floating = FloatingArm::new(description, model.payload())?;
            let h = floating.generalized_inertia(&mut model.workspace(), q);
            Ok(std::array::from_fn(|i| h[(i, i)]))
        }
    }
}

/// The rigid-equivalent model of `description` with its own payload, on which the rule
/// measures M_ii (the controller's rigid model is the same).
pub fn rigid_model(description: &ArmDescription) -> Result<RigidArm, String> {
    let payload = PayloadParameters::from_description(description, description.payload.mass)?;
    RigidArm::new(description, &payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pid_the_rule_would_make_unstable_is_refused_naming_the_arm() {
        let unstable = SHIPPED_TOML.replace("integral_rate = 0.025", "integral_rate = 0.5");
        assert_ne!(
            unstable, SHIPPED_TOML,
            "the shipped orbit9 integral_rate moved"
        );
        let e = SystemConfig::parse(&unstable, "test").unwrap_err();
        assert!(
            e.contains("arm orbit9: integral_rate = 0.5 is more than damping_rate / 4 = 0.025"),
            "{e}"
        );
        // The rule's PID on a rigid joint: s^3 + d s^2 + lambda d s + i lambda d, Routh's
        // condition d * (lambda d) > i lambda d, for the shipped rates of every arm.
        let config = SystemConfig::shipped().unwrap();
        for arm in ["lab9", "orbit9"] {
            let g = config.gains_for(arm);
            let (a2, a1, a0) = (
                g.damping_rate,
                g.lambda * g.damping_rate,
                g.integral_rate * g.lambda * g.damping_rate,
            );
            assert!(a2 * a1 > a0, "{arm}: unstable, {g:?}");
            // (up to the rounding of the products: orbit9 sits exactly at the margin)
            assert!(
                a2 * a1 >= INTEGRAL_RATE_MARGIN * a0 * (1.0 - 1e-12),
                "{arm}: within the margin, {g:?}"
            );
        }
    }

    #[test]
    fn only_a_regular_file_is_read() {
        let folder = Path::new(env!("CARGO_MANIFEST_DIR"));
        let e = SystemConfig::load(folder).unwrap_err();
        assert!(e.contains("not a regular file"), "{e}");
        let e = SystemConfig::load(Path::new("/dev/zero")).unwrap_err();
        assert!(e.contains("a character device"), "{e}");
        let shipped = folder.join("../../systems/flexarm.toml");
        assert_eq!(
            SystemConfig::load(&shipped).unwrap().run.q0,
            SystemConfig::shipped().unwrap().run.q0
        );
    }

    #[test]
    fn the_built_in_configuration_is_the_file_and_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../systems/flexarm.toml");
        assert_eq!(std::fs::read_to_string(path).unwrap(), SHIPPED_TOML);
        let config = SystemConfig::shipped().unwrap();
        for arm in arm::SHIPPED {
            config.arm(arm).unwrap();
        }
        assert!(config.system_controller().is_ok());
        assert!(["hold", "track"].contains(&config.system_scenario.as_str()));
    }

    #[test]
    fn the_rule_scales_every_gain_with_the_joint_inertia() {
        let config = SystemConfig::shipped().unwrap();
        let g = &config.gains;
        let inertia: [f64; JOINTS] = std::array::from_fn(|i| 0.5 + i as f64);
        let gains = config.joint_gains("lab9", &inertia);
        for (i, m) in inertia.iter().enumerate() {
            let e = g.damping_rate * m;
            assert_eq!(gains.lambda[i], g.lambda);
            assert_eq!(gains.damping[i], e);
            assert_eq!(gains.kd[i], e);
            assert_eq!(gains.kp[i], g.lambda * e);
            assert_eq!(gains.ki[i], g.integral_rate * g.lambda * e);
        }
    }

    #[test]
    fn an_arm_replaces_the_rates_it_names_and_keeps_the_others() {
        let config = SystemConfig::shipped().unwrap();
        let orbit9 = config.gains_for("orbit9");
        let o = &config.arm("orbit9").unwrap().gains;
        assert_eq!(Some(orbit9.lambda), o.lambda);
        assert_eq!(Some(orbit9.damping_rate), o.damping_rate);
        assert_eq!(orbit9.null_gain, config.gains.null_gain);
        assert_eq!(
            config.gains_for("path/to/an_arm.toml").lambda,
            config.gains.lambda
        );
        let inertia = [2.0; JOINTS];
        assert_eq!(
            config.joint_gains("orbit9", &inertia).damping[0],
            orbit9.damping_rate * 2.0
        );
    }

    #[test]
    fn the_velocity_cutoff_is_one_for_all_joints_or_one_per_joint_and_never_negative() {
        let config = SystemConfig::shipped().unwrap();
        let inertia = [1.0; JOINTS];
        // [gains] gives one value for every joint; lab9 replaces it by one per joint
        assert_eq!(
            config.joint_gains("orbit9", &inertia).velocity_cutoff,
            [config.gains.velocity_cutoff.values()[0]; JOINTS]
        );
        let lab9 = match config.arm("lab9").unwrap().gains.velocity_cutoff {
            Some(RealPerJoint::Each(values)) => values,
            other => panic!("lab9's velocity_cutoff: {other:?}"),
        };
        assert_eq!(config.joint_gains("lab9", &inertia).velocity_cutoff, lab9);
        let text = SHIPPED_TOML.replace(
            "velocity_cutoff = [0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 10.0, 10.0, 10.0]",
            "velocity_cutoff = [0.0, 0.0, 0.0, 0.0, 0.0, 10.0, -10.0, 10.0, 10.0]",
        );
        assert_ne!(text, SHIPPED_TOML);
        let e = SystemConfig::parse(&text, "test").unwrap_err();
        assert!(e.contains("velocity_cutoff of arm lab9"), "{e}");
    }

    #[test]
    fn each_other_step_of_the_couplings_is_one_system_with_its_joint_layer() {
        let config = SystemConfig::shipped().unwrap();
        let variants = config.step_variants().unwrap();
        let steps: Vec<(String, f64, Option<&str>)> = variants
            .iter()
            .map(|v| (v.label(), v.dob_sample_time, v.joint_layer.as_deref()))
            .collect();
        assert_eq!(
            steps,
            [
                ("0.5ms".to_string(), 5e-4, None),
                ("2ms".to_string(), 2e-3, Some("2ms"))
            ]
        );
        // The variant's tuning replaces the arm's by name; what it does not name stays.
        let lab9 = config.joint_layer("lab9", Some(&variants[1])).unwrap();
        let own = config.joint_layer("lab9", None).unwrap();
        let tuning = &config.joint_layers["2ms"]["lab9"];
        for (name, value) in &own {
            let expected = tuning.get(name).unwrap_or(value);
            assert_eq!(&lab9[name], expected, "{name}");
        }
        assert!(tuning.keys().all(|name| lab9[name] == tuning[name]));
        assert_ne!(lab9, own);
        // orbit9 has no 2 ms tuning: its own.
        assert_eq!(
            config.joint_layer("orbit9", Some(&variants[1])).unwrap(),
            config.joint_layer("orbit9", None).unwrap()
        );
    }

    #[test]
    fn a_coupling_with_an_unknown_joint_layer_reference_or_scheme_is_refused_naming_it() {
        for (from, to, expected) in [
            (
                "joint_layer = \"2ms\"\nreference = \"gs-2ms\"        #",
                "joint_layer = \"3ms\"\nreference = \"gs-2ms\"        #",
                "coupling 'gs-2ms': joint_layer '3ms' has no",
            ),
            (
                "reference = \"gs-2ms\"        #",
                "reference = \"gs-4ms\"        #",
                "coupling 'gs-2ms': reference 'gs-4ms' is not a coupling",
            ),
            (
                "scheme = \"jacobi\"\nstep = 5e-4",
                "scheme = \"newton\"\nstep = 5e-4",
                "coupling 'jacobi-0.5ms': scheme 'newton'",
            ),
            (
                "step = 5e-4\ndob_sample_time = 5e-4",
                "step = 5e-4\ndob_sample_time = 3e-4",
                "coupling 'jacobi-0.5ms': step = 0.0005 s must be positive and a whole multiple",
            ),
            (
                "step = 2e-3\ndob_sample_time = 2e-3\njoint_layer = \"2ms\"\nreference = \"gs-2ms\"\n",
                "step = 2e-3\ndob_sample_time = 1e-3\nreference = \"gs-2ms\"\n",
                "couplings 'gs-2ms' and 'jacobi-2ms' share the step 0.002 s",
            ),
            (
                "[joint_layers.\"2ms\".lab9]",
                "[joint_layers.\"2ms\".lab10]",
                "[joint_layers.\"2ms\".lab10]: there is no [arms.lab10] section",
            ),
        ] {
            let text = SHIPPED_TOML.replacen(from, to, 1);
            assert_ne!(text, SHIPPED_TOML, "{from}");
            let e = SystemConfig::parse(&text, "x.toml").unwrap_err();
            assert!(e.contains("x.toml") && e.contains(expected), "{e}");
        }
    }

    #[test]
    fn a_configuration_without_its_controller_is_refused_naming_it() {
        for (from, to, expected) in [
            ("\"nn_adaptive\"", "\"mpc\"", "system_controller 'mpc'"),
            (
                "\"nn_correction\"",
                "\"lqr\"",
                "[arms.orbit9] system_controller 'lqr'",
            ),
        ] {
            let (from, to) = (
                format!("system_controller = {from}"),
                format!("system_controller = {to}"),
            );
            let text = SHIPPED_TOML.replace(&from, &to);
            assert_ne!(text, SHIPPED_TOML, "{from}");
            let e = SystemConfig::parse(&text, "x.toml").unwrap_err();
            assert!(e.contains("x.toml") && e.contains(expected), "{e}");
        }
    }

    #[test]
    fn an_arm_names_its_own_system_controller_or_takes_the_configurations() {
        let config = SystemConfig::shipped().unwrap();
        let (lab9, _) = config.system_controller_of("lab9").unwrap();
        let (orbit9, section) = config.system_controller_of("orbit9").unwrap();
        assert_eq!(lab9, config.system_controller);
        assert_eq!(orbit9, "nn_correction");
        assert_eq!(section.mode, "nn_correction");
    }

    #[test]
    fn joint_inertias_are_the_mass_matrix_diagonal_with_the_rotor_armature() {
        let description = ArmDescription::load("lab9", arm::shipped_dir().parent()).unwrap();
        let model = rigid_model(&description).unwrap();
        let q = SystemConfig::shipped().unwrap().q0();
        let m = joint_inertias(&model, &q);
        // The last joint turns only the wrist link and the payload about its axis, plus
        // its rotor: more than the rotor alone, and the first joint carries the most.
        for (i, body) in description.bodies.iter().enumerate() {
            assert!(m[i] > body.drive.reflected_inertia(), "joint {}", i + 1);
        }
        assert!(m[0] > m[8]);
    }

    fn shipped_arm(name: &str) -> ArmDescription {
        ArmDescription::load(name, arm::shipped_dir().parent()).unwrap()
    }

    #[test]
    fn the_laws_compensate_friction_where_the_joint_layer_has_no_observer() {
        let config = SystemConfig::shipped().unwrap();
        assert_eq!(
            config.friction_compensation("lab9", None).unwrap(),
            [false; JOINTS]
        );
        assert_eq!(
            config.friction_compensation("orbit9", None).unwrap(),
            [true; JOINTS]
        );
        let wrist = SHIPPED_TOML.replace(
            "[arms.orbit9.joint_layer]\nservo_active = false\ndob_active = false",
            "[arms.orbit9.joint_layer]\nservo_active = false\ndob_active = [false, false, false, false, false, true, true, true, true]",
        );
        assert_ne!(wrist, SHIPPED_TOML, "orbit9's joint layer moved");
        let config = SystemConfig::parse(&wrist, "test").unwrap();
        let compensated = config.friction_compensation("orbit9", None).unwrap();
        assert_eq!(
            compensated,
            [true, true, true, true, true, false, false, false, false]
        );
    }

    #[test]
    fn the_reference_bound_is_the_share_of_the_drive_over_the_inertia_on_the_arms_base() {
        let config = SystemConfig::shipped().unwrap();
        let q0 = config.q0();
        // lab9: no bound (share 0).
        let lab9 = shipped_arm("lab9");
        assert_eq!(
            config.reference_acceleration("lab9", &lab9).unwrap(),
            [0.0; JOINTS]
        );
        // orbit9: half of each drive over the generalized inertia, lighter than M_ii.
        let orbit9 = shipped_arm("orbit9");
        let bound = config.reference_acceleration("orbit9", &orbit9).unwrap();
        let generalized = effective_joint_inertias(&orbit9, &q0).unwrap();
        let fixed = joint_inertias(&rigid_model(&orbit9).unwrap(), &q0);
        for i in 0..JOINTS {
            let drive = &orbit9.bodies[i].drive;
            assert_eq!(bound[i], 0.5 * drive.torque_limit() / generalized[i]);
            assert!(generalized[i] < fixed[i], "joint {}", i + 1);
        }
        // The shoulder at a twelfth of its fixed-base inertia (docs/controller.md).
        assert!(generalized[0] < fixed[0] / 10.0);
        let wrong = SHIPPED_TOML.replace(
            "reference_torque_share = 0.5",
            "reference_torque_share = 1.5",
        );
        assert_ne!(wrong, SHIPPED_TOML);
        let e = SystemConfig::parse(&wrong, "test").unwrap_err();
        assert!(
            e.contains("reference_torque_share = 1.5 (orbit9) must be within [0, 1]"),
            "{e}"
        );
    }
}
