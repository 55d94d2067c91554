//! The controller's rigid model of the arm on its base. On a fixed base (lab9) the base frame
//! is the inertial frame. On a free-floating base (orbit9, a spacecraft) the joints' motion
//! turns and shifts the base: the reference generator predicts that reaction from momentum
//! conservation (the arm starts at rest and nothing acts on its base, Umetani and Yoshida
//! 1989), moves the end effector by the generalized Jacobian, and the laws' feedforward is
//! the free-floating inverse dynamics instead of the fixed-base one. Without it the IK's
//! joint path is the fixed-base one, and orbit9's base reaction (up to 7 mrad of attitude,
//! on a 15 m arm) put the end effector 80 mm off the task.

use nalgebra::{SMatrix, UnitQuaternion, Vector3};
use rigid_arm::spatial::{angular, linear, Motion};
use rigid_arm::{
    FloatingArm, FloatingConfiguration, JointVector, PositionJacobian, RigidArm, Workspace, JOINTS,
};
use serde::{Deserialize, Serialize};

/// The arm model the controller's reference and laws use.
#[derive(Clone, Copy, Debug)]
pub enum ArmModel<'a> {
    FixedBase(&'a RigidArm),
    FreeFloating(&'a FloatingArm),
}

/// Where the reference puts the base: its origin in the inertial frame and its attitude
/// (base axes to inertial axes). At the inertial origin for a fixed base.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BasePose {
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
}

impl Default for BasePose {
    fn default() -> Self {
        Self {
            position: Vector3::zeros(),
            orientation: UnitQuaternion::identity(),
        }
    }
}

impl BasePose {
    /// Refuses a pose that is not one: non-finite, or an attitude that is not a unit
    /// quaternion (a restored state is not normalised silently).
    pub fn check(&self) -> Result<(), String> {
        let q = self.orientation.quaternion();
        if !(self.position.iter().all(|x| x.is_finite()) && q.coords.iter().all(|x| x.is_finite()))
        {
            return Err("the base pose is not finite".into());
        }
        if (q.norm() - 1.0).abs() > 1e-9 {
            return Err(format!(
                "the base attitude's quaternion has norm {}, not 1",
                q.norm()
            ));
        }
        Ok(())
    }

    /// The floating model's configuration with the base here and the joints at `joints`.
    pub fn configuration(&self, joints: &JointVector) -> FloatingConfiguration {
        FloatingConfiguration {
            base_position: self.position,
            base_orientation: self.orientation,
            joints: *joints,
        }
    }

    /// `point` (inertial frame) in base coordinates.
    pub fn to_base(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.orientation
            .inverse_transform_vector(&(point - self.position))
    }

    /// The pose after the base has moved at `twist` (base axes) for `h`, explicitly as the
    /// reference's joints are.
    pub fn moved(&self, twist: &Motion, h: f64) -> Self {
        Self {
            position: self.position + self.orientation * (h * linear(twist)),
            orientation: self.orientation * UnitQuaternion::from_scaled_axis(h * angular(twist)),
        }
    }
}

/// The end effector at a pose of the joints: where it is, how the joint rates move it, and
/// (on a free-floating base) how they move the base.
pub struct EndEffector {
    pub position: Vector3<f64>,
    pub jacobian: PositionJacobian,
    /// `H_b⁻¹ H_bm` at the joints: the base twist is `-H_b⁻¹ H_bm q̇` (free-floating base).
    base_coupling: Option<SMatrix<f64, 6, JOINTS>>,
}

impl EndEffector {
    /// The base pose after the joints have moved from this pose at `dq` for `h`: unchanged
    /// on a fixed base, moved by the momentum-conserving twist on a free-floating one.
    pub fn moved_base(&self, base: &BasePose, dq: &JointVector, h: f64) -> BasePose {
        match &self.base_coupling {
            None => *base,
            Some(coupling) => base.moved(&-(coupling * dq), h),
        }
    }
}

impl<'a> ArmModel<'a> {
    /// The fixed-base model of the chain (the arm relative to its base).
    pub fn arm(&self) -> &'a RigidArm {
        match self {
            ArmModel::FixedBase(arm) => arm,
            ArmModel::FreeFloating(floating) => floating.arm(),
        }
    }

    /// The end-effector position at `q` with the base at `base`, and the map from the joint
    /// rates to its velocity: the position Jacobian on a fixed base, the generalized
    /// Jacobian's position rows on a free-floating one (the base's reaction included).
    pub fn end_effector(
        &self,
        ws: &mut Workspace,
        base: &BasePose,
        q: &JointVector,
    ) -> EndEffector {
        match self {
            ArmModel::FixedBase(arm) => EndEffector {
                position: arm.end_effector_position(ws, q),
                jacobian: arm.position_jacobian(ws, q),
                base_coupling: None,
            },
            ArmModel::FreeFloating(floating) => {
                let config = base.configuration(q);
                let position = floating
                    .end_effector_placement(ws, &config)
                    .translation
                    .vector;
                // One solve with H_b for the Jacobian and the base's motion both.
                let coupling = floating.base_coupling(ws, q);
                let jacobian = floating
                    .generalized_jacobian_with(ws, &config, &coupling)
                    .fixed_rows::<3>(0)
                    .into_owned();
                EndEffector {
                    position,
                    jacobian,
                    base_coupling: Some(coupling),
                }
            }
        }
    }

    /// The joint torques for (q, q̇, q̈) on the arm's own base (the model's payload): the
    /// RNEA on a fixed base, the free-floating inverse dynamics at zero momentum on a
    /// floating one.
    pub fn inverse_dynamics(
        &self,
        ws: &mut Workspace,
        base: &BasePose,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
    ) -> JointVector {
        match self {
            ArmModel::FixedBase(arm) => arm.rnea(ws, q, dq, ddq),
            ArmModel::FreeFloating(floating) => {
                floating
                    .free_floating_inverse_dynamics(ws, &base.configuration(q), dq, ddq)
                    .torque
            }
        }
    }

    /// What the free-floating base changes in the inverse dynamics at (q, q̇, q̈): the
    /// free-floating torque less the fixed-base one (both with the model's payload). Zero on
    /// a fixed base.
    pub fn base_reaction_torque(
        &self,
        ws: &mut Workspace,
        base: &BasePose,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
    ) -> JointVector {
        match self {
            ArmModel::FixedBase(_) => JointVector::zeros(),
            ArmModel::FreeFloating(floating) => {
                self.inverse_dynamics(ws, base, q, dq, ddq) - floating.arm().rnea(ws, q, dq, ddq)
            }
        }
    }

    /// The joint-space mass matrix the law's tracking energy is measured with: M on a fixed
    /// base, the generalized inertia H* on a free-floating one.
    pub fn joint_inertia(&self, ws: &mut Workspace, q: &JointVector) -> rigid_arm::JointMatrix {
        match self {
            ArmModel::FixedBase(arm) => arm.crba(ws, q),
            ArmModel::FreeFloating(floating) => floating.generalized_inertia(ws, q),
        }
    }
}
