//! Joint-space dynamics `M(q) q̈ + C(q, q̇) q̇ + g(q) = τ` (the paper's (34)), the
//! Slotine–Li torque `M(q) a + C(q, q̇) v + g(q)` of the adaptive law (35), and its payload
//! regressor (37).
//!
//! All algorithms work in world coordinates, like Pinocchio's `computeCoriolisMatrix`:
//! after forward kinematics, body i has the world inertia `I_i`, joint i the world motion
//! subspace `S_i`, and `Ṡ_i = V_i × S_i` (V_i the body's spatial velocity). C is the
//! Christoffel-consistent Coriolis matrix, `C_ij = Σ_k Γ_ijk q̇_k`,
//! `Γ_ijk = ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j - ∂M_jk/∂q_i)`, built body by body as
//! `C = Σ_b J_bᵀ (I_b J̇_b + B(I_b, V_b) J_b)` (Echeandia & Wensing 2021, Theorem 1; see
//! [`crate::spatial::coriolis_bias`]); it makes `Ṁ - 2C` skew-symmetric and equals
//! Pinocchio's `computeCoriolisMatrix`.

use crate::spatial::{
    act_inv_motion, coriolis_bias, coriolis_bias_matrix, coriolis_bias_regressor, cross_motion,
    inertia_regressor, motion, Force, Motion,
};
use crate::{
    JointMatrix, JointVector, PayloadRegressor, RigidArm, SpatialInertia, Workspace, JOINTS,
};
use nalgebra::{Matrix6, Vector3};

/// What a Newton–Euler pass includes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Terms {
    gravity: bool,
    payload: bool,
}

const ALL: Terms = Terms {
    gravity: true,
    payload: true,
};

/// The Slotine–Li torque split by the payload: `M a + C v + g = without_payload + regressor θ`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Regression {
    /// `M a + C v + g` of the arm without its payload (armature included).
    pub without_payload: JointVector,
    /// Y(q, q̇, v, a), 9 x 10: the payload's contribution is `Y θ` for every θ.
    pub regressor: PayloadRegressor,
}

impl RigidArm {
    /// Forward kinematics plus every body's inertia in world coordinates (body 9 with the
    /// payload if `payload`).
    pub(crate) fn update_world_inertias(&self, ws: &mut Workspace, q: &JointVector, payload: bool) {
        self.forward_kinematics(ws, q);
        for i in 0..JOINTS {
            let mut inertia = self.links[i];
            if payload && i + 1 == JOINTS {
                inertia += self.payload_inertia;
            }
            ws.inertias[i] = inertia.transformed(&ws.placements[i]);
        }
    }

    /// The modified recursive Newton–Euler pass of Slotine & Li (Niemeyer & Slotine,
    /// "Performance in adaptive manipulator control", IJRR 10(2), 1991; in the spatial form of
    /// Echeandia & Wensing 2021, Algorithm 2). Forward, in world coordinates, with the
    /// velocity pair (q̇, v):
    ///
    /// ```text
    /// V_i = V_λ(i) + S_i q̇_i                 (body velocity)
    /// W_i = W_λ(i) + S_i v_i                 (reference velocity)
    /// A_i = A_λ(i) + S_i a_i + V_i × S_i v_i, A_0 = -[g; 0]
    /// f_i = I_i A_i + B(I_i, V_i) W_i
    /// ```
    ///
    /// backward: `τ_i = S_iᵀ Σ_{k ≥ i} f_k + N_i² J_rotor,i a_i`. With v = q̇ it is the
    /// textbook RNEA (Featherstone 2008, Table 5.1), since `B(I, V) V = V ×* I V`.
    fn newton_euler(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        velocities: (&JointVector, &JointVector),
        a: &JointVector,
        terms: Terms,
    ) -> JointVector {
        let (dq, v) = velocities;
        self.update_world_inertias(ws, q, terms.payload);
        let mut velocity = Motion::zeros();
        let mut reference = Motion::zeros();
        let mut acceleration = if terms.gravity {
            motion(&(-self.gravity), &Vector3::zeros())
        } else {
            Motion::zeros()
        };
        for i in 0..JOINTS {
            let s = ws.axes[i];
            velocity += s * dq[i];
            reference += s * v[i];
            acceleration += s * a[i] + cross_motion(&velocity, &(s * v[i]));
            let inertia = &ws.inertias[i];
            ws.forces[i] =
                inertia.apply(&acceleration) + coriolis_bias(inertia, &velocity, &reference);
            ws.velocities[i] = velocity;
            ws.reference_velocities[i] = reference;
            ws.accelerations[i] = acceleration;
        }
        let mut tau = JointVector::zeros();
        let mut force = Force::zeros();
        for i in (0..JOINTS).rev() {
            force += ws.forces[i];
            tau[i] = ws.axes[i].dot(&force) + self.armature[i] * a[i];
        }
        tau
    }

    /// The recursive Newton–Euler algorithm (Featherstone 2008, Table 5.1; Luh, Walker &
    /// Paul 1980): the inverse dynamics `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`, armature included.
    pub fn rnea(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
    ) -> JointVector {
        self.newton_euler(ws, q, (dq, dq), ddq, ALL)
    }

    /// The Slotine–Li torque `M(q) a + C(q, q̇) v + g(q)` of the adaptive law (35), in one
    /// modified Newton–Euler pass (see `newton_euler`): v is the reference velocity
    /// `q̇_d - Λ q̃`, a its derivative. C is the Christoffel-consistent Coriolis matrix of
    /// [`Self::coriolis_matrix`].
    pub fn slotine_li(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
        v: &JointVector,
        a: &JointVector,
    ) -> JointVector {
        self.newton_euler(ws, q, (dq, v), a, ALL)
    }

    /// The generalized gravity `g(q) = ∂V/∂q` (RNEA at q̇ = q̈ = 0).
    pub fn generalized_gravity(&self, ws: &mut Workspace, q: &JointVector) -> JointVector {
        let zero = JointVector::zeros();
        self.newton_euler(ws, q, (&zero, &zero), &zero, ALL)
    }

    /// The composite rigid-body algorithm (Featherstone 2008, Table 6.2; Walker & Orin 1982):
    /// `M_ij = S_iᵀ I^C_max(i,j) S_j` with the composite inertia `I^C_k = Σ_{b ≥ k} I_b`,
    /// plus the armature `N_i² J_rotor,i` on the diagonal (Spong 1987). Symmetric, both
    /// triangles filled.
    pub fn crba(&self, ws: &mut Workspace, q: &JointVector) -> JointMatrix {
        self.update_world_inertias(ws, q, true);
        let mut m = JointMatrix::zeros();
        let mut composite = SpatialInertia::zero();
        for k in (0..JOINTS).rev() {
            composite += ws.inertias[k];
            let f = composite.apply(&ws.axes[k]);
            for i in 0..k {
                let mik = ws.axes[i].dot(&f);
                m[(i, k)] = mik;
                m[(k, i)] = mik;
            }
            m[(k, k)] = ws.axes[k].dot(&f) + self.armature[k];
        }
        m
    }

    /// The Coriolis matrix C(q, q̇) with `Ṁ - 2C` skew-symmetric, the Christoffel one
    /// (module documentation), by Pinocchio's `computeCoriolisMatrix` construction
    /// (Echeandia & Wensing 2021, Algorithm 3) with composite quantities
    /// `I^C_k = Σ_{b ≥ k} I_b`, `B^C_k = Σ_{b ≥ k} B(I_b, V_b)`:
    /// `C_ij = S_iᵀ (I^C_k Ṡ_j + B^C_k S_j)`, k = max(i, j), `Ṡ_j = V_j × S_j`.
    /// The armature is constant and adds nothing.
    pub fn coriolis_matrix(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
    ) -> JointMatrix {
        self.update_world_inertias(ws, q, true);
        let mut velocity = Motion::zeros();
        let mut axis_rates = [Motion::zeros(); JOINTS];
        for i in 0..JOINTS {
            velocity += ws.axes[i] * dq[i];
            ws.velocities[i] = velocity;
            axis_rates[i] = cross_motion(&velocity, &ws.axes[i]);
        }
        let mut c = JointMatrix::zeros();
        let mut composite = Matrix6::zeros();
        let mut bias = Matrix6::zeros();
        for k in (0..JOINTS).rev() {
            let inertia = &ws.inertias[k];
            composite += inertia.matrix();
            bias += coriolis_bias_matrix(inertia, &ws.velocities[k]);
            let s = &ws.axes[k];
            // Column k, rows i <= k.
            let column = composite * axis_rates[k] + bias * s;
            for i in 0..=k {
                c[(i, k)] = ws.axes[i].dot(&column);
            }
            // Row k, columns j < k: (I^C_k S_k)·Ṡ_j + (B^C_kᵀ S_k)·S_j.
            let row_inertia = composite * s;
            let row_bias = bias.transpose() * s;
            for j in 0..k {
                c[(k, j)] = row_inertia.dot(&axis_rates[j]) + row_bias.dot(&ws.axes[j]);
            }
        }
        c
    }

    /// The payload regressor of the Slotine–Li torque (the paper's Δ in (37), (38)):
    /// `M a + C v + g = without_payload + Y(q, q̇, v, a) θ` for the payload parameters θ in
    /// the end-effector frame ([`crate::payload`]). The payload is a rigid body on body 9;
    /// with body 9's velocity V, reference velocity W and acceleration A (gravity included)
    /// expressed in the end-effector frame, its force is
    /// `f = I A + B(I, V) W = [A(A) + Φ(V, W)] θ` ([`inertia_regressor`],
    /// [`coriolis_bias_regressor`]), and `Y = J_localᵀ [A(A) + Φ(V, W)]` with `J_local` the
    /// end-effector Jacobian in end-effector coordinates. (Atkeson, An & Hollerbach 1986;
    /// Slotine & Li 1987.) The model's own payload is not used.
    pub fn payload_regressor(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        dq: &JointVector,
        v: &JointVector,
        a: &JointVector,
    ) -> Regression {
        let terms = Terms {
            gravity: true,
            payload: false,
        };
        let without_payload = self.newton_euler(ws, q, (dq, v), a, terms);
        let last = JOINTS - 1;
        let x = &ws.end_effector;
        let velocity = act_inv_motion(x, &ws.velocities[last]);
        let reference = act_inv_motion(x, &ws.reference_velocities[last]);
        let acceleration = act_inv_motion(x, &ws.accelerations[last]);
        let body =
            inertia_regressor(&acceleration) + coriolis_bias_regressor(&velocity, &reference);
        let regressor = self.local_jacobian(ws).transpose() * body;
        Regression {
            without_payload,
            regressor,
        }
    }
}
