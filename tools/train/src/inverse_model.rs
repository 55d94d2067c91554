//! The flexible arm's quasi-static inverse model, computed with the plant's own code (the
//! `multibody` crate that the plant FMU integrates, the same arm description).
//!
//! Given link-side joint angles q, rates q̇ and accelerations q̈ (the motion the controller
//! wants), the booms of the plant are not straight: gravity and the inertial loads of the
//! motion bend them. Quasi-statically (the boom modes are 1.9 Hz and more, the task's
//! periods seconds), the modal coordinates q_f follow the loads without modal acceleration.
//! [`FlexibleInverseModel::quasi_static`] finds q_f and the motor currents i such that the
//! plant's own dynamics (`ArmModel::evaluate`, gravity, the full coupled mass matrix and
//! quadratic velocity terms of the deflected arm) give
//!
//! * zero modal accelerations, q̈_f = 0 (the deflection is in equilibrium with the loads), and
//! * the wanted joint accelerations q̈,
//!
//! by Newton's method on these 8 + 9 equations (Jacobian by forward differences, reused as a
//! chord while it converges). The joint torque of that motion is τ = N K_t i (link side,
//! rotor inertia included, as the rigid model's armature). The model is the plant's with
//! the arm description's payload, rigid joints (the link angle is what the controller
//! measures, so the joint springs' twist does not move the end effector for given link
//! angles; it is returned as `joint_deflection` = τ / k for a motor-side reference), no
//! friction (the controller's friction compensation and the disturbance observer take it),
//! and the description's base. On the free-floating `orbit9` the base sits at the origin and
//! moves at the twist that keeps the rigid arm's momentum at zero, and its acceleration is
//! what the plant's dynamics give (nothing acts on it): the loads that bend the booms are
//! those of the floating arm, on the shoulder up to twelve times smaller than a held base's.
//! The sample generator poses the problem in the coordinates of the base where the rigid
//! path has put it (`tools/train`: the base's turn is in the rigid path).
//!
//! The end effector of the deflected arm, [`QuasiStatic::end_effector`], is where the plant
//! puts it at these link angles; `tools/train` corrects q until that point is on the
//! desired path.

use arm::{ArmDescription, BaseKind, JOINTS};
use multibody::model::ModeProvider;
use multibody::state::set_quaternion;
use multibody::{ArmModel, Coordinates, Loads, ModelOptions, Solver, Stabilization};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};
use rigid_arm::{FloatingArm, FloatingConfiguration, JointVector, PayloadParameters, RigidArm};

/// The flexible model and the controller's rigid model of one arm.
pub struct FlexibleInverseModel {
    pub flexible: ArmModel,
    pub rigid: RigidArm,
    /// The rigid model on its free-floating base, for an arm whose base floats: it gives the
    /// base's twist at zero momentum and the rigid torques there.
    pub floating: Option<FloatingArm>,
    /// Motor torque per ampere at the link side, N K_t.
    torque_per_current: JointVector,
    joint_stiffness: JointVector,
    /// (body index, first column in the unknowns, modal count) of each flexible body.
    flexible_bodies: Vec<(usize, usize, usize)>,
}

/// The quasi-static state of the flexible arm along a motion.
#[derive(Clone, Debug, PartialEq)]
pub struct QuasiStatic {
    /// Modal coordinates of the flexible bodies, in body order.
    pub modal: Vec<f64>,
    /// Motor currents, A.
    pub current: JointVector,
    /// Joint torques τ = N K_t i, link side, N m.
    pub torque: JointVector,
    /// Twist of each joint spring under τ (motor side minus link side), rad.
    pub joint_deflection: JointVector,
    /// End-effector origin of the deflected arm, m.
    pub end_effector: Vector3<f64>,
    /// Largest residual of the equations at the solution (m/s², rad/s²).
    pub residual: f64,
    /// Newton iterations taken.
    pub iterations: usize,
}

/// The Jacobian of the residual in the unknowns, kept for the chord iterations.
pub struct Linearization(DMatrix<f64>);

/// m/s² and rad/s²: the accelerations of the evaluation are exact to about 1e-10.
const RESIDUAL_TOLERANCE: f64 = 1e-8;
const MAX_ITERATIONS: usize = 30;

impl FlexibleInverseModel {
    /// Both models of `description` with the plant's default modal options
    /// (`ModelOptions::default()`) and `modes` (the plant uses `multibody::beam::CLAMPED_FREE`).
    pub fn new(description: &ArmDescription, modes: &dyn ModeProvider) -> Result<Self, String> {
        let options = ModelOptions {
            payload_mass: description.payload.mass,
            rigid_joints: true,
            friction: false,
            ..ModelOptions::default()
        };
        Self::with_options(description, options, modes)
    }

    /// As [`Self::new`] with explicit options (tests use zero modes for the rigid limit).
    pub fn with_options(
        description: &ArmDescription,
        options: ModelOptions,
        modes: &dyn ModeProvider,
    ) -> Result<Self, String> {
        let flexible = ArmModel::new(description, options.clone(), modes)?;
        let payload = PayloadParameters::from_description(description, options.payload_mass)?;
        let rigid = RigidArm::new(description, &payload)?;
        let floating = match description.base.kind {
            BaseKind::FreeFloating => Some(FloatingArm::new(description, &payload)?),
            BaseKind::Fixed => None,
        };
        let torque_per_current = JointVector::from_iterator(
            description
                .bodies
                .iter()
                .map(|b| b.drive.gear_ratio * b.drive.torque_constant),
        );
        let joint_stiffness =
            JointVector::from_iterator(description.bodies.iter().map(|b| b.drive.joint_stiffness));
        let mut flexible_bodies = Vec::new();
        let mut column = 0;
        for (b, body) in flexible.bodies.iter().enumerate() {
            let n = body.modal_count();
            if n > 0 {
                flexible_bodies.push((b, column, n));
                column += n;
            }
        }
        Ok(Self {
            flexible,
            rigid,
            floating,
            torque_per_current,
            joint_stiffness,
            flexible_bodies,
        })
    }

    /// The rigid model's joint torques for (q, q̇, q̈) on the arm's own base: the RNEA on a
    /// fixed base, the free-floating inverse dynamics at zero momentum on a floating one
    /// (the base at the origin: in zero gravity its pose does not enter).
    pub fn rigid_torque(
        &self,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
    ) -> JointVector {
        let mut ws = self.rigid.workspace();
        match &self.floating {
            None => self.rigid.rnea(&mut ws, q, dq, ddq),
            Some(floating) => {
                let config = FloatingConfiguration::at_origin(*q);
                floating
                    .free_floating_inverse_dynamics(&mut ws, &config, dq, ddq)
                    .torque
            }
        }
    }

    /// Number of modal coordinates.
    pub fn modal_count(&self) -> usize {
        self.flexible_bodies.iter().map(|(_, _, n)| n).sum()
    }

    /// Body coordinates of the arm at link angles `q` and rates `dq` with the modal
    /// coordinates `modal` (rates zero): each child joint sits on its parent's deflected
    /// attachment point, turned by the cross-section's rotation there (exact rotation of
    /// the small angle Θ q_f; the plant's attitude constraint linearises it, a difference
    /// of O(|Θ q_f|²), about 1e-6 here).
    pub fn place(&self, q: &JointVector, dq: &JointVector, modal: &[f64]) -> Coordinates {
        let model = &self.flexible;
        let mut c = Coordinates::zeros(model);
        let mut body_modal: Vec<Option<DVector<f64>>> = vec![None; model.bodies.len()];
        for &(b, column, n) in &self.flexible_bodies {
            let values = DVector::from_column_slice(&modal[column..column + n]);
            let p = model.layout.body(b).modal_position();
            c.position.rows_mut(p, n).copy_from(&values);
            body_modal[b] = Some(values);
        }
        let mut origin = Vector3::zeros();
        let mut rotation = Matrix3::identity();
        let mut velocity = Vector3::zeros();
        let mut omega = Vector3::<f64>::zeros();
        if let Some(floating) = &self.floating {
            // The base at the origin, moving at the twist that keeps the rigid arm's momentum
            // at zero (the deflection's share of the momentum, with the modal rates zero, is
            // of the order of the deflection times the rates).
            let twist = floating.momentum_conserving_base_twist(&mut self.rigid.workspace(), q, dq);
            velocity = Vector3::new(twist[0], twist[1], twist[2]);
            omega = Vector3::new(twist[3], twist[4], twist[5]);
            let base = model.layout.body(0);
            for k in 0..3 {
                c.velocity[base.linear() + k] = velocity[k];
                c.velocity[base.angular() + k] = omega[k];
            }
        }
        for (j, joint) in model.joints.iter().enumerate() {
            let (shift, tilt) = match (
                &joint.attachment,
                joint.parent.and_then(|p| body_modal[p].as_ref()),
            ) {
                (Some(a), Some(qf)) if qf.len() == a.shape.ncols() => {
                    let shift = &a.shape * qf;
                    let tilt = &a.slope * qf;
                    (
                        Vector3::new(shift[0], shift[1], shift[2]),
                        Vector3::new(tilt[0], tilt[1], tilt[2]),
                    )
                }
                _ => (Vector3::zeros(), Vector3::zeros()),
            };
            let joint_origin = origin + rotation * (joint.origin + shift);
            let joint_rotation = rotation * Rotation3::new(tilt).matrix() * joint.rotation;
            let turn = Rotation3::from_axis_angle(&Unit::new_normalize(joint.axis), q[j]);
            let child_rotation = joint_rotation * turn.matrix();
            let child_velocity = velocity + omega.cross(&(joint_origin - origin));
            let child_omega = omega + joint_rotation * joint.axis * dq[j];
            let b = joint.child;
            let l = model.layout.body(b);
            for k in 0..3 {
                c.position[l.origin() + k] = joint_origin[k];
                c.velocity[l.linear() + k] = child_velocity[k];
            }
            let quaternion = UnitQuaternion::from_rotation_matrix(
                &Rotation3::from_matrix_unchecked(child_rotation),
            );
            set_quaternion(&mut c.position, &l, &quaternion);
            let omega_body = child_rotation.transpose() * child_omega;
            for k in 0..3 {
                c.velocity[l.angular() + k] = omega_body[k];
            }
            c.rotor_angle[j] = q[j];
            c.velocity[model.rotor_offset(j)] = dq[j];
            origin = joint_origin;
            rotation = child_rotation;
            velocity = child_velocity;
            omega = child_omega;
        }
        c
    }

    /// The residual of the quasi-static equations at the unknowns `z` = (q_f, i).
    fn residual(
        &self,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
        z: &DVector<f64>,
    ) -> Result<(DVector<f64>, Coordinates), String> {
        let nf = self.modal_count();
        let c = self.place(q, dq, &z.as_slice()[..nf]);
        let loads = Loads {
            motor_current: z.as_slice()[nf..].to_vec(),
            ..Loads::default()
        };
        let evaluation = self.flexible.evaluate(
            &c,
            &loads,
            q.as_slice(),
            Solver::Auto,
            // No Baumgarte terms: the placement's O(|Θ q_f|²) attitude residual must not
            // act as a force.
            Stabilization {
                alpha: 0.0,
                beta: 0.0,
            },
        )?;
        let mut r = DVector::zeros(nf + JOINTS);
        for &(b, column, n) in &self.flexible_bodies {
            let v = self.flexible.layout.body(b).modal_velocity();
            r.rows_mut(column, n)
                .copy_from(&evaluation.acceleration.rows(v, n));
        }
        for j in 0..JOINTS {
            r[nf + j] = evaluation.joint_acceleration[j] - ddq[j];
        }
        Ok((r, c))
    }

    /// The Jacobian of the residual at `z` by forward differences.
    fn linearize(
        &self,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
        z: &DVector<f64>,
        r0: &DVector<f64>,
    ) -> Result<Linearization, String> {
        let n = z.len();
        let mut jacobian = DMatrix::zeros(n, n);
        for k in 0..n {
            let h = 1e-7 * (1.0 + z[k].abs());
            let mut zk = z.clone();
            zk[k] += h;
            let (rk, _) = self.residual(q, dq, ddq, &zk)?;
            jacobian.set_column(k, &((rk - r0) / h));
        }
        Ok(Linearization(jacobian))
    }

    /// The quasi-static state along the motion (q, q̇, q̈) (module documentation). `start`
    /// is a guess of the unknowns (a neighbouring solution) and `linearization` a Jacobian
    /// to reuse; both are computed when absent, and the Jacobian is recomputed if the
    /// chord iteration stalls.
    pub fn quasi_static(
        &self,
        q: &JointVector,
        dq: &JointVector,
        ddq: &JointVector,
        start: Option<&QuasiStatic>,
        linearization: &mut Option<Linearization>,
    ) -> Result<QuasiStatic, String> {
        let nf = self.modal_count();
        let mut z = DVector::zeros(nf + JOINTS);
        match start {
            Some(s) => {
                z.rows_mut(0, nf).copy_from_slice(&s.modal);
                z.rows_mut(nf, JOINTS).copy_from(&s.current);
            }
            None => {
                let tau = self.rigid_torque(q, dq, ddq);
                z.rows_mut(nf, JOINTS)
                    .copy_from(&tau.component_div(&self.torque_per_current));
            }
        }
        let (mut r, mut c) = self.residual(q, dq, ddq, &z)?;
        let mut iterations = 0;
        let mut fresh = false;
        while r.amax() > RESIDUAL_TOLERANCE {
            if iterations >= MAX_ITERATIONS {
                return Err(format!(
                    "the quasi-static equations did not converge (residual {:.2e} after {iterations} iterations) at q = {:?}",
                    r.amax(),
                    q.as_slice()
                ));
            }
            if linearization.is_none() {
                *linearization = Some(self.linearize(q, dq, ddq, &z, &r)?);
                fresh = true;
            }
            let jacobian = &linearization.as_ref().expect("set above").0;
            let step = jacobian
                .clone()
                .lu()
                .solve(&r)
                .ok_or("the quasi-static Jacobian is singular")?;
            // Backtracking: a full step may overshoot where the deflection is large.
            let mut accepted = false;
            let mut fraction = 1.0;
            for _ in 0..if fresh { 12 } else { 1 } {
                let trial = &z - &step * fraction;
                let (rt, ct) = self.residual(q, dq, ddq, &trial)?;
                iterations += 1;
                if rt.amax() < 0.5 * r.amax() || fresh && rt.amax() < r.amax() {
                    z = trial;
                    r = rt;
                    c = ct;
                    accepted = true;
                    break;
                }
                fraction *= 0.5;
            }
            if accepted {
                fresh = false;
            } else if fresh {
                return Err(format!(
                    "Newton's method on the quasi-static equations stalled at residual {:.2e} at q = {:?}",
                    r.amax(),
                    q.as_slice()
                ));
            } else {
                // The reused Jacobian no longer fits this configuration.
                *linearization = None;
            }
        }
        let current = JointVector::from_column_slice(&z.as_slice()[nf..]);
        let torque = current.component_mul(&self.torque_per_current);
        Ok(QuasiStatic {
            modal: z.as_slice()[..nf].to_vec(),
            current,
            joint_deflection: torque.component_div(&self.joint_stiffness),
            torque,
            end_effector: self.flexible.end_effector(&c).0,
            residual: r.amax(),
            iterations,
        })
    }
}
