//! The floating-base variant of the rigid model: the arm on a 6-DoF free-flyer root whose
//! inertia is the description's `base.inertial` (the spacecraft of `orbit9`, the body the
//! flexible plant in `multibody` lets float). Where [`RigidArm`] holds the base still,
//! [`FloatingArm`] has 6 + 9 = 15 velocity coordinates and the base's reaction on the arm is
//! part of the model.
//!
//! # Coordinates (Pinocchio's `JointModelFreeFlyer`)
//!
//! * Configuration ([`FloatingConfiguration`]): the base frame's origin in the inertial frame,
//!   the base attitude as a unit quaternion (base axes to inertial axes), and the joint
//!   angles. (Pinocchio's q is `[x, y, z, q_x, q_y, q_z, q_w, q_1..q_9]`, scalar last.)
//! * Velocity ([`FloatingVector`]) `v = [v_b; q̇]`: `v_b` is the base's spatial velocity
//!   expressed in the base frame (Pinocchio's `LOCAL`): `[velocity of the base origin;
//!   angular velocity]`, both in base axes. The acceleration is `a = v̇ = [a_b; q̈]`, `a_b`
//!   the base's spatial acceleration in base axes (not the classical acceleration of the
//!   base origin: they differ by `ω × v`).
//! * Generalized force `[w_b; τ]`: `w_b = [force; moment]` on the base, base axes, moment
//!   about the base origin; `τ` the joint torques as in [`RigidArm`].
//! * The momentum and the centroidal map are about the system's centre of mass in inertial
//!   axes (Pinocchio's `computeCentroidalMomentum`, `computeCentroidalMap`); Jacobians map to
//!   `[ṗ; ω]` of the end effector in inertial axes (`LOCAL_WORLD_ALIGNED`).
//!
//! # How it is computed
//!
//! In the base frame the whole chain is the fixed-base model's: at the same joint angles the
//! bodies' placements, inertias and joint axes relative to the base are those [`RigidArm`]
//! computes with the base frame as its world. Spatial quantities are frame-covariant, so the
//! recursions run in base coordinates with the base's velocity and acceleration as the root
//! values; the base pose enters only through gravity (rotated into base axes) and the
//! outputs that are asked for in inertial axes. In particular M depends on the joint angles
//! alone, and its joint block is the fixed-base M.
//!
//! The rotors' armature is Pinocchio's `model.armature`: added to the joint block's diagonal
//! only, so it carries no momentum and does not couple to the base (the rotors' gyroscopic
//! reaction on the base is neglected, as in Spong's reduced model).
//!
//! After a call, the [`Workspace`] holds the bodies' quantities in BASE coordinates.

use crate::spatial::{act_force, cross_force, cross_motion, motion, Force, Motion};
use crate::{
    Jacobian, JointVector, PayloadParameters, RigidArm, SpatialInertia, Workspace, JOINTS,
};
use arm::ArmDescription;
use nalgebra::{
    IsometryMatrix3, Matrix3, Matrix6, Point3, Rotation3, SMatrix, SVector, Translation3,
    UnitQuaternion, Vector3,
};

/// The number of velocity coordinates: the base's 6 and the joints'.
pub const FLOATING_DOF: usize = 6 + JOINTS;

/// A velocity, acceleration or generalized force `[base (6); joints (9)]`.
pub type FloatingVector = SVector<f64, FLOATING_DOF>;

/// The mass matrix with the base, 15 x 15.
pub type FloatingMatrix = SMatrix<f64, FLOATING_DOF, FLOATING_DOF>;

/// A 6 x 15 map from the velocity `[v_b; q̇]`: the centroidal map, the end-effector Jacobian.
pub type FloatingJacobian = SMatrix<f64, 6, FLOATING_DOF>;

/// The base rows of the mass matrix split as `[H_b | H_bm]` (Umetani and Yoshida's notation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseRows {
    /// `H_b`, 6 x 6: the composite inertia of base, arm and payload in base coordinates.
    pub base: Matrix6<f64>,
    /// `H_bm`, 6 x 9: the system's momentum (base coordinates) per unit joint rate.
    pub coupling: SMatrix<f64, 6, JOINTS>,
    /// The composite inertia of the whole system in base coordinates (its matrix is `H_b`).
    pub composite: SpatialInertia,
}

/// The base pose and the joint angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloatingConfiguration {
    /// The base frame's origin in the inertial frame, m.
    pub base_position: Vector3<f64>,
    /// The base attitude: base axes to inertial axes.
    pub base_orientation: UnitQuaternion<f64>,
    pub joints: JointVector,
}

impl FloatingConfiguration {
    /// The base at the inertial origin, aligned with the inertial axes.
    pub fn at_origin(joints: JointVector) -> Self {
        Self {
            base_position: Vector3::zeros(),
            base_orientation: UnitQuaternion::identity(),
            joints,
        }
    }

    /// `0_M_b`: the base frame in the inertial frame.
    pub fn base_placement(&self) -> IsometryMatrix3<f64> {
        IsometryMatrix3::from_parts(
            Translation3::from(self.base_position),
            self.base_orientation.to_rotation_matrix(),
        )
    }
}

/// `[base; joints]` from its two parts.
pub fn floating_vector(base: &Motion, joints: &JointVector) -> FloatingVector {
    let mut v = FloatingVector::zeros();
    v.fixed_rows_mut::<6>(0).copy_from(base);
    v.fixed_rows_mut::<JOINTS>(6).copy_from(joints);
    v
}

/// The base part (rows 0..6) of a [`FloatingVector`].
pub fn base_part(v: &FloatingVector) -> Motion {
    v.fixed_rows::<6>(0).into_owned()
}

/// The joint part (rows 6..15) of a [`FloatingVector`].
pub fn joint_part(v: &FloatingVector) -> JointVector {
    v.fixed_rows::<JOINTS>(6).into_owned()
}

/// The rigid arm on a free-flying base (module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct FloatingArm {
    arm: RigidArm,
    /// The base's inertia in the base frame.
    base: SpatialInertia,
}

impl FloatingArm {
    /// The floating model of `description` carrying `payload`, the base's inertia from
    /// `description.base.inertial`, whatever `base.kind` says (a fixed arm can be studied
    /// as if it floated). Fails as [`RigidArm::new`] does.
    pub fn new(description: &ArmDescription, payload: &PayloadParameters) -> Result<Self, String> {
        let arm = RigidArm::new(description, payload)?;
        let base = crate::inertia_of(&description.base.inertial);
        Ok(Self { arm, base })
    }

    /// The fixed-base model of the same arm (the floating model's chain relative to the base).
    pub fn arm(&self) -> &RigidArm {
        &self.arm
    }

    /// Replaces the payload (validated as in [`RigidArm::new`]).
    pub fn set_payload(&mut self, payload: &PayloadParameters) -> Result<(), String> {
        self.arm.set_payload(payload)
    }

    /// The base's inertia in the base frame.
    pub fn base_inertia(&self) -> &SpatialInertia {
        &self.base
    }

    /// Base, arm and payload, kg.
    pub fn total_mass(&self) -> f64 {
        self.arm.links.iter().map(|l| l.mass).sum::<f64>()
            + self.arm.payload_inertia.mass
            + self.base.mass
    }

    /// `0_M_ee`: the end-effector frame in the inertial frame.
    pub fn end_effector_placement(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
    ) -> IsometryMatrix3<f64> {
        config.base_placement() * self.arm.forward_kinematics(ws, &config.joints)
    }

    /// `[H_b | H_bm]` at joint angles q (base coordinates, independent of the base pose):
    /// with the base's motion subspace the identity in base coordinates, `H_b` is the
    /// composite inertia of everything and column j of `H_bm` is `I^C_j S_j`, the momentum
    /// of the bodies that joint j moves (Featherstone 2008, §9.3).
    pub fn base_rows(&self, ws: &mut Workspace, q: &JointVector) -> BaseRows {
        self.arm.update_world_inertias(ws, q, true);
        let mut coupling = SMatrix::<f64, 6, JOINTS>::zeros();
        let mut composite = SpatialInertia::zero();
        for k in (0..JOINTS).rev() {
            composite += ws.inertias[k];
            coupling.set_column(k, &composite.apply(&ws.axes[k]));
        }
        composite += self.base;
        // The sums of transformed rotational inertias are symmetric only up to rounding;
        // M is symmetric exactly (as the fixed-base CRBA's is), so that its users may rely on it.
        let base = composite.matrix();
        BaseRows {
            base: (base + base.transpose()) * 0.5,
            coupling,
            composite,
        }
    }

    /// The composite rigid-body algorithm with the free-flyer root (Featherstone 2008,
    /// Table 6.2, §9.3): `[[H_b, H_bm], [H_bmᵀ, H_m]]`, `H_m` the fixed-base M (armature
    /// included). Depends on q alone (base coordinates). Symmetric, both triangles filled.
    pub fn crba(&self, ws: &mut Workspace, q: &JointVector) -> FloatingMatrix {
        let mut m = FloatingMatrix::zeros();
        m.fixed_view_mut::<JOINTS, JOINTS>(6, 6)
            .copy_from(&self.arm.crba(ws, q));
        let rows = self.base_rows(ws, q);
        m.fixed_view_mut::<6, 6>(0, 0).copy_from(&rows.base);
        m.fixed_view_mut::<6, JOINTS>(0, 6)
            .copy_from(&rows.coupling);
        m.fixed_view_mut::<JOINTS, 6>(6, 0)
            .copy_from(&rows.coupling.transpose());
        m
    }

    /// The recursive Newton–Euler algorithm with the free-flyer root (Featherstone 2008,
    /// Table 5.1 with a floating base, §9.3): the generalized force `[w_b; τ] =
    /// M a + b(q, v)` that produces the acceleration `a = [a_b; q̈]` at velocity
    /// `v = [v_b; q̇]`; `w_b` is the wrench the base needs (zero for a truly free base:
    /// then the motion is the one [`Self::crba`] and this bias determine). Gravity is the
    /// description's, rotated into base axes by the base attitude.
    pub fn rnea(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
        v: &FloatingVector,
        a: &FloatingVector,
    ) -> FloatingVector {
        let (dq, ddq) = (joint_part(v), joint_part(a));
        self.arm.update_world_inertias(ws, &config.joints, true);
        let gravity = config
            .base_orientation
            .inverse_transform_vector(&self.arm.gravity);
        let mut velocity = base_part(v);
        // Gravity as an upward acceleration of the root, as in the fixed-base RNEA; the base's
        // own `V × S v` term vanishes (its velocity is v_b itself).
        let mut acceleration = base_part(a) - motion(&gravity, &Vector3::zeros());
        let mut base_wrench =
            self.base.apply(&acceleration) + cross_force(&velocity, &self.base.apply(&velocity));
        for i in 0..JOINTS {
            let s = ws.axes[i];
            velocity += s * dq[i];
            acceleration += s * ddq[i] + cross_motion(&velocity, &(s * dq[i]));
            let inertia = &ws.inertias[i];
            ws.forces[i] =
                inertia.apply(&acceleration) + cross_force(&velocity, &inertia.apply(&velocity));
            ws.velocities[i] = velocity;
            ws.accelerations[i] = acceleration;
        }
        let mut tau = JointVector::zeros();
        let mut force = Force::zeros();
        for i in (0..JOINTS).rev() {
            force += ws.forces[i];
            tau[i] = ws.axes[i].dot(&force) + self.arm.armature[i] * ddq[i];
        }
        base_wrench += force;
        floating_vector(&base_wrench, &tau)
    }

    /// The system's centre of mass in the inertial frame, m.
    pub fn centre_of_mass(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
    ) -> Vector3<f64> {
        let composite = self.base_rows(ws, &config.joints).composite;
        (config.base_placement() * Point3::from(composite.first_moment / composite.mass)).coords
    }

    /// The total momentum `[linear; angular]` about the system's centre of mass in inertial
    /// axes (Pinocchio's centroidal momentum `h_G`), summed body by body: `Σ I_i V_i` in base
    /// coordinates, then moved to the centre of mass. Conserved when no external wrench acts
    /// (zero gravity, zero base wrench; the joint torques are internal).
    pub fn momentum(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
        v: &FloatingVector,
    ) -> Force {
        let dq = joint_part(v);
        self.arm.update_world_inertias(ws, &config.joints, true);
        let mut velocity = base_part(v);
        let mut momentum = self.base.apply(&velocity);
        let mut composite = self.base;
        for i in 0..JOINTS {
            velocity += ws.axes[i] * dq[i];
            ws.velocities[i] = velocity;
            momentum += ws.inertias[i].apply(&velocity);
            composite += ws.inertias[i];
        }
        act_force(&centroidal_frame(config, &composite), &momentum)
    }

    /// The centroidal momentum matrix `A_G(q)` (Orin, Goswami & Lee 2013): `h_G = A_G v`,
    /// the base rows of M moved from the base origin to the centre of mass in inertial axes,
    /// `A_G = X*_{G←b} [H_b | H_bm]` (Pinocchio's `computeCentroidalMap`).
    pub fn centroidal_map(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
    ) -> FloatingJacobian {
        let rows = self.base_rows(ws, &config.joints);
        let x = centroidal_frame(config, &rows.composite);
        let mut map = FloatingJacobian::zeros();
        for k in 0..6 {
            map.set_column(k, &act_force(&x, &rows.base.column(k).into_owned()));
        }
        for k in 0..JOINTS {
            map.set_column(6 + k, &act_force(&x, &rows.coupling.column(k).into_owned()));
        }
        map
    }

    /// The end-effector Jacobian of the floating arm, `[ṗ; ω] = J v` in inertial axes
    /// (Pinocchio's `getFrameJacobian(..., LOCAL_WORLD_ALIGNED)` with the free flyer):
    /// `[J_b | J_m]`, J_b for the base twist, J_m the fixed-base Jacobian turned into
    /// inertial axes.
    pub fn end_effector_jacobian(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
    ) -> FloatingJacobian {
        let (j_b, j_m) = self.base_frame_jacobians(ws, &config.joints);
        let mut j = FloatingJacobian::zeros();
        j.fixed_view_mut::<6, 6>(0, 0).copy_from(&j_b);
        j.fixed_view_mut::<6, JOINTS>(0, 6).copy_from(&j_m);
        to_inertial_axes(config, &j)
    }

    /// The base twist (base frame, `LOCAL`) that keeps the momentum at zero while the joints
    /// move at q̇: `v_b = -H_b⁻¹ H_bm q̇` (the base's reaction of a free-floating arm that
    /// started at rest, no external wrench). Depends on q alone.
    pub fn momentum_conserving_base_twist(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
    ) -> Motion {
        -(self.base_coupling(ws, q) * dq)
    }

    /// The generalized Jacobian of the end effector (Umetani & Yoshida, "Resolved motion
    /// rate control of space manipulators with generalized Jacobian matrix", IEEE T-RA 5(3),
    /// 1989): `[ṗ; ω] = J* q̇` in inertial axes for a free-floating arm with zero momentum,
    /// `J* = J_m - J_b H_b⁻¹ H_bm`. Depends on the base attitude only through the axes of
    /// the result.
    pub fn generalized_jacobian(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
    ) -> Jacobian {
        let coupling = self.base_coupling(ws, &config.joints);
        self.generalized_jacobian_with(ws, config, &coupling)
    }

    /// [`Self::generalized_jacobian`] with `H_b⁻¹ H_bm` at the configuration's joints given
    /// ([`Self::base_coupling`]), for a caller that needs it for the base's motion too.
    pub fn generalized_jacobian_with(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
        coupling: &SMatrix<f64, 6, JOINTS>,
    ) -> Jacobian {
        let (j_b, j_m) = self.base_frame_jacobians(ws, &config.joints);
        to_inertial_axes(config, &(j_m - j_b * coupling))
    }

    /// The inverse dynamics of the free-floating arm at zero momentum with nothing acting
    /// on its base (Umetani and Yoshida's reduced model, the one a controller of a
    /// free-floating arm needs): the joint torques that give q̈ at q̇, with the base moving
    /// at the momentum-conserving twist `v_b = -H_b⁻¹ H_bm q̇` and accelerating as the zero
    /// base wrench requires. From one [`Self::rnea`] with `a_b = 0`, whose base wrench `w`
    /// the base's acceleration `a_b = -H_b⁻¹ w` cancels: `τ = τ(a_b = 0) + H_bmᵀ a_b`. Equal
    /// to `H* q̈ + c*(q, q̇)`, `H* = H_m - H_bmᵀ H_b⁻¹ H_bm` the generalized inertia.
    pub fn free_floating_inverse_dynamics(
        &self,
        ws: &mut Workspace,
        config: &FloatingConfiguration,
        dq: &JointVector,
        ddq: &JointVector,
    ) -> FreeFloatingMotion {
        let rows = self.base_rows(ws, &config.joints);
        let base = positive_definite_base(&rows);
        let base_twist = -base.solve(&(rows.coupling * dq));
        let fixed_base = self.rnea(
            ws,
            config,
            &floating_vector(&base_twist, dq),
            &floating_vector(&Motion::zeros(), ddq),
        );
        let base_acceleration = -base.solve(&base_part(&fixed_base));
        FreeFloatingMotion {
            torque: joint_part(&fixed_base) + rows.coupling.transpose() * base_acceleration,
            base_twist,
            base_acceleration,
        }
    }

    /// The generalized inertia `H* = H_m - H_bmᵀ H_b⁻¹ H_bm` (Umetani and Yoshida 1989): the
    /// joint-space mass matrix of the free-floating arm at zero momentum, symmetric and
    /// positive definite. Depends on q alone.
    pub fn generalized_inertia(&self, ws: &mut Workspace, q: &JointVector) -> crate::JointMatrix {
        let rows = self.base_rows(ws, q);
        let reduced = self.arm.crba(ws, q)
            - rows.coupling.transpose() * positive_definite_base(&rows).solve(&rows.coupling);
        (reduced + reduced.transpose()) * 0.5
    }

    /// `H_b⁻¹ H_bm`: the base twist per unit joint rate at zero momentum, with the sign
    /// reversed.
    pub fn base_coupling(&self, ws: &mut Workspace, q: &JointVector) -> SMatrix<f64, 6, JOINTS> {
        let rows = self.base_rows(ws, q);
        positive_definite_base(&rows).solve(&rows.coupling)
    }

    /// `(J_b, J_m)` in base axes: `J_b` maps the base twist at the base origin to the
    /// end-effector's `[ṗ; ω]` (`ṗ = v + ω × p_ee`), `J_m` is the fixed-base Jacobian.
    fn base_frame_jacobians(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
    ) -> (Matrix6<f64>, Jacobian) {
        let j_m = self.arm.end_effector_jacobian(ws, q);
        let p = ws.end_effector.translation.vector;
        let mut j_b = Matrix6::identity();
        j_b.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-p.cross_matrix()));
        (j_b, j_m)
    }
}

/// What [`FloatingArm::free_floating_inverse_dynamics`] gives: the joint torques and the
/// base's motion that goes with them (base axes, as [`FloatingVector`]'s base part).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeFloatingMotion {
    pub torque: JointVector,
    /// The base twist that keeps the momentum at zero, `v_b = -H_b⁻¹ H_bm q̇`.
    pub base_twist: Motion,
    /// The base's spatial acceleration `a_b` with no wrench on it.
    pub base_acceleration: Motion,
}

/// The Cholesky factor of `H_b`.
fn positive_definite_base(rows: &BaseRows) -> nalgebra::Cholesky<f64, nalgebra::Const<6>> {
    // H_b is the composite inertia of a base with positive mass and positive-definite
    // rotational inertia (ArmDescription::validate) plus bodies with non-negative ones,
    // so it is positive definite.
    rows.base.cholesky().expect("H_b is positive definite")
}

/// `G_M_b`: the base frame seen from the frame at the centre of mass with inertial axes, so
/// that `act_force` moves a momentum from the base origin in base axes to the centroid in
/// inertial axes. `composite` is the system's inertia in base coordinates.
fn centroidal_frame(
    config: &FloatingConfiguration,
    composite: &SpatialInertia,
) -> IsometryMatrix3<f64> {
    let rotation: Rotation3<f64> = config.base_orientation.to_rotation_matrix();
    let com_in_base = composite.first_moment / composite.mass;
    IsometryMatrix3::from_parts(Translation3::from(-(rotation * com_in_base)), rotation)
}

/// The rows `[ṗ; ω]` of a Jacobian turned from base axes into inertial axes.
fn to_inertial_axes<const C: usize>(
    config: &FloatingConfiguration,
    j: &SMatrix<f64, 6, C>,
) -> SMatrix<f64, 6, C> {
    let r: Matrix3<f64> = *config.base_orientation.to_rotation_matrix().matrix();
    let mut out = *j;
    out.fixed_rows_mut::<3>(0)
        .copy_from(&(r * j.fixed_rows::<3>(0)));
    out.fixed_rows_mut::<3>(3)
        .copy_from(&(r * j.fixed_rows::<3>(3)));
    out
}
