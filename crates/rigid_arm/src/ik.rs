//! Inverse kinematics of the redundant arm on the end-effector POSITION (the controller
//! tracks a position: 9 joints, 3 task coordinates, a 6-dimensional null space).
//!
//! * Velocity level, damped least squares with a null-space term (Wampler 1986; Nakamura &
//!   Hanafusa 1986; Siciliano et al., *Robotics*, 2009, eqs. (3.54), (3.59)):
//!   `q̇ = J⁺_λ (ẋ_d + K_p e) + (I - J⁺_λ J) q̇_0`, `J⁺_λ = Jᵀ (J Jᵀ + λ² I)⁻¹`,
//!   J the 3 x 9 position Jacobian ([`RigidArm::dls_joint_velocity`]). The damping λ (m)
//!   bounds the joint rates near singularities at the price of a tracking error of order
//!   `λ² / σ²` in directions with singular value σ, which the feedback `K_p e` removes; the
//!   damped projector leaks the same order of `q̇_0` into the task.
//! * Position level, [`RigidArm::solve_position`]: a feasible-direction method for
//!   `min ½ |q - q_0|²` subject to `x(q) = x_target`.
//!   1. *Restoration*: Newton steps on the position alone, `Δq = J⁺ e` with the error
//!      `e = x_target - x(q)`, until `|e| <= tolerance` (1e-10 m by default). J⁺ is the
//!      exact right pseudo-inverse `Jᵀ (J Jᵀ)⁻¹` while `J Jᵀ` is well conditioned (smallest
//!      eigenvalue at least λ²), which converges quadratically, and the damped `J⁺_λ` near a
//!      singularity (a stretched pose, the start q = 0), which keeps the steps bounded.
//!   2. *Null-space descent*: the step `k N (q_0 - q)` along the self-motion manifold
//!      (`N = I - J⁺ J`, the projected gradient of the objective), followed by restoration;
//!      accepted if the objective decreased (k then doubles again, up to its initial
//!      value), otherwise retried with k halved (backtracking: a fixed gain can oscillate
//!      when the manifold is strongly curved). It stops when the
//!      projected gradient `|N (q_0 - q)|_∞` is below `null_space_tolerance` or after 30
//!      halvings of k (no step decreases the objective any more).
//!
//!   Every step is scaled to at most `max_joint_step` per joint; `max_iterations` bounds the
//!   number of steps (Newton and null-space steps) in total. The position tolerance is the
//!   criterion of success; the null-space objective is reached as far as the iteration
//!   limit allows and reported in [`IkSolution::null_space_residual`].

use crate::{JointMatrix, JointVector, PositionJacobian, RigidArm, Workspace};
use nalgebra::{Matrix3, SMatrix, Vector3};
use std::fmt;

/// The damped pseudo-inverse of a position Jacobian and its null-space projector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DampedLeastSquares {
    /// `J⁺_λ = Jᵀ (J Jᵀ + λ² I)⁻¹`, 9 x 3.
    pub pseudo_inverse: SMatrix<f64, 9, 3>,
    /// `I - J⁺_λ J`, 9 x 9.
    pub projector: JointMatrix,
}

/// `J⁺_λ` and `I - J⁺_λ J` for the damping λ >= 0 (m); λ = 0 is the exact right
/// pseudo-inverse and needs J of full rank.
pub fn damped_least_squares(
    jacobian: &PositionJacobian,
    damping: f64,
) -> Result<DampedLeastSquares, String> {
    if !(damping.is_finite() && damping >= 0.0) {
        return Err(format!("damping {damping} must be zero or positive"));
    }
    let gram = jacobian * jacobian.transpose() + Matrix3::identity() * (damping * damping);
    let cholesky = gram.cholesky().ok_or_else(|| {
        format!("J Jᵀ + λ² I is singular (damping {damping}): the Jacobian is rank deficient")
    })?;
    let pseudo_inverse = cholesky.solve(jacobian).transpose();
    Ok(DampedLeastSquares {
        pseudo_inverse,
        projector: JointMatrix::identity() - pseudo_inverse * jacobian,
    })
}

/// Settings of [`RigidArm::solve_position`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOptions {
    /// λ of the damped pseudo-inverse and the conditioning threshold of J Jᵀ (λ²), m (> 0).
    /// Default 1e-2 m, about 1 % of lab9's reach.
    pub damping: f64,
    /// k, the initial fraction of the projected gradient taken per null-space step (0..=1).
    /// Default 0.5; 0 disables the null-space objective.
    pub null_space_gain: f64,
    /// Position tolerance on |e|, m. Default 1e-10 m.
    pub tolerance: f64,
    /// The null-space objective counts as reached when `|N (q_0 - q)|_∞` is below this, rad.
    /// Default 1e-9 rad.
    pub null_space_tolerance: f64,
    /// Largest joint change per Newton step (max norm), rad. Default 0.3 rad.
    pub max_joint_step: f64,
    /// Limit on the steps (Newton and null-space steps) in total. Default 1000.
    pub max_iterations: usize,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            damping: 1e-2,
            null_space_gain: 0.5,
            tolerance: 1e-10,
            null_space_tolerance: 1e-9,
            max_joint_step: 0.3,
            max_iterations: 1000,
        }
    }
}

impl IkOptions {
    /// Checks every field, naming the one that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, x: f64| arm::require_positive(&format!("IkOptions.{name}"), x);
        positive("damping", self.damping)?;
        positive("tolerance", self.tolerance)?;
        positive("null_space_tolerance", self.null_space_tolerance)?;
        positive("max_joint_step", self.max_joint_step)?;
        if !(0.0..=1.0).contains(&self.null_space_gain) {
            return Err(format!(
                "IkOptions.null_space_gain = {} must be in [0, 1]",
                self.null_space_gain
            ));
        }
        if self.max_iterations == 0 {
            return Err("IkOptions.max_iterations must be at least 1".into());
        }
        Ok(())
    }
}

/// A pose found by [`RigidArm::solve_position`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// The joint angles.
    pub q: JointVector,
    /// |x_target - x(q)|, m.
    pub position_error: f64,
    /// `|N (q_0 - q)|_∞` at q: the projected gradient of the null-space objective, rad
    /// (infinite if the position was not reached).
    pub null_space_residual: f64,
    /// Steps taken (Newton and null-space steps).
    pub iterations: usize,
}

/// Why [`RigidArm::solve_position`] gave no solution.
#[derive(Clone, Debug, PartialEq)]
pub enum IkError {
    /// A parameter is invalid (the message names it).
    InvalidInput(String),
    /// The position tolerance was not reached within the iteration limit (an unreachable
    /// target, or a singular one); the best pose found is attached.
    NotConverged(IkSolution),
}

impl fmt::Display for IkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IkError::InvalidInput(message) => f.write_str(message),
            IkError::NotConverged(best) => write!(
                f,
                "position IK did not converge: error {:.3e} m after {} iterations",
                best.position_error, best.iterations
            ),
        }
    }
}

impl std::error::Error for IkError {}

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|x| x.is_finite())
}

impl RigidArm {
    /// Damped-least-squares joint velocity with a null-space term (module documentation):
    /// `q̇ = J⁺_λ w + (I - J⁺_λ J) q̇_0` with the task velocity `w = ẋ_d + K_p e` (m/s, world
    /// axes; the caller forms it from its desired velocity, position error and gain) and
    /// the null-space velocity `q̇_0` (rad/s, e.g. the gradient of an objective).
    pub fn dls_joint_velocity(
        &self,
        ws: &mut Workspace,
        q: &JointVector,
        task_velocity: &Vector3<f64>,
        null_velocity: &JointVector,
        damping: f64,
    ) -> Result<JointVector, String> {
        if !(damping.is_finite() && damping > 0.0) {
            return Err(format!("damping {damping} must be positive"));
        }
        let j = self.position_jacobian(ws, q);
        let dls = damped_least_squares(&j, damping)?;
        Ok(dls.pseudo_inverse * task_velocity + dls.projector * null_velocity)
    }

    /// Iterative position IK (module documentation): from `q_start`, a pose whose
    /// end-effector position is within `options.tolerance` of `target` (world, m), moved
    /// along the self-motion manifold towards a local minimum of `|q - q_null_target|`.
    /// Deterministic. Returns [`IkError::NotConverged`] with the best pose if the position
    /// tolerance is not met within `options.max_iterations` steps (an unreachable or
    /// singular target), [`IkError::InvalidInput`] for non-finite inputs or bad options.
    pub fn solve_position(
        &self,
        ws: &mut Workspace,
        target: &Vector3<f64>,
        q_start: &JointVector,
        q_null_target: &JointVector,
        options: &IkOptions,
    ) -> Result<IkSolution, IkError> {
        options.validate().map_err(IkError::InvalidInput)?;
        let check = |name: &str, values: &[f64]| {
            if all_finite(values) {
                Ok(())
            } else {
                Err(IkError::InvalidInput(format!("{name} must be finite")))
            }
        };
        check("target", target.as_slice())?;
        check("q_start", q_start.as_slice())?;
        check("q_null_target", q_null_target.as_slice())?;

        let mut solver = Solver {
            arm: self,
            ws,
            target,
            options,
            iterations: 0,
        };
        let mut point = solver.restore(q_start).map_err(IkError::NotConverged)?;
        let objective = |q: &JointVector| 0.5 * (q - q_null_target).norm_squared();
        let mut gain = options.null_space_gain;
        loop {
            let gradient = point.projector * (q_null_target - point.q);
            let solution = IkSolution {
                q: point.q,
                position_error: point.error,
                null_space_residual: gradient.amax(),
                iterations: solver.iterations,
            };
            if solution.null_space_residual <= options.null_space_tolerance
                || gain <= options.null_space_gain * MIN_GAIN_FRACTION
                || solver.iterations >= options.max_iterations
            {
                return Ok(solution);
            }
            solver.iterations += 1;
            let trial = point.q + clamp(gradient * gain, options.max_joint_step);
            match solver.restore(&trial) {
                Ok(next) => {
                    // Accept a decrease of the objective; once the decrease is below its
                    // rounding (|N (q_0 - q)|² k < 1e-12 of the objective), a decrease of the
                    // projected gradient.
                    let (now, then) = (objective(&point.q), objective(&next.q));
                    let residual = (next.projector * (q_null_target - next.q)).amax();
                    if then < now
                        || (then <= now * (1.0 + 1e-12) && residual < solution.null_space_residual)
                    {
                        point = next;
                        gain = (gain * 2.0).min(options.null_space_gain);
                    } else {
                        gain *= 0.5;
                    }
                }
                Err(_) => gain *= 0.5,
            }
        }
    }
}

/// Backtracking gives up when the null-space gain has been halved this often (2^-30).
const MIN_GAIN_FRACTION: f64 = 1.0 / (1u64 << 30) as f64;

/// A pose on the target, with the null-space projector there.
struct Feasible {
    q: JointVector,
    error: f64,
    projector: JointMatrix,
}

/// The state of one [`RigidArm::solve_position`] call.
struct Solver<'a> {
    arm: &'a RigidArm,
    ws: &'a mut Workspace,
    target: &'a Vector3<f64>,
    options: &'a IkOptions,
    iterations: usize,
}

impl Solver<'_> {
    /// Newton steps on the position from `q` until the tolerance is met (restoration); the
    /// best pose if the iteration limit comes first.
    fn restore(&mut self, q: &JointVector) -> Result<Feasible, IkSolution> {
        let options = self.options;
        let mut q = *q;
        let mut best = IkSolution {
            q,
            position_error: f64::INFINITY,
            null_space_residual: f64::INFINITY,
            iterations: self.iterations,
        };
        loop {
            let j = self.arm.position_jacobian(self.ws, &q);
            let error = self.target - self.ws.end_effector.translation.vector;
            let norm = error.norm();
            if norm < best.position_error {
                best.q = q;
                best.position_error = norm;
            }
            best.iterations = self.iterations;
            let conditioned = (j * j.transpose()).symmetric_eigenvalues().min()
                >= options.damping * options.damping;
            let dls = if conditioned {
                damped_least_squares(&j, 0.0)
            } else {
                damped_least_squares(&j, options.damping)
            }
            .map_err(|_| best)?;
            if norm <= options.tolerance {
                return Ok(Feasible {
                    q,
                    error: norm,
                    projector: dls.projector,
                });
            }
            if self.iterations >= options.max_iterations {
                return Err(best);
            }
            self.iterations += 1;
            q += clamp(dls.pseudo_inverse * error, options.max_joint_step);
        }
    }
}

/// `step` scaled down to at most `largest` per joint.
fn clamp(step: JointVector, largest: f64) -> JointVector {
    let size = step.amax();
    if size > largest {
        step * (largest / size)
    } else {
        step
    }
}
