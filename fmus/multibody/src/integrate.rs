//! Time integration inside one communication step: an embedded Runge-Kutta pair of
//! Dormand and Prince (5th order with a 4th-order error estimate) with step-size control,
//! ending exactly at the requested time. After every accepted step the quaternions are
//! normalised and positions and velocities projected onto the constraint manifold, so the
//! position-level violation stays at the projection tolerance.

use crate::dynamics::{Loads, Solver, Stabilization};
use crate::model::ArmModel;
use crate::state::Coordinates;
use nalgebra::{DVector, Quaternion};

/// The complete dynamic state of the plant.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlantState {
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub rotor_angle: Vec<f64>,
    /// Motor currents after the amplifier lag, A.
    pub current: Vec<f64>,
    /// Joint angles at the last accepted step, for unwrapping beyond ±π.
    pub angle_reference: Vec<f64>,
    /// Step size the controller proposes next.
    pub next_step: f64,
}

impl PlantState {
    pub fn new(c: &Coordinates, angles: &[f64]) -> Self {
        Self {
            position: c.position.as_slice().to_vec(),
            velocity: c.velocity.as_slice().to_vec(),
            rotor_angle: c.rotor_angle.as_slice().to_vec(),
            current: vec![0.0; angles.len()],
            angle_reference: angles.to_vec(),
            next_step: 0.0,
        }
    }

    pub fn coordinates(&self) -> Coordinates {
        Coordinates {
            position: DVector::from_column_slice(&self.position),
            velocity: DVector::from_column_slice(&self.velocity),
            rotor_angle: DVector::from_column_slice(&self.rotor_angle),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tolerances {
    pub relative: f64,
    pub absolute: f64,
}

/// Inputs held constant over a communication step.
#[derive(Clone, Debug, Default)]
pub struct StepInputs {
    pub current_command: Vec<f64>,
    pub end_effector_wrench: [f64; 6],
    pub base_wrench: [f64; 6],
}

#[derive(Clone, Debug, Default)]
pub struct StepReport {
    pub accepted: usize,
    pub rejected: usize,
    pub evaluations: usize,
    pub null_space_evaluations: usize,
    pub constraint_violation: f64,
}

/// Stabilisation used between projections: mild, so that it adds no stiffness.
pub const STABILIZATION: Stabilization = Stabilization {
    alpha: 5.0,
    beta: 5.0,
};

/// Residual the projection reaches (m, rad).
pub const PROJECTION_TOLERANCE: f64 = 1e-12;

/// An accepted step is projected onto the constraint manifold only when its residual
/// exceeds this; between projections Baumgarte's terms keep the drift small. Well below the
/// 1e-9 the plant promises, and it saves the projection's cost on most steps.
pub const PROJECTION_TRIGGER: f64 = 1e-10;

/// One evaluation of the state derivative, with what the step control needs from it.
struct Rate {
    derivative: DVector<f64>,
    joint_angle: Vec<f64>,
    constraint_violation: f64,
}

struct Layout {
    np: usize,
    nj: usize,
    nv: usize,
}

impl Layout {
    fn len(&self) -> usize {
        self.np + self.nj + self.nv + self.nj
    }
}

impl ArmModel {
    fn layout(&self) -> Layout {
        Layout {
            np: self.position_size,
            nj: self.joint_count(),
            nv: self.velocity_size + self.joint_count(),
        }
    }

    fn pack(&self, s: &PlantState) -> DVector<f64> {
        let l = self.layout();
        let mut y = DVector::zeros(l.len());
        y.rows_mut(0, l.np).copy_from_slice(&s.position);
        y.rows_mut(l.np, l.nj).copy_from_slice(&s.rotor_angle);
        y.rows_mut(l.np + l.nj, l.nv).copy_from_slice(&s.velocity);
        y.rows_mut(l.np + l.nj + l.nv, l.nj)
            .copy_from_slice(&s.current);
        y
    }

    fn unpack(&self, y: &DVector<f64>, s: &mut PlantState) {
        let l = self.layout();
        s.position.copy_from_slice(y.rows(0, l.np).as_slice());
        s.rotor_angle.copy_from_slice(y.rows(l.np, l.nj).as_slice());
        s.velocity
            .copy_from_slice(y.rows(l.np + l.nj, l.nv).as_slice());
        s.current
            .copy_from_slice(y.rows(l.np + l.nj + l.nv, l.nj).as_slice());
    }

    /// ẏ = f(y) for the packed state.
    fn rate(
        &self,
        y: &DVector<f64>,
        inputs: &StepInputs,
        angle_reference: &[f64],
        solver: Solver,
        report: &mut StepReport,
    ) -> Result<Rate, String> {
        let l = self.layout();
        let c = Coordinates {
            position: y.rows(0, l.np).into_owned(),
            rotor_angle: y.rows(l.np, l.nj).into_owned(),
            velocity: y.rows(l.np + l.nj, l.nv).into_owned(),
        };
        let current = y.rows(l.np + l.nj + l.nv, l.nj);
        let loads = Loads {
            motor_current: current.iter().copied().collect(),
            end_effector_wrench: inputs.end_effector_wrench,
            base_wrench: inputs.base_wrench,
        };
        let e = self.evaluate(&c, &loads, angle_reference, solver, STABILIZATION)?;
        report.evaluations += 1;
        if e.used_null_space {
            report.null_space_evaluations += 1;
        }
        let mut dy = DVector::zeros(l.len());
        for (b, body) in self.bodies.iter().enumerate() {
            let p = self.position_offset[b];
            let v = self.velocity_offset[b];
            for k in 0..3 {
                dy[p + k] = c.velocity[v + k];
            }
            // ṗ = ½ p ⊗ (0, ω̄)
            let q = Quaternion::new(
                c.position[p + 3],
                c.position[p + 4],
                c.position[p + 5],
                c.position[p + 6],
            );
            let w = Quaternion::new(0.0, c.velocity[v + 3], c.velocity[v + 4], c.velocity[v + 5]);
            let q_dot = (q * w) * 0.5;
            dy[p + 3] = q_dot.w;
            dy[p + 4] = q_dot.i;
            dy[p + 5] = q_dot.j;
            dy[p + 6] = q_dot.k;
            for k in 0..body.modal_count() {
                dy[p + 7 + k] = c.velocity[v + 6 + k];
            }
        }
        for j in 0..l.nj {
            dy[l.np + j] = c.velocity[self.rotor_offset(j)];
            let drive = &self.joints[j].drive;
            let command = inputs.current_command[j].clamp(-drive.max_current, drive.max_current);
            dy[l.np + l.nj + l.nv + j] = (command - current[j]) / drive.current_lag;
        }
        dy.rows_mut(l.np + l.nj, l.nv).copy_from(&e.acceleration);
        Ok(Rate {
            derivative: dy,
            joint_angle: e.joint_angle,
            constraint_violation: e.constraint_violation,
        })
    }

    fn error_norm(
        y: &DVector<f64>,
        y_new: &DVector<f64>,
        err: &DVector<f64>,
        tol: &Tolerances,
    ) -> f64 {
        let mut sum = 0.0;
        for i in 0..y.len() {
            let scale = tol.absolute + tol.relative * y[i].abs().max(y_new[i].abs());
            let e = err[i] / scale;
            sum += e * e;
        }
        (sum / y.len() as f64).sqrt()
    }

    /// Advances `state` by `duration` with inputs held. On error the state is unchanged.
    pub fn advance(
        &self,
        state: &mut PlantState,
        duration: f64,
        inputs: &StepInputs,
        tolerances: &Tolerances,
        solver: Solver,
    ) -> Result<StepReport, String> {
        // The dynamics do not depend on time explicitly, so the nodes c_i are not needed.
        const A: [[f64; 6]; 7] = [
            [0.0; 6],
            [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
            [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
            [
                19372.0 / 6561.0,
                -25360.0 / 2187.0,
                64448.0 / 6561.0,
                -212.0 / 729.0,
                0.0,
                0.0,
            ],
            [
                9017.0 / 3168.0,
                -355.0 / 33.0,
                46732.0 / 5247.0,
                49.0 / 176.0,
                -5103.0 / 18656.0,
                0.0,
            ],
            [
                35.0 / 384.0,
                0.0,
                500.0 / 1113.0,
                125.0 / 192.0,
                -2187.0 / 6784.0,
                11.0 / 84.0,
            ],
        ];
        // 5th-order weights are A[6]; the error weights are b5 − b4.
        const E: [f64; 7] = [
            71.0 / 57600.0,
            0.0,
            -71.0 / 16695.0,
            71.0 / 1920.0,
            -17253.0 / 339200.0,
            22.0 / 525.0,
            -1.0 / 40.0,
        ];
        if !(duration.is_finite() && duration > 0.0) {
            return Err(format!("step duration {duration} must be positive"));
        }
        let mut work = state.clone();
        let mut report = StepReport::default();
        let mut y = self.pack(&work);
        let mut elapsed = 0.0;
        let mut h = if work.next_step > 0.0 {
            work.next_step.min(duration)
        } else {
            duration.min(1e-3)
        };
        let h_min = 1e-12 * duration.max(1.0);
        let mut k: Vec<DVector<f64>> = Vec::with_capacity(7);
        // Dormand-Prince is "first same as last": the last stage of an accepted step is the
        // first of the next one, unless a projection moved the state in between.
        let mut first: Option<DVector<f64>> = None;
        while elapsed < duration {
            let last = h >= duration - elapsed - 1e-14 * duration;
            if last {
                h = duration - elapsed;
            }
            k.clear();
            match first.take() {
                Some(k1) => k.push(k1),
                None => k.push(
                    self.rate(&y, inputs, &work.angle_reference, solver, &mut report)?
                        .derivative,
                ),
            }
            let mut final_stage = None;
            for stage in 1..7 {
                let mut ys = y.clone();
                for (i, ki) in k.iter().enumerate() {
                    if A[stage][i] != 0.0 {
                        ys.axpy(h * A[stage][i], ki, 1.0);
                    }
                }
                let r = self.rate(&ys, inputs, &work.angle_reference, solver, &mut report)?;
                k.push(r.derivative.clone());
                if stage == 6 {
                    final_stage = Some(r);
                }
            }
            // The sixth stage's state is the 5th-order solution itself.
            let mut y_new = y.clone();
            for (i, ki) in k.iter().enumerate().take(6) {
                if A[6][i] != 0.0 {
                    y_new.axpy(h * A[6][i], ki, 1.0);
                }
            }
            let mut err = DVector::zeros(y.len());
            for (i, ki) in k.iter().enumerate() {
                if E[i] != 0.0 {
                    err.axpy(h * E[i], ki, 1.0);
                }
            }
            if y_new.iter().any(|x| !x.is_finite()) {
                return Err(format!(
                    "the state became non-finite at t + {elapsed:.3e} s"
                ));
            }
            // A finite state with an infinite error norm (tolerances so small that the scaled
            // error overflows) is a rejected step like any other.
            let norm = Self::error_norm(&y, &y_new, &err, tolerances);
            let norm = if norm.is_nan() { f64::INFINITY } else { norm };
            let factor = if norm == 0.0 {
                5.0
            } else if norm.is_infinite() {
                0.2
            } else {
                (0.9 * norm.powf(-0.2)).clamp(0.2, 5.0)
            };
            if norm <= 1.0 {
                let end = final_stage.expect("seven stages");
                self.unpack(&y_new, &mut work);
                let mut c = work.coordinates();
                self.normalize_quaternions(&mut c);
                if end.constraint_violation > PROJECTION_TRIGGER {
                    report.constraint_violation =
                        self.project(&mut c, &work.angle_reference, PROJECTION_TOLERANCE)?;
                    for j in 0..self.joint_count() {
                        work.angle_reference[j] =
                            self.joint_terms(&c, j, work.angle_reference[j]).angle;
                    }
                } else {
                    report.constraint_violation = end.constraint_violation;
                    work.angle_reference.copy_from_slice(&end.joint_angle);
                    first = Some(end.derivative);
                }
                work.position.copy_from_slice(c.position.as_slice());
                work.velocity.copy_from_slice(c.velocity.as_slice());
                work.rotor_angle.copy_from_slice(c.rotor_angle.as_slice());
                y = self.pack(&work);
                elapsed += h;
                report.accepted += 1;
                if !last {
                    work.next_step = h * factor;
                }
                h *= factor;
            } else {
                report.rejected += 1;
                h *= factor;
                if h < h_min {
                    return Err(format!(
                        "the step size fell below {h_min:.1e} s at t + {elapsed:.3e} s: the tolerances cannot be met"
                    ));
                }
            }
        }
        *state = work;
        Ok(report)
    }

    fn normalize_quaternions(&self, c: &mut Coordinates) {
        for &p in &self.position_offset {
            let q = crate::state::quaternion_at(&c.position, p);
            crate::state::set_quaternion(&mut c.position, p, &q);
        }
    }
}
