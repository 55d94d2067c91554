//! Static equilibrium of the arm under gravity (and the payload it carries): the deflected
//! shape in which it can start at rest.
//!
//! At given link-side joint angles and zero velocities the unknowns are the modal
//! coordinates q_f of the flexible links and the static joint torques τ. A torque τ_j is
//! carried by joint j's spring wound up by τ_j / k_j (the rotor leads its link by that), and
//! the motor holds the rotor with the current τ_j / (N K_t); with rigid joints the current
//! alone passes τ_j on. The rotors are then in equilibrium by construction, and the arm is
//! in equilibrium when the modal accelerations and the link-side joint accelerations are
//! zero: as many equations as unknowns. Newton's method solves them on the complete
//! dynamics (`evaluate`, with the frames placed through the deformed joint points by
//! [`ArmModel::place_deformed`]), with a central-difference Jacobian: the residual is
//! affine in τ and nearly linear in q_f, so a few iterations reach rounding.
//!
//! Friction, damping and the velocity terms vanish at rest, so they take no part.

use crate::dynamics::{Loads, Solver, Stabilization};
use crate::kinematics::{Deformation, Placement};
use crate::model::ArmModel;
use nalgebra::{DMatrix, DVector, Vector3};

/// The arm at rest in static equilibrium.
#[derive(Clone, Debug, PartialEq)]
pub struct Equilibrium {
    /// The modal coordinates and joint-spring wind-ups to place the arm with.
    pub deformation: Deformation,
    /// Torque each joint carries, N m.
    pub joint_torque: Vec<f64>,
    /// Motor current that holds each joint: τ / (N K_t), A.
    pub holding_current: Vec<f64>,
    /// Largest modal or joint acceleration left at the solution (m/s², rad/s²).
    pub residual: f64,
    pub iterations: usize,
}

/// Newton's method has converged when its step is this small relative to the unknowns.
pub const STEP_TOLERANCE: f64 = 1e-9;

/// A step that no longer shrinks (by at least half) while below this relative size only
/// follows the rounding of the accelerations (about 1e-9 m/s² and rad/s² on lab9, set by
/// the stiff joint springs acting on rounded angles): converged too. A step that stops
/// shrinking above it is a failure.
pub const ROUNDING_STEP: f64 = 1e-6;

/// Scales below which a modal coordinate (m) and a torque (N m) count as zero in the step
/// test, so that a solution at zero (a free-floating arm falls undeformed) is measured
/// against these instead of against itself.
const MODAL_FLOOR: f64 = 1e-6;
const TORQUE_FLOOR: f64 = 1e-3;

/// Most Newton iterations: the residual is nearly linear, so 3 to 5 are needed.
const MAX_ITERATIONS: usize = 30;

/// Central-difference steps: a modal coordinate (m, of tip deflection) and a torque (N m).
/// The residual is affine in the torques, so any step is exact there; in q_f it is nearly
/// linear (its curvature comes from the geometry of metre-sized links), so a micrometre
/// step errs by far less than Newton's method tolerates: the iteration only needs the
/// Jacobian to contract, and it reaches rounding in 3 to 5 steps on lab9.
const MODAL_STEP: f64 = 1e-6;
const TORQUE_STEP: f64 = 1e-2;

const AT_REST: Stabilization = Stabilization {
    alpha: 0.0,
    beta: 0.0,
};

impl ArmModel {
    /// The static equilibrium at the placement's joint angles and base pose, the arm at
    /// rest (the placement's rates are not used). Errors if Newton's method does not
    /// converge.
    pub fn static_equilibrium(&self, placement: &Placement) -> Result<Equilibrium, String> {
        let joints = self.joint_count();
        let modes = self.total_modes();
        let unknowns = modes + joints;
        let at_rest = Placement {
            joint_rate: vec![0.0; joints],
            base_twist: [0.0; 6],
            ..placement.clone()
        };
        let mut x = DVector::zeros(unknowns);
        // At rest gravity is the only load (friction, damping and the velocity terms
        // vanish), so without it the undeformed, unloaded arm is the equilibrium, exactly.
        if self.gravity == Vector3::zeros() {
            return Ok(Equilibrium {
                deformation: self.deformation_of(&x),
                joint_torque: vec![0.0; joints],
                holding_current: vec![0.0; joints],
                residual: 0.0,
                iterations: 0,
            });
        }
        let mut r = self.static_residual(&at_rest, &x)?;
        let mut iterations = 0;
        let mut previous_step = f64::INFINITY;
        loop {
            if iterations == MAX_ITERATIONS {
                return Err(format!(
                    "the static equilibrium was not found in {MAX_ITERATIONS} Newton iterations \
                     (largest acceleration left {:.1e})",
                    r.amax()
                ));
            }
            let mut jacobian = DMatrix::zeros(unknowns, unknowns);
            for k in 0..unknowns {
                let h = if k < modes { MODAL_STEP } else { TORQUE_STEP };
                let mut plus = x.clone();
                plus[k] += h;
                let mut minus = x.clone();
                minus[k] -= h;
                let column = (self.static_residual(&at_rest, &plus)?
                    - self.static_residual(&at_rest, &minus)?)
                    / (2.0 * h);
                jacobian.set_column(k, &column);
            }
            let step = jacobian.lu().solve(&(-&r)).ok_or(
                "the static equilibrium is undetermined: the stiffness seen by the modes and \
                 joints is singular",
            )?;
            x += &step;
            if x.iter().any(|v| !v.is_finite()) {
                return Err("the static equilibrium search diverged".into());
            }
            r = self.static_residual(&at_rest, &x)?;
            iterations += 1;
            let modal_scale = x.rows(0, modes).amax().max(MODAL_FLOOR);
            let torque_scale = x.rows(modes, joints).amax().max(TORQUE_FLOOR);
            let relative_step = (step.rows(0, modes).amax() / modal_scale)
                .max(step.rows(modes, joints).amax() / torque_scale);
            let stalled = relative_step > 0.5 * previous_step && relative_step <= ROUNDING_STEP;
            if relative_step <= STEP_TOLERANCE || stalled {
                break;
            }
            previous_step = relative_step;
        }
        let joint_torque: Vec<f64> = x.rows(modes, joints).iter().copied().collect();
        Ok(Equilibrium {
            deformation: self.deformation_of(&x),
            holding_current: self.holding_current(&joint_torque),
            joint_torque,
            residual: r.amax(),
            iterations,
        })
    }

    /// τ / (N K_t) per joint.
    fn holding_current(&self, joint_torque: &[f64]) -> Vec<f64> {
        self.joints
            .iter()
            .zip(joint_torque)
            .map(|(joint, tau)| tau / (joint.drive.gear_ratio * joint.drive.torque_constant))
            .collect()
    }

    /// The deformation of the unknowns x = (q_f, τ): with compliant joints each spring winds
    /// up by τ / k; rigid joints have no wind-up.
    fn deformation_of(&self, x: &DVector<f64>) -> Deformation {
        let modes = self.total_modes();
        let rotor_offset = if self.options.rigid_joints {
            vec![0.0; self.joint_count()]
        } else {
            self.joints
                .iter()
                .enumerate()
                .map(|(j, joint)| x[modes + j] / joint.drive.joint_stiffness)
                .collect()
        };
        Deformation {
            modal_coordinates: x.rows(0, modes).into_owned(),
            rotor_offset,
        }
    }

    /// Modal accelerations (bodies in order) and link-side joint accelerations at rest in
    /// the shape x = (q_f, τ), held by the currents τ / (N K_t).
    fn static_residual(
        &self,
        at_rest: &Placement,
        x: &DVector<f64>,
    ) -> Result<DVector<f64>, String> {
        let modes = self.total_modes();
        let joints = self.joint_count();
        let c = self.place_deformed(at_rest, &self.deformation_of(x))?;
        let torque: Vec<f64> = x.rows(modes, joints).iter().copied().collect();
        let loads = Loads {
            motor_current: self.holding_current(&torque),
            ..Loads::default()
        };
        let e = self.evaluate(&c, &loads, &at_rest.joint_angle, Solver::Auto, AT_REST)?;
        let mut r = DVector::zeros(modes + joints);
        let mut k = 0;
        for body in self.layout.bodies() {
            let (first, count) = (body.modal_velocity(), body.modal_count);
            r.rows_mut(k, count)
                .copy_from(&e.acceleration.rows(first, count));
            k += count;
        }
        for (j, a) in e.joint_acceleration.iter().enumerate() {
            r[modes + j] = *a;
        }
        Ok(r)
    }
}
