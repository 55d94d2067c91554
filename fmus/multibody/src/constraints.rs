//! Revolute joints as constraints on body coordinates: the position constraint (14) (the
//! child's origin at the parent's, possibly deflected, joint point; 3 equations) and the
//! attitude constraint (15) (the child's axis perpendicular to the two reference vectors of
//! the parent's joint frame; 2 equations), with their velocity Jacobians and the
//! velocity-product terms of their second derivatives (the right-hand side γ of (22)).
//! The joint angle, measured between the same frames, with its Jacobian.
//!
//! On a flexible parent the joint frame moves with the link's deflection S q_f at the
//! attachment point and turns by the small rotation Θ q_f of the cross-section there, so
//! the modes couple into the chain.

use crate::model::{ArmModel, JointModel};
use crate::state::{BodyFrame, Coordinates};
use crate::terms::skew;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// One block of constraint rows: its residual, its Jacobian split into the column ranges
/// of the bodies (and rotors) it involves, and its velocity-product term.
#[derive(Clone, Debug)]
pub struct ConstraintBlock {
    pub value: DVector<f64>,
    /// (first velocity column, Jacobian block rows × width)
    pub parts: Vec<(usize, DMatrix<f64>)>,
    /// Velocity-product part of the second time derivative: Φ̈ = J v̇ + this.
    pub velocity_product: DVector<f64>,
}

impl ConstraintBlock {
    pub fn rows(&self) -> usize {
        self.value.len()
    }

    pub fn rate(&self, velocity: &DVector<f64>) -> DVector<f64> {
        let mut r = DVector::zeros(self.rows());
        for (offset, jac) in &self.parts {
            r += jac * velocity.rows(*offset, jac.ncols());
        }
        r
    }
}

/// The parent side of a joint: the inertial frame, or a body.
struct Side {
    frame: BodyFrame,
    body: Option<usize>,
    qf: DVector<f64>,
    qf_dot: DVector<f64>,
}

/// A scalar (A_p x_p)·(A_c y_c) between a (deformable) parent vector and a child vector,
/// with its Jacobian rows and velocity-product term.
struct DotTerm {
    value: f64,
    parent_omega: Vector3<f64>,
    parent_modal: DVector<f64>,
    child_omega: Vector3<f64>,
    velocity_product: f64,
}

/// Everything measured across one joint.
pub struct JointTerms {
    pub block: ConstraintBlock,
    /// Joint angle measured from the parent's joint frame, unwrapped near `reference`.
    pub angle: f64,
    pub angle_rate: f64,
    /// (column, Jacobian row) parts of the joint angle, and its velocity-product term.
    pub angle_parts: Vec<(usize, DVector<f64>)>,
    pub angle_velocity_product: f64,
}

fn wrap(angle: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    angle - two_pi * ((angle + std::f64::consts::PI) / two_pi).floor()
}

impl ArmModel {
    fn side(&self, c: &Coordinates, body: Option<usize>) -> Side {
        match body {
            None => Side {
                frame: BodyFrame {
                    origin: Vector3::zeros(),
                    rotation: Matrix3::identity(),
                    linear_velocity: Vector3::zeros(),
                    angular_velocity: Vector3::zeros(),
                },
                body: None,
                qf: DVector::zeros(0),
                qf_dot: DVector::zeros(0),
            },
            Some(b) => {
                let (qf, qf_dot) = self.modal(c, b);
                Side {
                    frame: self.body_frame(c, b),
                    body: Some(b),
                    qf,
                    qf_dot,
                }
            }
        }
    }

    fn dot_term(
        joint: &JointModel,
        parent: &Side,
        child: &BodyFrame,
        x0: &Vector3<f64>,
        y_child: &Vector3<f64>,
    ) -> DotTerm {
        let (theta, theta_dot, slope) = match &joint.attachment {
            Some(a) if parent.qf.len() == a.slope.ncols() => {
                let s = &a.slope;
                (
                    Vector3::from_iterator((s * &parent.qf).iter().copied()),
                    Vector3::from_iterator((s * &parent.qf_dot).iter().copied()),
                    Some(s),
                )
            }
            _ => (Vector3::zeros(), Vector3::zeros(), None),
        };
        let ap = &parent.frame.rotation;
        let ac = &child.rotation;
        let wp = &parent.frame.angular_velocity;
        let wc = &child.angular_velocity;
        let x_p = x0 + theta.cross(x0);
        let x_p_dot = theta_dot.cross(x0);
        let x = ap * x_p;
        let y = ac * y_child;
        let y_in_parent = ap.transpose() * y;
        let x_in_child = ac.transpose() * x;
        let x_dot = ap * (wp.cross(&x_p) + x_p_dot);
        let y_dot = ac * wc.cross(y_child);
        let x_vp = ap * (wp.cross(&wp.cross(&x_p)) + 2.0 * wp.cross(&x_p_dot));
        let y_vp = ac * wc.cross(&wc.cross(y_child));
        let parent_modal = match slope {
            // d/dt x_p = (Θ q̇_f) × x0, so the row is (x0 × Y_p)ᵀ Θ.
            Some(s) => {
                s.transpose() * DVector::from_iterator(3, x0.cross(&y_in_parent).iter().copied())
            }
            None => DVector::zeros(0),
        };
        DotTerm {
            value: x.dot(&y),
            parent_omega: x_p.cross(&y_in_parent),
            parent_modal,
            child_omega: y_child.cross(&x_in_child),
            velocity_product: x_vp.dot(&y) + 2.0 * x_dot.dot(&y_dot) + x.dot(&y_vp),
        }
    }

    /// The constraint rows and the angle of joint `j`; `reference` is an angle near the
    /// expected one (the last accepted value) for unwrapping beyond ±π.
    pub fn joint_terms(&self, c: &Coordinates, j: usize, reference: f64) -> JointTerms {
        let joint = &self.joints[j];
        let parent = self.side(c, joint.parent);
        let child = self.body_frame(c, joint.child);
        let np = parent.qf.len();
        let (shape_q, shape_qdot, shape) = match &joint.attachment {
            Some(a) if np == a.shape.ncols() => (
                Vector3::from_iterator((&a.shape * &parent.qf).iter().copied()),
                Vector3::from_iterator((&a.shape * &parent.qf_dot).iter().copied()),
                Some(&a.shape),
            ),
            _ => (Vector3::zeros(), Vector3::zeros(), None),
        };
        let ap = &parent.frame.rotation;
        let wp = &parent.frame.angular_velocity;
        let u_joint = joint.origin + shape_q;

        // Position constraint (14): r_c − r_p − A_p ū_J = 0.
        let pos_value = child.origin - parent.frame.origin - ap * u_joint;
        let pos_vp = -(ap * (wp.cross(&wp.cross(&u_joint)) + 2.0 * wp.cross(&shape_qdot)));

        // Attitude constraint (15) and the angle, from the same dot products.
        let e1 = joint.rotation * joint.b1;
        let e2 = joint.rotation * joint.b2;
        let att1 = Self::dot_term(joint, &parent, &child, &e1, &joint.axis);
        let att2 = Self::dot_term(joint, &parent, &child, &e2, &joint.axis);
        let cos_term = Self::dot_term(joint, &parent, &child, &e1, &joint.b1);
        let sin_term = Self::dot_term(joint, &parent, &child, &e2, &joint.b1);

        let child_width = 6 + self.bodies[joint.child].modal_count();
        let child_col = self.velocity_offset[joint.child];
        let mut child_jac = DMatrix::zeros(5, child_width);
        for i in 0..3 {
            child_jac[(i, i)] = 1.0;
        }
        for (row, t) in [(3, &att1), (4, &att2)] {
            for k in 0..3 {
                child_jac[(row, 3 + k)] = t.child_omega[k];
            }
        }
        let mut parts = Vec::with_capacity(2);
        if let Some(pb) = parent.body {
            let width = 6 + np;
            let mut parent_jac = DMatrix::zeros(5, width);
            for i in 0..3 {
                parent_jac[(i, i)] = -1.0;
            }
            parent_jac
                .view_mut((0, 3), (3, 3))
                .copy_from(&(ap * skew(&u_joint)));
            if let Some(s) = shape {
                parent_jac.view_mut((0, 6), (3, np)).copy_from(&(-(ap * s)));
            }
            for (row, t) in [(3, &att1), (4, &att2)] {
                for k in 0..3 {
                    parent_jac[(row, 3 + k)] = t.parent_omega[k];
                }
                for k in 0..t.parent_modal.len() {
                    parent_jac[(row, 6 + k)] = t.parent_modal[k];
                }
            }
            parts.push((self.velocity_offset[pb], parent_jac));
        }
        parts.push((child_col, child_jac));
        let value = DVector::from_vec(vec![
            pos_value[0],
            pos_value[1],
            pos_value[2],
            att1.value,
            att2.value,
        ]);
        let velocity_product = DVector::from_vec(vec![
            pos_vp[0],
            pos_vp[1],
            pos_vp[2],
            att1.velocity_product,
            att2.velocity_product,
        ]);

        // Joint angle q = atan2(s, c) and its derivatives.
        let (s, co) = (sin_term.value, cos_term.value);
        let rho2 = s * s + co * co;
        let angle = reference + wrap(s.atan2(co) - reference);
        let row = |t: &DotTerm, parent: bool| -> DVector<f64> {
            if parent {
                let mut r = DVector::zeros(6 + np);
                for k in 0..3 {
                    r[3 + k] = t.parent_omega[k];
                }
                for k in 0..t.parent_modal.len() {
                    r[6 + k] = t.parent_modal[k];
                }
                r
            } else {
                let mut r = DVector::zeros(child_width);
                for k in 0..3 {
                    r[3 + k] = t.child_omega[k];
                }
                r
            }
        };
        let mut angle_parts = Vec::with_capacity(2);
        let mut s_rate = 0.0;
        let mut c_rate = 0.0;
        if let Some(pb) = parent.body {
            let rs = row(&sin_term, true);
            let rc = row(&cos_term, true);
            let col = self.velocity_offset[pb];
            let v = c.velocity.rows(col, 6 + np);
            s_rate += rs.dot(&v);
            c_rate += rc.dot(&v);
            angle_parts.push((col, (co * rs - s * rc) / rho2));
        }
        let rs = row(&sin_term, false);
        let rc = row(&cos_term, false);
        let v = c.velocity.rows(child_col, child_width);
        s_rate += rs.dot(&v);
        c_rate += rc.dot(&v);
        angle_parts.push((child_col, (co * rs - s * rc) / rho2));
        let angle_rate = (co * s_rate - s * c_rate) / rho2;
        let angle_velocity_product =
            (co * sin_term.velocity_product - s * cos_term.velocity_product) / rho2
                - 2.0 * angle_rate * (co * c_rate + s * s_rate) / rho2;

        JointTerms {
            block: ConstraintBlock {
                value,
                parts,
                velocity_product,
            },
            angle,
            angle_rate,
            angle_parts,
            angle_velocity_product,
        }
    }
}
