//! Forward kinematics, the end-effector Jacobian and its time variation.

use crate::spatial::{act_inv_motion, angular, cross_motion, linear, motion, Motion};
use crate::{Jacobian, JointVector, PositionJacobian, RigidArm, Workspace, JOINTS};
use nalgebra::{IsometryMatrix3, Rotation3, Vector3, Vector6};

impl RigidArm {
    /// Forward kinematics: `0_M_i = 0_M_λ(i) · λ(i)_M_J(i) · Rot(a_i, q_i)` for every body,
    /// `0_M_ee = 0_M_9 · 9_M_ee` (Featherstone 2008, §4.1), and each joint's motion subspace
    /// in world coordinates `S_i = [p_i × z_i; z_i]` (z_i the axis in world axes through the
    /// body origin p_i). Stores everything in `ws` and returns `0_M_ee`.
    pub fn forward_kinematics(&self, ws: &mut Workspace, q: &JointVector) -> IsometryMatrix3<f64> {
        let mut parent = IsometryMatrix3::identity();
        for i in 0..JOINTS {
            let turn = Rotation3::from_axis_angle(&self.axes[i], q[i]);
            let body = parent * self.joint_placements[i] * turn;
            let axis = body.rotation * self.axes[i].into_inner();
            ws.axes[i] = motion(&body.translation.vector.cross(&axis), &axis);
            ws.placements[i] = body;
            parent = body;
        }
        ws.end_effector = parent * self.end_effector;
        ws.end_effector
    }

    /// The end-effector position in the world, m.
    pub fn end_effector_position(&self, ws: &mut Workspace, q: &JointVector) -> Vector3<f64> {
        self.forward_kinematics(ws, q).translation.vector
    }

    /// The end-effector geometric Jacobian `[ṗ; ω] = J(q) q̇` in world axes (Pinocchio's
    /// `LOCAL_WORLD_ALIGNED`): column i is `[z_i × (p_ee - p_i); z_i]` (Siciliano et al.,
    /// *Robotics*, 2009, eq. (3.30)).
    pub fn end_effector_jacobian(&self, ws: &mut Workspace, q: &JointVector) -> Jacobian {
        let p = self.forward_kinematics(ws, q).translation.vector;
        let mut j = Jacobian::zeros();
        for i in 0..JOINTS {
            j.set_column(i, &shift(&ws.axes[i], &p));
        }
        j
    }

    /// The position rows of [`Self::end_effector_jacobian`]: `ṗ = J_p(q) q̇`.
    pub fn position_jacobian(&self, ws: &mut Workspace, q: &JointVector) -> PositionJacobian {
        self.end_effector_jacobian(ws, q)
            .fixed_rows::<3>(0)
            .into_owned()
    }

    /// `J̇(q, q̇) q̇` of [`Self::end_effector_jacobian`]: the end-effector acceleration at
    /// q̈ = 0, `[p̈; ω̇] = J q̈ + J̇ q̇` (the classical acceleration of the end-effector
    /// origin, world axes; Pinocchio's `getFrameClassicalAcceleration` in
    /// `LOCAL_WORLD_ALIGNED` with a = 0). From the spatial acceleration
    /// `A = Σ_i V_i × S_i q̇_i` (world origin): `p̈ = A_lin + A_ang × p + ω × ṗ`.
    pub fn jacobian_dot_times_velocity(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
    ) -> Vector6<f64> {
        let p = self.forward_kinematics(ws, q).translation.vector;
        let mut velocity = Motion::zeros();
        let mut acceleration = Motion::zeros();
        for i in 0..JOINTS {
            let s = ws.axes[i] * dq[i];
            velocity += s;
            acceleration += cross_motion(&velocity, &s);
        }
        let w = angular(&velocity);
        let v_point = linear(&velocity) + w.cross(&p);
        let a_ang = angular(&acceleration);
        let a_point = linear(&acceleration) + a_ang.cross(&p) + w.cross(&v_point);
        motion(&a_point, &a_ang)
    }

    /// Every body's and the end effector's world placement at q (a convenience over
    /// [`Self::forward_kinematics`]).
    pub fn frame_placements(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
    ) -> ([IsometryMatrix3<f64>; JOINTS], IsometryMatrix3<f64>) {
        let ee = self.forward_kinematics(ws, q);
        (ws.placements, ee)
    }

    /// The motion subspace S_i of every joint expressed in the end-effector frame: the
    /// columns of the end-effector Jacobian in Pinocchio's `LOCAL` convention. Needs
    /// [`Self::forward_kinematics`] first.
    pub(crate) fn local_jacobian(&self, ws: &Workspace) -> Jacobian {
        let mut j = Jacobian::zeros();
        for i in 0..JOINTS {
            j.set_column(i, &act_inv_motion(&ws.end_effector, &ws.axes[i]));
        }
        j
    }
}

/// A motion given at the world origin, as `[velocity of point p; angular]`.
fn shift(m: &Motion, p: &Vector3<f64>) -> Motion {
    let w = angular(m);
    motion(&(linear(m) + w.cross(p)), &w)
}
