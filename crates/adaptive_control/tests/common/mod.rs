//! The lab9 arm and the multi-sine joint reference the closed-loop tests share.

use adaptive_control::JointReference;
use arm::ArmDescription;

pub fn arm() -> ArmDescription {
    ArmDescription::load("lab9", Some(&arm::shipped_dir().join(".."))).unwrap()
}

/// Nine sines of different frequencies: persistently exciting for the payload parameters.
pub fn reference(t: f64) -> JointReference {
    let mut r = JointReference::default();
    for j in 0..9 {
        let (amplitude, w) = (
            0.2 + 0.02 * j as f64,
            std::f64::consts::TAU * (0.3 + 0.05 * j as f64),
        );
        r.q[j] = 0.1 * j as f64 + amplitude * (w * t).sin();
        r.dq[j] = amplitude * w * (w * t).cos();
        r.ddq[j] = -amplitude * w * w * (w * t).sin();
    }
    r
}
