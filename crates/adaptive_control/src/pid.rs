//! The distributed PID baseline (the paper's Fig. 11): one independent PID per joint,
//! τ = K_p q̃_e + K_i ∫ q̃_e + K_d q̃̇_e with q̃_e = q_d − q, no model.

use rigid_arm::JointVector;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PidGains {
    /// N m/rad
    pub proportional: JointVector,
    /// N m/(rad s)
    pub integral: JointVector,
    /// N m s/rad
    pub derivative: JointVector,
}

impl PidGains {
    pub fn validate(&self) -> Result<(), String> {
        for (name, values) in [
            ("Kp", &self.proportional),
            ("Ki", &self.integral),
            ("Kd", &self.derivative),
        ] {
            if let Some(i) = values.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(format!(
                    "gain {name}[{}] = {} must be zero or positive",
                    i + 1,
                    values[i]
                ));
            }
        }
        Ok(())
    }
}

/// The PID's design, its validated gains. The integral of the error is the law's signal,
/// the caller's to keep (the FMU keeps it in its state).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointPid {
    pub gains: PidGains,
}

impl JointPid {
    pub fn new(gains: PidGains) -> Result<Self, String> {
        gains.validate()?;
        Ok(Self { gains })
    }

    /// The torque for the error and its rate, integrating the error over `dt` into
    /// `integral` (zero at the start).
    pub fn step(
        &self,
        integral: &mut JointVector,
        error: &JointVector,
        error_rate: &JointVector,
        dt: f64,
    ) -> JointVector {
        *integral += dt * error;
        self.gains.proportional.component_mul(error)
            + self.gains.integral.component_mul(integral)
            + self.gains.derivative.component_mul(error_rate)
    }
}
