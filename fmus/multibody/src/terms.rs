//! The terms of the equations of motion of one body in the floating frame of reference:
//! the mass matrix (7)-(8) with its rigid-flexible coupling blocks, the complete quadratic
//! velocity vector (19), and the generalized gravity and elastic forces.
//!
//! With the velocity coordinates v = (ṙ, ω̄, q̇_f) (inertial ṙ, body-axes ω̄) the velocity of a
//! material point at body position u = u0 + S q_f is ṙ − A ũ ω̄ + A S q̇_f, so d'Alembert's
//! principle gives M v̇ + q_v = Q with
//!   M = ∫ρ [1, −Aũ, AS]ᵀ [1, −Aũ, AS],
//!   q_v = ∫ρ [1, −Aũ, AS]ᵀ A (ω̃ω̃u + 2 ω̃ S q̇_f),
//! which this module evaluates from the modal integrals (no integration at run time).

use crate::model::BodyModel;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    v.cross_matrix()
}

fn levi_civita(a: usize, b: usize, c: usize) -> f64 {
    match (a, b, c) {
        (0, 1, 2) | (1, 2, 0) | (2, 0, 1) => 1.0,
        (0, 2, 1) | (2, 1, 0) | (1, 0, 2) => -1.0,
        _ => 0.0,
    }
}

/// The deformation-dependent inertia quantities of one body.
pub struct BodyInertia {
    /// ∫ρ u: first moment about the body origin, body axes.
    pub first_moment: Vector3<f64>,
    /// ∫ρ ũᵀũ: inertia about the body origin, body axes.
    pub inertia: Matrix3<f64>,
    /// ∫ρ S (3×n).
    pub modal_first_moment: DMatrix<f64>,
    /// ∫ρ ũ S (3×n).
    pub rotation_modal: DMatrix<f64>,
    /// ∫ρ SᵀS (n×n).
    pub modal_mass: DMatrix<f64>,
    /// G[k][l] = ∫ρ u_k S_l (n), for the quadratic velocity terms.
    pub position_shape: [[DVector<f64>; 3]; 3],
}

pub fn body_inertia(body: &BodyModel, qf: &DVector<f64>) -> BodyInertia {
    let n = body.modal_count();
    let empty = || DVector::<f64>::zeros(n);
    let mut g: [[DVector<f64>; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| empty()));
    let mut first_moment = body.first_moment;
    let mut second = body.second_moment;
    let mut modal_first_moment = DMatrix::zeros(3, n);
    let mut modal_mass = DMatrix::zeros(n, n);
    if let Some(m) = &body.modes {
        first_moment += &m.first_moment * qf;
        modal_first_moment.copy_from(&m.first_moment);
        for k in 0..3 {
            modal_mass += &m.shape_products[k][k];
            for l in 0..3 {
                // ∫ρ u_k S_l = ∫ρ u0_k S_l + q_fᵀ ∫ρ S_kᵀ S_l
                g[k][l] = &m.position_shape[k][l] + m.shape_products[k][l].transpose() * qf;
            }
        }
        for k in 0..3 {
            for l in 0..3 {
                // ∫ρ u_k u_l = E0 + u0_k·S_l q + u0_l·S_k q + qᵀ S_kᵀS_l q
                second[(k, l)] += m.position_shape[k][l].dot(qf)
                    + m.position_shape[l][k].dot(qf)
                    + qf.dot(&(&m.shape_products[k][l] * qf));
            }
        }
    }
    let inertia = Matrix3::identity() * second.trace() - second;
    let mut rotation_modal = DMatrix::zeros(3, n);
    for j in 0..n {
        for a in 0..3 {
            let mut sum = 0.0;
            for b in 0..3 {
                for c in 0..3 {
                    let e = levi_civita(a, b, c);
                    if e != 0.0 {
                        sum += e * g[b][c][j];
                    }
                }
            }
            rotation_modal[(a, j)] = sum;
        }
    }
    BodyInertia {
        first_moment,
        inertia,
        modal_first_moment,
        rotation_modal,
        modal_mass,
        position_shape: g,
    }
}

/// The body's mass matrix in (ṙ, ω̄, q̇_f), (7)-(8), written into `m` ((6+n)²).
pub fn mass_matrix(
    body: &BodyModel,
    bi: &BodyInertia,
    rotation: &Matrix3<f64>,
    m: &mut DMatrix<f64>,
) {
    let n = body.modal_count();
    m.fill(0.0);
    for i in 0..3 {
        m[(i, i)] = body.mass;
    }
    let m_rtheta = -rotation * skew(&bi.first_moment);
    m.view_mut((0, 3), (3, 3)).copy_from(&m_rtheta);
    m.view_mut((3, 0), (3, 3)).copy_from(&m_rtheta.transpose());
    m.view_mut((3, 3), (3, 3)).copy_from(&bi.inertia);
    if n > 0 {
        let m_rf = rotation * &bi.modal_first_moment;
        m.view_mut((0, 6), (3, n)).copy_from(&m_rf);
        m.view_mut((6, 0), (n, 3)).copy_from(&m_rf.transpose());
        m.view_mut((3, 6), (3, n)).copy_from(&bi.rotation_modal);
        m.view_mut((6, 3), (n, 3))
            .copy_from(&bi.rotation_modal.transpose());
        m.view_mut((6, 6), (n, n)).copy_from(&bi.modal_mass);
    }
}

/// The quadratic velocity vector q_v (the left-hand-side convention M v̇ + q_v = Q), (19).
pub fn quadratic_velocity(
    body: &BodyModel,
    bi: &BodyInertia,
    rotation: &Matrix3<f64>,
    omega: &Vector3<f64>,
    qf_dot: &DVector<f64>,
    out: &mut DVector<f64>,
) {
    let n = body.modal_count();
    let w = omega;
    let deformation_rate_moment = &bi.modal_first_moment * qf_dot; // ∫ρ S q̇_f
    let r_part =
        rotation * (w.cross(&w.cross(&bi.first_moment)) + 2.0 * w.cross(&deformation_rate_moment));
    // C_kl = ∫ρ u_k (S q̇_f)_l
    let mut c = Matrix3::zeros();
    if n > 0 {
        for k in 0..3 {
            for l in 0..3 {
                c[(k, l)] = bi.position_shape[k][l].dot(qf_dot);
            }
        }
    }
    // ∫ρ u × (ω × (ω × u)) = ω × (I ω); 2 ∫ρ u × (ω × ḋ) = 2 (ω tr C − Cᵀ ω)
    let theta_part = w.cross(&(bi.inertia * w)) + 2.0 * (w * c.trace() - c.transpose() * w);
    out.fill(0.0);
    out.fixed_rows_mut::<3>(0).copy_from(&r_part);
    out.fixed_rows_mut::<3>(3).copy_from(&theta_part);
    if let Some(m) = &body.modes {
        let w2 = w.norm_squared();
        for j in 0..n {
            // ∫ρ S_jᵀ (ω(ω·u) − |ω|² u)
            let mut centrifugal = 0.0;
            for l in 0..3 {
                for k in 0..3 {
                    centrifugal += w[l] * w[k] * bi.position_shape[k][l][j];
                }
                centrifugal -= w2 * bi.position_shape[l][l][j];
            }
            // 2 ∫ρ S_jᵀ (ω × S q̇_f)
            let mut coriolis = 0.0;
            for l in 0..3 {
                for mm in 0..3 {
                    for k in 0..3 {
                        let e = levi_civita(l, mm, k);
                        if e != 0.0 {
                            let row = m.shape_products[l][k].row(j);
                            coriolis += e * w[mm] * row.dot(&qf_dot.transpose());
                        }
                    }
                }
            }
            out[6 + j] = centrifugal + 2.0 * coriolis;
        }
    }
}

/// Generalized gravity force: δW = ∫ρ gᵀ δr_P.
pub fn gravity_force(
    body: &BodyModel,
    bi: &BodyInertia,
    rotation: &Matrix3<f64>,
    gravity: &Vector3<f64>,
    out: &mut DVector<f64>,
) {
    let g_body = rotation.transpose() * gravity;
    out.fixed_rows_mut::<3>(0)
        .add_assign(&(body.mass * gravity));
    out.fixed_rows_mut::<3>(3)
        .add_assign(&bi.first_moment.cross(&g_body));
    let n = body.modal_count();
    if n > 0 {
        let qf_force = bi.modal_first_moment.transpose() * g_body;
        let mut tail = out.rows_mut(6, n);
        tail += qf_force;
    }
}

use std::ops::AddAssign;
