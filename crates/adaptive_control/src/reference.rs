//! The internal reference generator of the paper's experiment (section V): `hold` keeps the
//! end effector at its start position while the redundant arm reciprocates in its null
//! space (the water-bottle test), `track` moves the end effector back and forth along a
//! straight line, `external` follows the `ee_ref_pos`/`ee_ref_vel` inputs. The joint-space
//! reference comes from closed-loop inverse kinematics by damped least squares with a
//! null-space term (`rigid_arm::ik`), integrated at the controller's step. On a
//! free-floating arm the IK moves the end effector by the generalized Jacobian and carries
//! the base pose that the joints' motion gives it (`crate::model`).

use crate::model::{ArmModel, BasePose};
use nalgebra::Vector3;
use rigid_arm::{damped_least_squares, JointVector, RigidArm, Workspace};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scenario {
    Hold,
    Track,
    External,
}

impl Scenario {
    /// The scenarios' names, in the order of the controller's `scenario_code` (1, 2, 3).
    pub const NAMES: [&'static str; 3] = ["hold", "track", "external"];

    pub fn parse(name: &str) -> Result<Self, String> {
        match name {
            "hold" => Ok(Self::Hold),
            "track" => Ok(Self::Track),
            "external" => Ok(Self::External),
            other => Err(format!("'{other}' is not one of: hold, track, external")),
        }
    }
}

/// Shape of the reference motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceParameters {
    /// Amplitude of the end effector's reciprocation along x (`track`), m.
    pub amplitude: f64,
    /// Period of the reciprocation (end effector or null space), s.
    pub period: f64,
    /// Amplitude of the null-space reciprocation of the joints (`hold`), rad.
    pub null_amplitude: f64,
    /// Gain of the closed-loop IK on the end-effector position error, 1/s.
    pub ik_gain: f64,
    /// Gain pulling the joints towards the null-space target, 1/s.
    pub null_gain: f64,
    /// Damping of the least-squares inverse, m.
    pub damping: f64,
    /// The largest joint acceleration the reference asks for, per joint, rad/s^2 (0: no
    /// bound). Where the IK's joint rates would change faster, the change of all of them is
    /// scaled down by one factor (the direction of the change is kept) and the end
    /// effector's feedback in the IK takes up the lag: a task that starts at full speed
    /// from rest asks the drives only for accelerations they can give.
    pub max_acceleration: JointVector,
}

/// The generator's design: the scenario and the shape of its motion, checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceGenerator {
    pub scenario: Scenario,
    pub parameters: ReferenceParameters,
}

/// The generator's signals: where the motion started and the joint reference now (the FMU
/// keeps them in its state; the design is made again from its parameters).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceMotion {
    pub start_position: Vector3<f64>,
    pub start_joints: JointVector,
    pub q: JointVector,
    pub dq: JointVector,
    pub ddq: JointVector,
    pub time: f64,
    /// Where the joints' motion has put the base (free-floating arm; at the origin on a
    /// fixed base).
    pub base: BasePose,
}

/// The sign pattern of the null-space reciprocation: neighbouring joints move against each
/// other, which the end-effector task then projects onto the self-motion manifold.
fn null_pattern() -> JointVector {
    JointVector::from_fn(|i, _| if i % 2 == 0 { 1.0 } else { -1.0 })
}

impl ReferenceGenerator {
    pub fn new(scenario: Scenario, parameters: ReferenceParameters) -> Result<Self, String> {
        for (name, x) in [
            ("period", parameters.period),
            ("ik_gain", parameters.ik_gain),
            ("null_gain", parameters.null_gain),
            ("ik_damping", parameters.damping),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(format!("parameter {name} = {x} must be positive"));
            }
        }
        if let Some(i) = parameters
            .max_acceleration
            .iter()
            .position(|x| !(x.is_finite() && *x >= 0.0))
        {
            return Err(format!(
                "parameter reference_acceleration[{}] = {} must be zero (no bound) or positive",
                i + 1,
                parameters.max_acceleration[i]
            ));
        }
        Ok(Self {
            scenario,
            parameters,
        })
    }

    /// The motion at rest at the joint angles `q_start`, at time 0, starting where the
    /// rigid model puts the end effector there.
    pub fn start(
        &self,
        arm: &RigidArm,
        ws: &mut Workspace,
        q_start: &JointVector,
    ) -> ReferenceMotion {
        ReferenceMotion {
            start_position: arm.end_effector_position(ws, q_start),
            start_joints: *q_start,
            q: *q_start,
            dq: JointVector::zeros(),
            ddq: JointVector::zeros(),
            time: 0.0,
            base: BasePose::default(),
        }
    }

    /// The desired end-effector position and velocity at `t`.
    pub fn desired(
        &self,
        motion: &ReferenceMotion,
        t: f64,
        external: (&Vector3<f64>, &Vector3<f64>),
    ) -> (Vector3<f64>, Vector3<f64>) {
        let w = std::f64::consts::TAU / self.parameters.period;
        match self.scenario {
            Scenario::Hold => (motion.start_position, Vector3::zeros()),
            Scenario::Track => {
                let a = self.parameters.amplitude;
                (
                    motion.start_position + Vector3::x() * (a * (w * t).sin()),
                    Vector3::x() * (a * w * (w * t).cos()),
                )
            }
            Scenario::External => (*external.0, *external.1),
        }
    }

    /// The joints' target in the null space at `t`: the start pose, reciprocating with
    /// `null_amplitude` in `hold`. The IK pulls the joints towards it within the self-motion
    /// manifold; the trainer of the neural network uses the same target.
    pub fn null_space_target(&self, motion: &ReferenceMotion, t: f64) -> JointVector {
        let w = std::f64::consts::TAU / self.parameters.period;
        match self.scenario {
            Scenario::Hold => {
                motion.start_joints
                    + null_pattern() * (self.parameters.null_amplitude * (w * t).sin())
            }
            _ => motion.start_joints,
        }
    }

    /// The joint rates `dq` after `previous` a step `h` before, with their change scaled down
    /// to the acceleration bound where it asks for more.
    fn within_acceleration_bound(
        &self,
        previous: &JointVector,
        dq: JointVector,
        h: f64,
    ) -> JointVector {
        let change = dq - previous;
        let excess = change
            .iter()
            .zip(self.parameters.max_acceleration.iter())
            .filter(|(_, bound)| **bound > 0.0)
            .map(|(d, bound)| d.abs() / (bound * h))
            .fold(1.0, f64::max);
        if excess > 1.0 {
            previous + change / excess
        } else {
            dq
        }
    }

    /// Advances the joint reference of `motion` by `h` with closed-loop IK on `model`; on
    /// an error `motion` is unchanged.
    pub fn advance(
        &self,
        motion: &mut ReferenceMotion,
        model: ArmModel<'_>,
        ws: &mut Workspace,
        h: f64,
        external: (&Vector3<f64>, &Vector3<f64>),
    ) -> Result<(), String> {
        let t = motion.time + h;
        let (x_d, v_d) = self.desired(motion, t, external);
        let end_effector = model.end_effector(ws, &motion.base, &motion.q);
        let task = v_d + self.parameters.ik_gain * (x_d - end_effector.position);
        let null_target = self.null_space_target(motion, t);
        let null_velocity = self.parameters.null_gain * (null_target - motion.q);
        let dls = damped_least_squares(&end_effector.jacobian, self.parameters.damping)?;
        let dq = self.within_acceleration_bound(
            &motion.dq,
            dls.pseudo_inverse * task + dls.projector * null_velocity,
            h,
        );
        motion.base = end_effector.moved_base(&motion.base, &dq, h);
        motion.ddq = (dq - motion.dq) / h;
        motion.dq = dq;
        motion.q += h * dq;
        motion.time = t;
        Ok(())
    }
}
