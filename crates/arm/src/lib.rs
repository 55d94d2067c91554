//! The arm description of the 9-joint redundant manipulator: what the arm is, as data.
//!
//! An arm is a serial chain `base -> body 1 -> ... -> body 9 -> end effector`, each body
//! attached to its parent by a revolute joint with a drive (motor, gear, joint compliance,
//! friction). Bodies may be flexible links (assumed-mode beams along their x-axis). The
//! description is read from TOML; the two arms shipped in `arms/` (`orbit9`, `lab9`)
//! document the source or reasoning of every number in comments.
//!
//! Frames: every body frame has its origin on the joint axis that moves it. At zero joint
//! angle the body frame is the joint frame, placed in the parent's frame by `joint.origin`
//! and `joint.rpy` (roll-pitch-yaw, radians, as in URDF); the body turns about `joint.axis`
//! (a unit vector in the joint frame). A flexible link's neutral axis runs from x = 0 to
//! x = `length` of its frame; a child attached to it at `origin.x` moves with the link's
//! deflection there.

pub mod limits;
pub mod modes;
pub mod urdf;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

pub const JOINTS: usize = 9;

/// The arms shipped with the FMUs, by name.
pub const SHIPPED: [&str; 2] = ["orbit9", "lab9"];

/// The shipped arms in the order of the FMUs' Integer parameter `arm_code` (for masters
/// that set no String parameters): code k selects `ARM_CODES[k - 1]`, 0 leaves it to `arm`.
pub const ARM_CODES: [&str; 2] = ["lab9", "orbit9"];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmDescription {
    pub name: String,
    pub description: String,
    /// Gravitational acceleration in the inertial frame, m/s^2.
    pub gravity: [f64; 3],
    pub base: Base,
    /// The nine bodies in chain order; body i is moved by joint i.
    pub bodies: Vec<Body>,
    pub end_effector: EndEffector,
    pub payload: Payload,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseKind {
    /// The base floats freely (6 degrees of freedom).
    FreeFloating,
    /// The base is fixed to the inertial frame.
    Fixed,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertial {
    /// kg
    pub mass: f64,
    /// Centre of mass in the body frame, m.
    pub com: [f64; 3],
    /// Inertia about the centre of mass in body axes, kg m^2: [ixx, iyy, izz, ixy, ixz, iyz].
    pub inertia: [f64; 6],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Base {
    pub kind: BaseKind,
    pub inertial: Inertial,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    /// Joint frame origin in the parent body frame, m.
    pub origin: [f64; 3],
    /// Joint frame orientation in the parent body frame (roll, pitch, yaw), rad.
    pub rpy: [f64; 3],
    /// Rotation axis in the joint frame (unit vector).
    pub axis: [f64; 3],
}

/// A joint drive: motor, gear and the compliant transmission between motor and link side.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    /// Gear ratio N (motor angle / joint angle).
    pub gear_ratio: f64,
    /// Rotor inertia about its spin axis, kg m^2 (motor side).
    pub rotor_inertia: f64,
    /// Motor torque constant K_t, N m/A.
    pub torque_constant: f64,
    /// Time constant of the current amplifier's first-order lag, s.
    pub current_lag: f64,
    /// Largest current the amplifier delivers, A.
    pub max_current: f64,
    /// Torsional stiffness between motor and link side, at the joint, N m/rad.
    pub joint_stiffness: f64,
    /// Torsional damping between motor and link side, at the joint, N m s/rad.
    pub joint_damping: f64,
    /// Viscous friction on the motor side, N m s/rad (motor side).
    pub viscous_friction: f64,
    /// Coulomb friction torque on the motor side, N m (motor side).
    pub coulomb_friction: f64,
    /// Velocity scale of the smooth (tanh) Coulomb model, rad/s (motor side).
    pub coulomb_velocity: f64,
}

impl Drive {
    /// The rotor's inertia seen at the joint, N^2 J_rotor (the "armature"), kg m^2.
    pub fn reflected_inertia(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.rotor_inertia
    }

    /// Viscous friction seen at the joint, N^2 b_motor, N m s/rad.
    pub fn reflected_viscous_friction(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.viscous_friction
    }

    /// The largest torque the drive gives at the joint, N K_t i_max, N m.
    pub fn torque_limit(&self) -> f64 {
        self.gear_ratio * self.torque_constant * self.max_current
    }

    /// The friction torque at the joint turning at `joint_rate` (rad/s, the motor's rate
    /// divided by N): viscous and smooth Coulomb friction on the motor side, seen at the
    /// joint (times N), N m. The plant's model of it, and the controller's.
    pub fn friction_torque(&self, joint_rate: f64) -> f64 {
        let motor_rate = self.gear_ratio * joint_rate;
        self.gear_ratio
            * (self.viscous_friction * motor_rate
                + self.coulomb_friction * (motor_rate / self.coulomb_velocity).tanh())
    }
}

/// A flexible link: a uniform Euler-Bernoulli beam along the body's x-axis, clamped at the
/// joint, with bending in the body's y and z directions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flexible {
    /// m
    pub length: f64,
    /// kg/m; the beam's mass is part of the body's `inertial.mass`.
    pub mass_per_length: f64,
    /// Bending stiffness for deflection along y (E I_z), N m^2.
    pub bending_stiffness_y: f64,
    /// Bending stiffness for deflection along z (E I_y), N m^2.
    pub bending_stiffness_z: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    pub name: String,
    pub joint: Joint,
    pub drive: Drive,
    pub inertial: Inertial,
    #[serde(default)]
    pub flexible: Option<Flexible>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndEffector {
    /// End-effector frame origin in the last body's frame, m.
    pub origin: [f64; 3],
    pub rpy: [f64; 3],
}

/// The payload held at the end effector: a solid cylinder about the end-effector z-axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// kg (the default of the plant's `payload_mass` parameter)
    pub mass: f64,
    /// m
    pub radius: f64,
    /// m
    pub height: f64,
    /// Centre of mass in the end-effector frame, m.
    pub com: [f64; 3],
}

impl Payload {
    /// Inertia of a solid cylinder of `mass` about its centre, axis along z:
    /// [ixx, iyy, izz, ixy, ixz, iyz].
    pub fn inertia(&self, mass: f64) -> [f64; 6] {
        let r2 = self.radius * self.radius;
        let h2 = self.height * self.height;
        let transverse = mass * (3.0 * r2 + h2) / 12.0;
        [transverse, transverse, mass * r2 / 2.0, 0.0, 0.0, 0.0]
    }
}

/// Why a description was refused: the file and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct DescriptionError(pub String);

impl std::fmt::Display for DescriptionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DescriptionError {}

fn finite(values: &[f64]) -> bool {
    values.iter().all(|x| x.is_finite())
}

fn check_inertial(what: &str, i: &Inertial) -> Result<(), String> {
    if !(i.mass.is_finite() && i.mass > 0.0) {
        return Err(format!("{what}: mass {} must be positive", i.mass));
    }
    if !finite(&i.com) || !finite(&i.inertia) {
        return Err(format!("{what}: com and inertia must be finite"));
    }
    let [ixx, iyy, izz, ixy, ixz, iyz] = i.inertia;
    // Positive definite (Sylvester's criterion) and the triangle inequality on the
    // principal moments, which every physical body satisfies.
    let m2 = ixx * iyy - ixy * ixy;
    let det = ixx * (iyy * izz - iyz * iyz) - ixy * (ixy * izz - iyz * ixz)
        + ixz * (ixy * iyz - iyy * ixz);
    if !(ixx > 0.0 && m2 > 0.0 && det > 0.0) {
        return Err(format!(
            "{what}: inertia {:?} is not positive definite",
            i.inertia
        ));
    }
    let tolerance = 1e-9 * (ixx + iyy + izz);
    if ixx + iyy < izz - tolerance || iyy + izz < ixx - tolerance || izz + ixx < iyy - tolerance {
        return Err(format!(
            "{what}: inertia {:?} violates the triangle inequality",
            i.inertia
        ));
    }
    Ok(())
}

/// `Ok` if `x` is finite and above zero; else the error "`{name} = {x} must be positive`".
pub fn require_positive(name: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(format!("{name} = {x} must be positive"))
    }
}

fn positive(what: &str, name: &str, x: f64) -> Result<(), String> {
    require_positive(&format!("{what}: {name}"), x)
}

fn non_negative(what: &str, name: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(format!("{what}: {name} = {x} must be zero or positive"))
    }
}

impl ArmDescription {
    /// Parses and validates TOML text; `origin` names the text in messages.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, DescriptionError> {
        let arm: ArmDescription =
            toml::from_str(text).map_err(|e| DescriptionError(format!("{origin}: {e}")))?;
        arm.validate()
            .map_err(|e| DescriptionError(format!("{origin}: {e}")))?;
        Ok(arm)
    }

    /// Reads `arm`: a shipped arm's name (looked up in `resources/arms/<name>.toml`) or the
    /// path of a description file (a regular file: `regular_file` says why).
    pub fn load(arm: &str, resource_dir: Option<&Path>) -> Result<Self, DescriptionError> {
        let path = Self::resolve(arm, resource_dir)?;
        let text = regular_file::read_to_string(&path)
            .map_err(|e| DescriptionError(format!("arm description {}: {e}", path.display())))?;
        Self::from_toml(&text, &format!("arm description {}", path.display()))
    }

    /// The file an `arm` parameter value names.
    pub fn resolve(arm: &str, resource_dir: Option<&Path>) -> Result<PathBuf, DescriptionError> {
        if arm.is_empty() {
            return Err(DescriptionError(
                "arm is empty: give orbit9, lab9 or a file path".into(),
            ));
        }
        if SHIPPED.contains(&arm) {
            let dir = resource_dir.ok_or_else(|| {
                DescriptionError(format!(
                    "arm '{arm}': the FMU was given no resources folder"
                ))
            })?;
            Ok(dir.join("arms").join(format!("{arm}.toml")))
        } else {
            Ok(PathBuf::from(arm))
        }
    }

    /// A hash of the description's content (SHA-256 of its canonical TOML), so that data
    /// derived from an arm (trained weights) can say which arm it belongs to.
    pub fn content_hash(&self) -> String {
        let canonical = toml::to_string(self).expect("a description always serializes");
        Sha256::digest(canonical.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// The checks of [`Self::validate_chain`] and the FMUs' nine joints.
    pub fn validate(&self) -> Result<(), String> {
        if self.bodies.len() != JOINTS {
            return Err(format!(
                "{} bodies given, the arm has {JOINTS} joints",
                self.bodies.len()
            ));
        }
        self.validate_chain()
    }

    /// A serial chain of any length (the multibody model takes one; the FMUs' variables
    /// are nine joints wide, which [`Self::validate`] adds): masses, inertias, drives and
    /// booms physical, every joint on its flexible parent.
    pub fn validate_chain(&self) -> Result<(), String> {
        if self.bodies.is_empty() {
            return Err("no bodies given: a chain has at least one joint".into());
        }
        if !finite(&self.gravity) {
            return Err("gravity must be finite".into());
        }
        check_inertial("base", &self.base.inertial)?;
        for (i, b) in self.bodies.iter().enumerate() {
            let what = format!("body {} ('{}')", i + 1, b.name);
            check_inertial(&what, &b.inertial)?;
            let j = &b.joint;
            if !finite(&j.origin) || !finite(&j.rpy) || !finite(&j.axis) {
                return Err(format!("{what}: joint origin, rpy and axis must be finite"));
            }
            let norm = j.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > 1e-9 {
                return Err(format!(
                    "{what}: joint axis {:?} is not a unit vector",
                    j.axis
                ));
            }
            let d = &b.drive;
            for (name, x) in [
                ("gear_ratio", d.gear_ratio),
                ("rotor_inertia", d.rotor_inertia),
                ("torque_constant", d.torque_constant),
                ("current_lag", d.current_lag),
                ("max_current", d.max_current),
                ("joint_stiffness", d.joint_stiffness),
                ("coulomb_velocity", d.coulomb_velocity),
            ] {
                positive(&what, &format!("drive.{name}"), x)?;
            }
            for (name, x) in [
                ("joint_damping", d.joint_damping),
                ("viscous_friction", d.viscous_friction),
                ("coulomb_friction", d.coulomb_friction),
            ] {
                non_negative(&what, &format!("drive.{name}"), x)?;
            }
            if let Some(f) = &b.flexible {
                for (name, x) in [
                    ("length", f.length),
                    ("mass_per_length", f.mass_per_length),
                    ("bending_stiffness_y", f.bending_stiffness_y),
                    ("bending_stiffness_z", f.bending_stiffness_z),
                ] {
                    positive(&what, &format!("flexible.{name}"), x)?;
                }
                if f.mass_per_length * f.length > b.inertial.mass * (1.0 + 1e-12) {
                    return Err(format!(
                        "{what}: the beam's mass {} kg exceeds the body's mass {} kg",
                        f.mass_per_length * f.length,
                        b.inertial.mass
                    ));
                }
            }
            if i > 0 {
                if let Some(parent) = &self.bodies[i - 1].flexible {
                    let x = j.origin[0];
                    if !(0.0..=parent.length * (1.0 + 1e-12)).contains(&x) {
                        return Err(format!(
                            "{what}: attached at x = {x} m, outside its flexible parent (0..{} m)",
                            parent.length
                        ));
                    }
                }
            }
        }
        let p = &self.payload;
        non_negative("payload", "mass", p.mass)?;
        positive("payload", "radius", p.radius)?;
        positive("payload", "height", p.height)?;
        if !finite(&p.com) || !finite(&self.end_effector.origin) || !finite(&self.end_effector.rpy)
        {
            return Err("payload com and end-effector frame must be finite".into());
        }
        Ok(())
    }
}

/// The folder holding the shipped arm files in this source tree (for tools and tests).
pub fn shipped_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("arms")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resources() -> PathBuf {
        // The FMUs ship the arm files under resources/arms/; here they are in arms/.
        Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
    }

    #[test]
    fn shipped_arms_load_and_validate() {
        for name in SHIPPED {
            let arm = ArmDescription::load(name, Some(&resources())).unwrap();
            assert_eq!(arm.name, name);
            assert_eq!(arm.bodies.len(), JOINTS);
            assert_eq!(
                arm.bodies.iter().filter(|b| b.flexible.is_some()).count(),
                2
            );
        }
        let orbit = ArmDescription::load("orbit9", Some(&resources())).unwrap();
        assert_eq!(orbit.base.kind, BaseKind::FreeFloating);
        assert_eq!(orbit.gravity, [0.0; 3]);
        assert!(orbit.base.inertial.mass >= 1000.0);
        let lab = ArmDescription::load("lab9", Some(&resources())).unwrap();
        assert_eq!(lab.base.kind, BaseKind::Fixed);
        assert_eq!(lab.gravity, [0.0, 0.0, -9.81]);
        assert_ne!(orbit.content_hash(), lab.content_hash());
    }

    #[test]
    fn errors_name_the_file_and_the_problem() {
        let err = ArmDescription::load("/nonexistent/arm.toml", None)
            .unwrap_err()
            .0;
        assert!(err.contains("/nonexistent/arm.toml"), "{err}");
        let text = std::fs::read_to_string(shipped_dir().join("lab9.toml")).unwrap();
        let bad = text.replacen("gear_ratio = ", "gear_ratio = -", 1);
        let err = ArmDescription::from_toml(&bad, "bad.toml").unwrap_err().0;
        assert!(
            err.contains("bad.toml") && err.contains("gear_ratio"),
            "{err}"
        );
        let err = ArmDescription::from_toml("name = 3", "x.toml")
            .unwrap_err()
            .0;
        assert!(err.contains("x.toml"), "{err}");
        let err = ArmDescription::load("lab9", None).unwrap_err().0;
        assert!(err.contains("resources"), "{err}");
    }

    #[test]
    fn a_path_that_is_no_regular_file_is_refused_naming_it_and_what_it_is() {
        let fifo = std::env::temp_dir().join(format!("arm_fifo_{}", std::process::id()));
        let _ = std::fs::remove_file(&fifo);
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let fifo_name = fifo.display().to_string();
        for (path, what) in [
            (fifo_name.as_str(), "a FIFO"),
            ("/dev/zero", "a character device"),
            ("/dev/urandom", "a character device"),
            ("/tmp", "a folder"),
        ] {
            let err = ArmDescription::load(path, None).unwrap_err().0;
            assert!(
                err.contains(&format!("arm description {path}: {what}")),
                "{err}"
            );
        }
        std::fs::remove_file(&fifo).unwrap();
    }

    #[test]
    fn cylinder_inertia_is_the_textbook_formula() {
        let p = Payload {
            mass: 0.5,
            radius: 0.035,
            height: 0.2,
            com: [0.0; 3],
        };
        let i = p.inertia(2.0);
        assert!((i[2] - 2.0 * 0.035f64.powi(2) / 2.0).abs() < 1e-15);
        assert!((i[0] - 2.0 * (3.0 * 0.035f64.powi(2) + 0.04) / 12.0).abs() < 1e-15);
    }
}
