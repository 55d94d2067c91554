//! The equations of motion (21)-(23): M v̇ + Φ_vᵀ λ = Q − q_v, Φ_v v̇ = γ, solved at the
//! acceleration level either through the Schur complement of the block-diagonal M (the
//! KKT system (23) with its structure: only 5×5 joint blocks and (6+n)² body blocks are
//! factored) or, when the constraint Jacobian is rank-deficient, by the null-space method
//! (24)-(25) with a numerical rank test.

use crate::constraints::{ConstraintBlock, JointTerms};
use crate::layout::{ANGULAR, LINEAR, MODAL_VELOCITY};
use crate::linalg::{
    add_block_product, add_block_product_5x6, add_block_product_joint_rows, add_product,
    block_tridiagonal_cholesky_solve, cholesky_in_place, cholesky_solve, clear_lower_envelope,
    envelope_cholesky_solve, joint_rows_sign, product_6x6_transpose_5x6,
    product_6x6_transpose_joint_rows, product_transpose_skipping_zeros, set_product, BLOCK,
};
use crate::model::ArmModel;
use crate::model::MAX_SHORTENING;
use crate::state::{BodyFrame, Coordinates};
use crate::terms::{add_gravity_force, body_inertia, mass_matrix, quadratic_velocity, BodyInertia};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3};

/// Which method solves the acceleration-level equations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Solver {
    /// KKT through the Schur complement; the null-space method where the rank test fails.
    Auto,
    /// KKT only (an error where the Jacobian is rank-deficient).
    Kkt,
    /// The null-space method always.
    NullSpace,
}

/// Inputs that act on the arm during an evaluation.
#[derive(Clone, Debug, Default)]
pub struct Loads {
    /// Motor currents after the amplifier lag, A.
    pub motor_current: Vec<f64>,
    /// Wrench on the end effector (force, torque; inertial frame), N and N m.
    pub end_effector_wrench: [f64; 6],
    /// Wrench on the base at its origin (inertial frame); ignored for a fixed base.
    pub base_wrench: [f64; 6],
}

/// Constraint stabilisation of Baumgarte: γ − 2α Φ̇ − β² Φ.
#[derive(Clone, Copy, Debug)]
pub struct Stabilization {
    pub alpha: f64,
    pub beta: f64,
}

/// The result of one evaluation of the dynamics.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    /// v̇ (bodies, then rotors).
    pub acceleration: DVector<f64>,
    pub joint_angle: Vec<f64>,
    pub joint_rate: Vec<f64>,
    pub joint_acceleration: Vec<f64>,
    /// Torque transmitted by each joint (spring torque, or the gear reaction when rigid).
    pub joint_torque: Vec<f64>,
    /// Largest position-level constraint residual.
    pub constraint_violation: f64,
    /// Whether the null-space method was used.
    pub used_null_space: bool,
}

/// Which constraint block sits at a place of the row order.
#[derive(Clone, Copy, Debug)]
enum BlockId {
    /// The 5 rows of joint j.
    Joint(usize),
    /// The gear row θ_m − q = 0 of joint j (rigid joints).
    Gear(usize),
    /// The end-effector anchor's 3 rows.
    Anchor,
}

/// The buffers of an evaluation of the dynamics (Pinocchio's `Data`): sized once for a
/// model by [`ArmModel::workspace`], so that evaluations, projections and integrator
/// steps allocate nothing. The results of the last evaluation are in `evaluation`.
#[derive(Clone, Debug)]
pub struct Workspace {
    /// The bodies' frames at the coordinates of the evaluation.
    frames: Vec<BodyFrame>,
    inertia: Vec<BodyInertia>,
    /// Diagonal blocks of M, bodies then rotors: (first column, block), sorted by column.
    mass_blocks: Vec<(usize, DMatrix<f64>)>,
    /// What each of `mass_blocks` belongs to, for messages ("body 'boom2'", "the rotor of
    /// joint 3").
    block_names: Vec<String>,
    /// Cholesky factors of the flexible bodies' `mass_blocks` (lower triangles), and the
    /// other blocks' inverses (see [`is_factored`]).
    factors: Vec<DMatrix<f64>>,
    inverses: Vec<DMatrix<f64>>,
    /// The reciprocal pivots of each factor in `factors`.
    block_pivots: Vec<Vec<f64>>,
    force: DVector<f64>,
    set: ConstraintSet,
    /// For every part of every constraint block (in row order), the mass block it lies on.
    part_block: Vec<Vec<usize>>,
    /// The constraint parts on each mass block: (index in `order`, part).
    on_block: Vec<Vec<(usize, usize)>>,
    /// M_b⁻¹ Jᵀ for every part, indexed like `part_block`.
    m_inv_jt: Vec<Vec<DMatrix<f64>>>,
    /// S = J M⁻¹ Jᵀ: only its lower envelope, rows j..=`schur_column_end[j]` of column j,
    /// is used.
    schur: DMatrix<f64>,
    /// A copy of S for the projection's dense fallback.
    schur_saved: DMatrix<f64>,
    schur_column_end: Vec<usize>,
    /// 1 / the pivots of S's factor.
    schur_reciprocal_pivots: Vec<f64>,
    /// Whether S is block-tridiagonal in blocks of [`BLOCK`] rows (compliant joints, no
    /// anchor), for the factorisation by blocks.
    schur_in_blocks: bool,
    /// Right-hand side of the Schur system, then its solution (λ or μ).
    multipliers: DVector<f64>,
    /// γ of (22), and constraint residuals or rates for the projection.
    rows: DVector<f64>,
    m_inv_f: DVector<f64>,
    /// The mass-weighted correction of the projection.
    correction: DVector<f64>,
    pub evaluation: Evaluation,
}

/// The constraint blocks of a model, and their row order.
#[derive(Clone, Debug)]
struct ConstraintSet {
    joints: Vec<JointTerms>,
    gears: Vec<ConstraintBlock>,
    anchor: Option<ConstraintBlock>,
    /// The blocks in row order, and their first rows.
    order: Vec<BlockId>,
    row_start: Vec<usize>,
}

impl ConstraintSet {
    fn block(&self, id: BlockId) -> &ConstraintBlock {
        match id {
            BlockId::Joint(j) => &self.joints[j].block,
            BlockId::Gear(j) => &self.gears[j],
            BlockId::Anchor => self.anchor.as_ref().expect("the model has an anchor"),
        }
    }

    fn blocks(&self) -> impl Iterator<Item = &ConstraintBlock> + '_ {
        self.order.iter().map(|&id| self.block(id))
    }
}

impl Workspace {
    fn constraint_rows(&self) -> usize {
        self.rows.len()
    }

    /// The buffers of body `b`'s inertia quantities and mass matrix block.
    pub(crate) fn body_buffers(&mut self, b: usize) -> (&mut BodyInertia, &mut DMatrix<f64>) {
        (&mut self.inertia[b], &mut self.mass_blocks[b].1)
    }

    /// The diagonal block of the body or rotor whose coordinates start at `col`.
    fn mass_block_at(&self, col: usize) -> usize {
        self.mass_blocks
            .binary_search_by_key(&col, |(c, _)| *c)
            .expect("every constraint part starts at a mass block")
    }
}

impl ArmModel {
    /// The buffers of the dynamics for this model (with its current anchor).
    pub fn workspace(&self) -> Workspace {
        let nj = self.joint_count();
        let nv = self.layout.velocity_len();
        let inertia = self
            .bodies
            .iter()
            .map(|b| BodyInertia::new(b.modal_count()))
            .collect();
        let mut mass_blocks = Vec::with_capacity(self.bodies.len() + nj);
        for body in self.layout.bodies() {
            let w = body.velocity_len();
            mass_blocks.push((body.velocity, DMatrix::zeros(w, w)));
        }
        for j in 0..nj {
            mass_blocks.push((self.rotor_offset(j), DMatrix::zeros(1, 1)));
        }
        let block_names = self
            .bodies
            .iter()
            .map(|b| format!("body '{}'", b.name))
            .chain((1..=nj).map(|j| format!("the rotor of joint {j}")))
            .collect();
        let factors: Vec<DMatrix<f64>> = mass_blocks.iter().map(|(_, m)| m.clone()).collect();
        let inverses = factors.clone();
        let block_pivots = mass_blocks
            .iter()
            .map(|(_, m)| vec![0.0; m.nrows()])
            .collect();
        let joints: Vec<JointTerms> = (0..nj).map(|j| self.new_joint_terms(j)).collect();
        let mut gears = Vec::new();
        let mut order = Vec::new();
        for (j, terms) in joints.iter().enumerate() {
            if self.options.rigid_joints {
                let mut columns: Vec<(usize, usize)> = terms
                    .angle_parts
                    .iter()
                    .map(|(col, row)| (*col, row.len()))
                    .collect();
                columns.push((self.rotor_offset(j), 1));
                gears.push(ConstraintBlock::new(1, &columns));
                order.push(BlockId::Gear(j));
            }
            order.push(BlockId::Joint(j));
        }
        let last = self.bodies.len() - 1;
        let anchor = self.end_effector_anchor.map(|_| {
            order.push(BlockId::Anchor);
            let body = self.layout.body(last);
            ConstraintBlock::new(3, &[(body.velocity, body.velocity_len())])
        });
        let mut ws = Workspace {
            frames: vec![
                BodyFrame {
                    origin: Vector3::zeros(),
                    rotation: Matrix3::identity(),
                    linear_velocity: Vector3::zeros(),
                    angular_velocity: Vector3::zeros(),
                };
                self.bodies.len()
            ],
            inertia,
            mass_blocks,
            block_names,
            factors,
            inverses,
            block_pivots,
            force: DVector::zeros(nv),
            set: ConstraintSet {
                joints,
                gears,
                anchor,
                order,
                row_start: Vec::new(),
            },
            part_block: Vec::new(),
            on_block: Vec::new(),
            m_inv_jt: Vec::new(),
            schur: DMatrix::zeros(0, 0),
            schur_saved: DMatrix::zeros(0, 0),
            schur_column_end: Vec::new(),
            schur_reciprocal_pivots: Vec::new(),
            schur_in_blocks: false,
            multipliers: DVector::zeros(0),
            rows: DVector::zeros(0),
            m_inv_f: DVector::zeros(nv),
            correction: DVector::zeros(nv),
            evaluation: Evaluation {
                acceleration: DVector::zeros(nv),
                joint_angle: vec![0.0; nj],
                joint_rate: vec![0.0; nj],
                joint_acceleration: vec![0.0; nj],
                joint_torque: vec![0.0; nj],
                constraint_violation: 0.0,
                used_null_space: false,
            },
        };
        // The structure of the Schur complement: which parts meet on which mass block. In a
        // serial chain S is banded (a joint's rows meet only its neighbours'); its envelope
        // follows from the structure alone.
        let mut row_start = Vec::with_capacity(ws.set.order.len());
        let mut part_block = Vec::with_capacity(ws.set.order.len());
        let mut m_inv_jt = Vec::with_capacity(ws.set.order.len());
        let mut on_block = vec![Vec::new(); ws.mass_blocks.len()];
        let mut rows = 0;
        for (bi, &id) in ws.set.order.iter().enumerate() {
            let block = ws.set.block(id);
            row_start.push(rows);
            rows += block.rows();
            let mut blocks_of_parts = Vec::with_capacity(block.parts.len());
            let mut ys = Vec::with_capacity(block.parts.len());
            for (pi, (col, jac)) in block.parts.iter().enumerate() {
                let mb = ws.mass_block_at(*col);
                blocks_of_parts.push(mb);
                on_block[mb].push((bi, pi));
                ys.push(DMatrix::zeros(jac.ncols(), jac.nrows()));
            }
            part_block.push(blocks_of_parts);
            m_inv_jt.push(ys);
        }
        // The last row of every column of S's lower triangle that a pair of blocks on a
        // common mass block reaches, made non-decreasing: the envelope the factor fills.
        let mut column_end: Vec<usize> = (0..rows).collect();
        for parts in &on_block {
            for &(bi, _) in parts {
                for &(bj, _) in parts {
                    if row_start[bi] < row_start[bj] {
                        continue;
                    }
                    let last_row = row_start[bi] + ws.set.block(ws.set.order[bi]).rows() - 1;
                    let columns = ws.set.block(ws.set.order[bj]).rows();
                    for end in &mut column_end[row_start[bj]..row_start[bj] + columns] {
                        *end = (*end).max(last_row);
                    }
                }
            }
        }
        for j in 1..rows {
            column_end[j] = column_end[j].max(column_end[j - 1]);
        }
        ws.set.row_start = row_start;
        ws.part_block = part_block;
        ws.on_block = on_block;
        ws.m_inv_jt = m_inv_jt;
        ws.schur = DMatrix::zeros(rows, rows);
        ws.schur_saved = DMatrix::zeros(rows, rows);
        ws.schur_in_blocks = rows > 0
            && rows % BLOCK == 0
            && column_end
                .iter()
                .enumerate()
                .all(|(j, &end)| end == (j / BLOCK * BLOCK + 2 * BLOCK - 1).min(rows - 1));
        ws.schur_column_end = column_end;
        ws.schur_reciprocal_pivots = vec![0.0; rows];
        ws.multipliers = DVector::zeros(rows);
        ws.rows = DVector::zeros(rows);
        ws
    }

    /// With geometric stiffening, an error naming the first boom whose shortening at `c`
    /// (after [`Self::assemble`]) exceeds [`MAX_SHORTENING`].
    fn check_shortening(&self, ws: &Workspace, c: &Coordinates) -> Result<(), String> {
        for (b, body) in self.bodies.iter().enumerate() {
            if let Some(s) = body.shortening() {
                let (qf, _) = self.modal(c, b);
                let ratio = 0.5 * ws.inertia[b].shortening_first.dot(&qf) / s.beam_first_moment;
                if ratio > MAX_SHORTENING {
                    return Err(format!(
                        "body '{}': its deflection draws the boom in by {:.1} % (half its mean \
                         square slope), beyond the {:.0} % to which geometric_stiffening's \
                         second-order shortening holds",
                        body.name,
                        100.0 * ratio,
                        100.0 * MAX_SHORTENING
                    ));
                }
            }
        }
        Ok(())
    }

    /// Mass blocks, forces (with `loads`; `None`: no motor or external loads) and
    /// constraint blocks at `c`, into `ws`.
    fn assemble(
        &self,
        ws: &mut Workspace,
        c: &Coordinates,
        loads: Option<&Loads>,
        angle_reference: &[f64],
    ) {
        assert_eq!(
            ws.set.anchor.is_some(),
            self.end_effector_anchor.is_some(),
            "the workspace was made for another model"
        );
        for (b, body) in self.bodies.iter().enumerate() {
            ws.frames[b] = self.body_frame(c, b);
            let frame = &ws.frames[b];
            let (qf, qf_dot) = self.modal(c, b);
            let bi = &mut ws.inertia[b];
            body_inertia(body, &qf, bi);
            mass_matrix(body, bi, &frame.rotation, &mut ws.mass_blocks[b].1);
            let l = self.layout.body(b);
            let width = l.velocity_len();
            let mut q = ws.force.rows_mut(l.velocity, width);
            quadratic_velocity(
                body,
                bi,
                &frame.rotation,
                &frame.angular_velocity,
                &qf_dot,
                q.rows_mut(0, width),
            );
            q.as_mut_slice().iter_mut().for_each(|x| *x = -*x);
            add_gravity_force(
                body,
                bi,
                &frame.rotation,
                &self.gravity,
                q.rows_mut(0, width),
            );
            if let Some(modes) = &body.modes {
                let mut tail = q.rows_mut(MODAL_VELOCITY, modes.count);
                tail.gemv(-1.0, &modes.stiffness, &qf, 1.0);
                tail.gemv(-1.0, &modes.damping, &qf_dot, 1.0);
            }
        }
        if let Some(loads) = loads {
            // External wrenches.
            let last = self.bodies.len() - 1;
            let ee_frame = &ws.frames[last];
            let w = &loads.end_effector_wrench;
            let f = Vector3::new(w[0], w[1], w[2]);
            let t = Vector3::new(w[3], w[4], w[5]);
            let l = self.layout.body(last);
            let moment = self.ee_origin.cross(&(ee_frame.rotation.transpose() * f))
                + ee_frame.rotation.transpose() * t;
            for k in 0..3 {
                ws.force[l.linear() + k] += f[k];
                ws.force[l.angular() + k] += moment[k];
            }
            if self.base_kind == arm::BaseKind::FreeFloating {
                let base = &ws.frames[0];
                let w = &loads.base_wrench;
                let moment = base.rotation.transpose() * Vector3::new(w[3], w[4], w[5]);
                let l = self.layout.body(0);
                for k in 0..3 {
                    ws.force[l.linear() + k] += w[k];
                    ws.force[l.angular() + k] += moment[k];
                }
            }
        }

        let nb = self.bodies.len();
        for (j, joint) in self.joints.iter().enumerate() {
            let terms = &mut ws.set.joints[j];
            let child = &ws.frames[joint.child];
            let frames = Some(ws.frames.as_slice());
            self.fill_joint_terms_with(c, frames, child, j, angle_reference[j], terms);
            let d = &joint.drive;
            let rotor = self.rotor_offset(j);
            let rotor_rate = c.velocity[rotor];
            let mut rotor_force = match loads {
                Some(l) => d.gear_ratio * d.torque_constant * l.motor_current[j],
                None => 0.0,
            };
            if self.options.friction {
                rotor_force -= d.friction_torque(rotor_rate);
            }
            let mut spring_torque = 0.0;
            if self.options.rigid_joints {
                // θ_m − q = 0: the rotor is geared rigidly to the link.
                let gear = &mut ws.set.gears[j];
                let rotor_part = gear.parts.len() - 1;
                for (part, (_, row)) in terms.angle_parts.iter().enumerate() {
                    let jac = &mut gear.parts[part].1;
                    for k in 0..row.len() {
                        jac[(0, k)] = -row[k];
                    }
                }
                gear.parts[rotor_part].1[(0, 0)] = 1.0;
                gear.value[0] = c.rotor_angle[j] - terms.angle;
                gear.velocity_product[0] = -terms.angle_velocity_product;
            } else {
                let tau = d.joint_stiffness * (c.rotor_angle[j] - terms.angle)
                    + d.joint_damping * (rotor_rate - terms.angle_rate);
                spring_torque = tau;
                rotor_force -= tau;
                for (col, row) in &terms.angle_parts {
                    ws.force.rows_mut(*col, row.len()).axpy(tau, row, 1.0);
                }
            }
            ws.force[rotor] = rotor_force;
            ws.mass_blocks[nb + j].1[(0, 0)] = d.reflected_inertia();
            let e = &mut ws.evaluation;
            e.joint_angle[j] = terms.angle;
            e.joint_rate[j] = terms.angle_rate;
            e.joint_torque[j] = spring_torque;
        }
        if let (Some(anchor), Some(block)) = (&self.end_effector_anchor, ws.set.anchor.as_mut()) {
            self.fill_anchor_block(c, anchor, block);
        }
    }

    /// The end-effector anchor r_9 + A_9 ū_ee − p = 0 (the last link is rigid).
    fn fill_anchor_block(
        &self,
        c: &Coordinates,
        anchor: &Vector3<f64>,
        block: &mut ConstraintBlock,
    ) {
        let last = self.bodies.len() - 1;
        let f = self.body_frame(c, last);
        let u = self.ee_origin;
        let w = f.angular_velocity;
        let value = f.origin + f.rotation * u - anchor;
        let jac = &mut block.parts[0].1;
        jac.as_mut_slice().fill(0.0);
        for i in 0..3 {
            jac[(i, LINEAR + i)] = 1.0;
        }
        // d/dt (A ū) = A (ω̄ × ū) = −A ũ ω̄
        jac.fixed_view_mut::<3, 3>(0, ANGULAR)
            .copy_from(&(-(f.rotation * crate::terms::skew(&u))));
        let vp = f.rotation * w.cross(&w.cross(&u));
        for i in 0..3 {
            block.value[i] = value[i];
            block.velocity_product[i] = vp[i];
        }
    }

    /// v̇ and the joint quantities at `c` (allocates its buffers; see [`Self::evaluate_with`]).
    pub fn evaluate(
        &self,
        c: &Coordinates,
        loads: &Loads,
        angle_reference: &[f64],
        solver: Solver,
        stabilization: Stabilization,
    ) -> Result<Evaluation, String> {
        let mut ws = self.workspace();
        self.evaluate_with(&mut ws, c, loads, angle_reference, solver, stabilization)?;
        Ok(ws.evaluation)
    }

    /// v̇ and the joint quantities at `c`, into `ws.evaluation`. Allocates nothing on the
    /// KKT path.
    pub fn evaluate_with<'w>(
        &self,
        ws: &'w mut Workspace,
        c: &Coordinates,
        loads: &Loads,
        angle_reference: &[f64],
        solver: Solver,
        stabilization: Stabilization,
    ) -> Result<&'w Evaluation, String> {
        // A stage of a step that overflowed gives non-finite coordinates, on which the
        // null-space method's SVD would iterate for ever.
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let inputs = [
            c.position.as_slice(),
            c.velocity.as_slice(),
            c.rotor_angle.as_slice(),
            &loads.motor_current,
            &loads.end_effector_wrench,
            &loads.base_wrench,
        ];
        if !inputs.into_iter().all(finite) {
            return Err("the dynamics were asked at non-finite coordinates or loads".into());
        }
        self.assemble(ws, c, Some(loads), angle_reference);
        self.check_shortening(ws, c)?;
        let mut violation: f64 = 0.0;
        for k in 0..ws.set.order.len() {
            let (start, id) = (ws.set.row_start[k], ws.set.order[k]);
            let rows = ws.set.block(id).rows();
            // Φ̇ first, then γ − 2α Φ̇ − β² Φ in place.
            let mut gamma = ws.rows.rows_mut(start, rows);
            let block = ws.set.block(id);
            block.rate_into(&c.velocity, gamma.rows_mut(0, rows));
            for i in 0..rows {
                gamma[i] = -block.velocity_product[i]
                    - 2.0 * stabilization.alpha * gamma[i]
                    - stabilization.beta * stabilization.beta * block.value[i];
                violation = violation.max(block.value[i].abs());
            }
        }
        let used_null_space = match solver {
            Solver::NullSpace => {
                null_space_solve(ws)?;
                true
            }
            Solver::Kkt | Solver::Auto => match schur_solve(ws) {
                Ok(()) => false,
                Err(e) if solver == Solver::Kkt => return Err(e),
                Err(_) => {
                    null_space_solve(ws)?;
                    true
                }
            },
        };
        let e = &mut ws.evaluation;
        for (j, terms) in ws.set.joints.iter().enumerate() {
            let mut q_ddot = terms.angle_velocity_product;
            for (col, row) in &terms.angle_parts {
                q_ddot += row.dot(&e.acceleration.rows(*col, row.len()));
            }
            e.joint_acceleration[j] = q_ddot;
        }
        if self.options.rigid_joints {
            // The multiplier of each rotor's gear constraint is the torque it passes on.
            for (k, id) in ws.set.order.iter().enumerate() {
                if let BlockId::Gear(j) = *id {
                    e.joint_torque[j] = ws.multipliers[ws.set.row_start[k]];
                }
            }
        }
        e.constraint_violation = violation;
        e.used_null_space = used_null_space;
        Ok(&ws.evaluation)
    }
}

/// Whether the mass block of this width is used through its Cholesky factor (a flexible
/// body's) rather than its inverse. Forming the explicit 10×10 inverse cost more than the
/// solves it saved (M_b⁻¹ Jᵀ has only 10 columns per body, and M_b⁻¹ F one).
fn is_factored(width: usize) -> bool {
    width != 1 && width != 6
}

/// Inverts the diagonal blocks of M into `ws.inverses`: rotors by division, rigid bodies
/// in closed form; factors flexible bodies' into `ws.factors` (Cholesky).
fn invert_mass_blocks(ws: &mut Workspace) -> Result<(), String> {
    let blocks = ws
        .mass_blocks
        .iter()
        .zip(&ws.block_names)
        .zip(&mut ws.factors)
        .zip(&mut ws.inverses)
        .zip(&mut ws.block_pivots);
    for (((((_, m), name), factor), inverse), pivots) in blocks {
        let inverted = match m.nrows() {
            1 => {
                let x = m[(0, 0)];
                if !(x > 0.0 && x.is_finite()) {
                    return Err(format!("the inertia of {name} is not positive"));
                }
                inverse[(0, 0)] = 1.0 / x;
                true
            }
            6 => match rigid_body_inverse(m) {
                Some(inv) => {
                    inverse.as_mut_slice().copy_from_slice(inv.as_slice());
                    true
                }
                None => false,
            },
            _ => {
                factor.as_mut_slice().copy_from_slice(m.as_slice());
                cholesky_in_place(factor, pivots)
            }
        };
        if !inverted {
            return Err(format!(
                "the mass matrix of {name} is not positive definite (a boom bent far beyond \
                 small deflections, or an inertia that is not physical)"
            ));
        }
    }
    Ok(())
}

/// The inverse of a rigid body's mass matrix [m 1, B; Bᵀ, J] through the Schur complement of
/// its mass, J_c = J − BᵀB/m (the inertia about the centre of mass): a 3×3 inverse instead
/// of a 6×6 factorisation. `None` if it is not positive definite.
fn rigid_body_inverse(m: &DMatrix<f64>) -> Option<Matrix6<f64>> {
    let mass = m[(LINEAR, LINEAR)];
    if !(mass > 0.0 && mass.is_finite()) {
        return None;
    }
    let b: Matrix3<f64> = m.fixed_view::<3, 3>(LINEAR, ANGULAR).into_owned();
    let j: Matrix3<f64> = m.fixed_view::<3, 3>(ANGULAR, ANGULAR).into_owned();
    let centre_inertia = j - b.transpose() * b / mass;
    let centre_inverse = symmetric_positive_inverse(&centre_inertia)?;
    let g = b * centre_inverse / mass;
    let mut inv = Matrix6::zeros();
    inv.fixed_view_mut::<3, 3>(LINEAR, LINEAR)
        .copy_from(&(Matrix3::identity() / mass + g * b.transpose() / mass));
    inv.fixed_view_mut::<3, 3>(LINEAR, ANGULAR).copy_from(&(-g));
    inv.fixed_view_mut::<3, 3>(ANGULAR, LINEAR)
        .copy_from(&(-g.transpose()));
    inv.fixed_view_mut::<3, 3>(ANGULAR, ANGULAR)
        .copy_from(&centre_inverse);
    Some(inv)
}

/// The inverse of a symmetric 3×3 matrix by its adjugate, `None` unless it is positive
/// definite (its leading minors positive: Sylvester's criterion). A tenth of the time of
/// nalgebra's generic Cholesky factorisation and inverse, which was a sixth of the cost of
/// inverting a rigid body's mass block.
fn symmetric_positive_inverse(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(0, 2)]);
    let (d, e, f) = (m[(1, 1)], m[(1, 2)], m[(2, 2)]);
    // Cofactors of the first row, then the rest of the symmetric adjugate.
    let (c00, c01, c02) = (d * f - e * e, c * e - b * f, b * e - c * d);
    let det = a * c00 + b * c01 + c * c02;
    let minor = a * d - b * b;
    if !(a > 0.0 && minor > 0.0 && det > 0.0 && det.is_finite()) {
        return None;
    }
    let (c11, c12, c22) = (a * f - c * c, b * c - a * e, minor);
    let s = 1.0 / det;
    Some(Matrix3::new(
        c00 * s,
        c01 * s,
        c02 * s,
        c01 * s,
        c11 * s,
        c12 * s,
        c02 * s,
        c12 * s,
        c22 * s,
    ))
}

/// Inverts M, forms Y = M_b⁻¹ Jᵀ for every constraint part and the lower envelope of
/// S = J M⁻¹ Jᵀ (only parts on the same mass block interact).
fn form_schur_complement(ws: &mut Workspace) -> Result<(), String> {
    invert_mass_blocks(ws)?;
    for k in 0..ws.set.order.len() {
        let parts = &ws.set.block(ws.set.order[k]).parts;
        for (p, (_, jac)) in parts.iter().enumerate() {
            let mb = ws.part_block[k][p];
            let inverse = &ws.inverses[mb];
            if is_factored(inverse.nrows()) {
                // Column c of M_b⁻¹ Jᵀ solves M_b y = (row c of J).
                let (rows, width) = jac.shape();
                let (j, y) = (jac.as_slice(), ws.m_inv_jt[k][p].as_mut_slice());
                for (c, column) in y.chunks_exact_mut(width).enumerate() {
                    for (i, x) in column.iter_mut().enumerate() {
                        *x = j[i * rows + c];
                    }
                    cholesky_solve(&ws.factors[mb], &ws.block_pivots[mb], column);
                }
            } else if jac.shape() == (5, 6) {
                // A joint's rows on a rigid body, the common case: a kernel of fixed size,
                // unrolled and vectorised, and one that skips the identity's columns.
                let (out, inverse, jac) = (
                    ws.m_inv_jt[k][p].as_mut_slice(),
                    inverse.as_slice(),
                    jac.as_slice(),
                );
                match joint_rows_sign(jac, 5) {
                    Some(sign) => product_6x6_transpose_joint_rows(out, inverse, jac, sign),
                    None => product_6x6_transpose_5x6(out, inverse, jac),
                }
            } else {
                product_transpose_skipping_zeros(&mut ws.m_inv_jt[k][p], inverse, jac);
            }
        }
    }
    clear_lower_envelope(&mut ws.schur, &ws.schur_column_end);
    for parts in &ws.on_block {
        for &(bi, pi) in parts {
            for &(bj, pj) in parts {
                // The factorisation reads the lower triangle only.
                if ws.set.row_start[bi] < ws.set.row_start[bj] {
                    continue;
                }
                let jac = &ws.set.block(ws.set.order[bi]).parts[pi].1;
                let y = &ws.m_inv_jt[bj][pj];
                let (row, col) = (ws.set.row_start[bi], ws.set.row_start[bj]);
                if jac.shape() == (5, 6) && y.shape() == (6, 5) {
                    let (jac, y) = (jac.as_slice(), y.as_slice());
                    match joint_rows_sign(jac, 5) {
                        Some(sign) => {
                            add_block_product_joint_rows(&mut ws.schur, row, col, jac, y, sign)
                        }
                        None => add_block_product_5x6(&mut ws.schur, row, col, jac, y),
                    }
                } else {
                    add_block_product(&mut ws.schur, row, col, jac, y);
                }
            }
        }
    }
    Ok(())
}

/// Solves S x = b for b in `ws.multipliers`, in place, S overwritten by its factor.
fn factor_and_solve_schur(ws: &mut Workspace) -> Result<(), String> {
    let rows = ws.constraint_rows();
    let b = ws.multipliers.rows_mut(0, rows);
    if ws.schur_in_blocks {
        block_tridiagonal_cholesky_solve(&mut ws.schur, &mut ws.schur_reciprocal_pivots, b)
    } else {
        envelope_cholesky_solve(
            &mut ws.schur,
            &ws.schur_column_end,
            &mut ws.schur_reciprocal_pivots,
            b,
        )
    }
}

/// Which buffer [`add_m_inv_jt_times`] adds to.
#[derive(Clone, Copy)]
enum Target {
    Acceleration,
    Correction,
}

/// target += scale Σ Y μ over the constraint parts (scale M⁻¹ Jᵀ μ, μ in `ws.multipliers`).
fn add_m_inv_jt_times(ws: &mut Workspace, scale: f64, into: Target) {
    for k in 0..ws.set.order.len() {
        let rows = ws.set.block(ws.set.order[k]).rows();
        let start = ws.set.row_start[k];
        let mu = &ws.multipliers.as_slice()[start..start + rows];
        let parts = &ws.set.block(ws.set.order[k]).parts;
        for (p, (col, _)) in parts.iter().enumerate() {
            let y = &ws.m_inv_jt[k][p];
            let target = match into {
                Target::Acceleration => &mut ws.evaluation.acceleration,
                Target::Correction => &mut ws.correction,
            };
            let target = &mut target.as_mut_slice()[*col..*col + y.nrows()];
            add_product(target, scale, y, mu);
        }
    }
}

/// The KKT system (23) through the Schur complement of the block-diagonal M:
/// S λ = J M⁻¹ F − γ, v̇ = M⁻¹ F − M⁻¹ Jᵀ λ.
fn schur_solve(ws: &mut Workspace) -> Result<(), String> {
    form_schur_complement(ws)?;
    for (b, ((col, m), inverse)) in ws.mass_blocks.iter().zip(&ws.inverses).enumerate() {
        let range = *col..*col + m.nrows();
        let (target, force) = (
            &mut ws.m_inv_f.as_mut_slice()[range.clone()],
            &ws.force.as_slice()[range],
        );
        if is_factored(m.nrows()) {
            target.copy_from_slice(force);
            cholesky_solve(&ws.factors[b], &ws.block_pivots[b], target);
        } else {
            set_product(target, inverse, force);
        }
    }
    for k in 0..ws.set.order.len() {
        let start = ws.set.row_start[k];
        let block = ws.set.block(ws.set.order[k]);
        let rows = block.rows();
        let mut rhs = ws.multipliers.rows_mut(start, rows);
        let gamma = &ws.rows.as_slice()[start..start + rows];
        for (r, g) in rhs.as_mut_slice().iter_mut().zip(gamma) {
            *r = -g;
        }
        let rhs = rhs.as_mut_slice();
        for (col, jac) in &block.parts {
            add_product(
                rhs,
                1.0,
                jac,
                &ws.m_inv_f.as_slice()[*col..*col + jac.ncols()],
            );
        }
    }
    factor_and_solve_schur(ws)?;
    // On slices, as the products: nalgebra's copy walks a strided iterator.
    ws.evaluation
        .acceleration
        .as_mut_slice()
        .copy_from_slice(ws.m_inv_f.as_slice());
    add_m_inv_jt_times(ws, -1.0, Target::Acceleration);
    Ok(())
}

fn dense_jacobian(ws: &Workspace, columns: usize) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(ws.constraint_rows(), columns);
    for (k, block) in ws.set.blocks().enumerate() {
        for (col, jac) in &block.parts {
            let mut view = j.view_mut((ws.set.row_start[k], *col), (block.rows(), jac.ncols()));
            view += jac;
        }
    }
    j
}

/// Relative singular value below which a direction counts as outside the Jacobian's range.
const NULL_SPACE_TOLERANCE: f64 = 1e-10;

/// The null-space method (24)-(25): with the SVD J = U Σ Vᵀ and the numerical rank k, the
/// admissible accelerations are v̇ = v̇_p + Z z, v̇_p = J⁺ γ, Z = the last n − k columns of V,
/// and z solves the reduced (positive definite) system Zᵀ M Z z = Zᵀ (F − M v̇_p).
/// Dense, and it allocates (the SVD): the fallback where the KKT path cannot go.
fn null_space_solve(ws: &mut Workspace) -> Result<(), String> {
    let n = ws.force.len();
    let gamma = &ws.rows;
    let j = dense_jacobian(ws, n);
    let mut m = DMatrix::zeros(n, n);
    for (col, block) in &ws.mass_blocks {
        let w = block.nrows();
        m.view_mut((*col, *col), (w, w)).copy_from(block);
    }
    // SVD of Jᵀ (n × rows) so that V's null-space columns come from the full U: nalgebra's
    // svd() with its tolerance (5 ε) and LAPACK's bound on the QR sweeps (dbdsqr's 6 k²),
    // without which the iteration need not end on a Jacobian whose products overflow.
    let k = n.min(j.nrows());
    let svd = j
        .transpose()
        .try_svd(true, true, 5.0 * f64::EPSILON, 6 * k * k)
        .ok_or("the SVD of the constraint Jacobian did not converge")?;
    let u = svd.u.as_ref().ok_or("SVD failed")?; // n × min(n, rows)
    let vt = svd.v_t.as_ref().ok_or("SVD failed")?;
    let sigma = &svd.singular_values;
    let largest = sigma.amax();
    let rank = sigma
        .iter()
        .filter(|&&s| s > NULL_SPACE_TOLERANCE * largest)
        .count();
    // Range of Jᵀ: the first `rank` columns of U (ordered by nalgebra? sort to be sure).
    let mut order: Vec<usize> = (0..sigma.len()).collect();
    order.sort_by(|&x, &y| sigma[y].total_cmp(&sigma[x]));
    let range_cols: Vec<usize> = order[..rank].to_vec();
    let range = DMatrix::from_fn(n, rank, |r, c| u[(r, range_cols[c])]);
    // Null space of J = orthogonal complement of range(Jᵀ): from a QR of [range | I].
    let mut full = DMatrix::zeros(n, n + rank);
    full.view_mut((0, 0), (n, rank)).copy_from(&range);
    full.view_mut((0, rank), (n, n))
        .copy_from(&DMatrix::identity(n, n));
    let q = full.qr().q();
    let z = q.columns(rank, n - rank).into_owned();
    // Particular solution: v̇_p = J⁺ γ = U_r Σ_r⁻¹ V_rᵀ γ.
    let mut vp = DVector::zeros(n);
    for (k, &c) in range_cols.iter().enumerate() {
        let coeff = vt.row(c).transpose().dot(gamma) / sigma[c];
        vp += coeff * range.column(k);
    }
    let reduced = z.transpose() * &m * &z;
    let rhs = z.transpose() * (&ws.force - &m * &vp);
    let chol = reduced
        .cholesky()
        .ok_or("the reduced mass matrix Zᵀ M Z is not positive definite")?;
    let acc = vp + &z * chol.solve(&rhs);
    // Multipliers from Jᵀ λ = F − M v̇ in the least-squares sense.
    let residual = &ws.force - &m * &acc;
    ws.multipliers.fill(0.0);
    for &c in &range_cols {
        let coeff = u.column(c).dot(&residual) / sigma[c];
        ws.multipliers += coeff * vt.row(c).transpose();
    }
    ws.evaluation.acceleration.copy_from(&acc);
    Ok(())
}

/// Δ = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹ r for r in `ws.rows`: the smallest correction, in the
/// kinetic-energy metric, that changes the constraint rows by r; into `ws.correction`.
/// Through the envelope of the Schur complement; where the Jacobian is rank-deficient,
/// through a dense LU of S (which allocates).
fn mass_weighted_correction(ws: &mut Workspace) -> Result<(), String> {
    form_schur_complement(ws)?;
    // The lower envelope of S, kept for the dense fallback: the factorisation overwrites it.
    ws.multipliers.copy_from(&ws.rows);
    let rows = ws.constraint_rows();
    ws.schur_saved.copy_from(&ws.schur);
    if factor_and_solve_schur(ws).is_err() {
        let mut full = ws.schur_saved.clone();
        for i in 0..rows {
            for k in 0..i {
                full[(k, i)] = full[(i, k)];
            }
        }
        let mu = full
            .lu()
            .solve(&ws.rows)
            .ok_or("the constraint Jacobian is singular; cannot project")?;
        ws.multipliers.copy_from(&mu);
    }
    ws.correction.as_mut_slice().fill(0.0);
    add_m_inv_jt_times(ws, 1.0, Target::Correction);
    Ok(())
}

impl ArmModel {
    /// Projects the coordinates onto the constraint manifold: positions by Newton steps
    /// until the largest residual is below `tolerance`, then velocities exactly. Returns the
    /// final position residual.
    pub fn project(
        &self,
        c: &mut Coordinates,
        angle_reference: &[f64],
        tolerance: f64,
    ) -> Result<f64, String> {
        self.project_with(&mut self.workspace(), c, angle_reference, tolerance)
    }

    /// [`Self::project`] with the buffers `ws`.
    pub fn project_with(
        &self,
        ws: &mut Workspace,
        c: &mut Coordinates,
        angle_reference: &[f64],
        tolerance: f64,
    ) -> Result<f64, String> {
        let mut violation = f64::INFINITY;
        for _ in 0..8 {
            self.assemble(ws, c, None, angle_reference);
            for k in 0..ws.set.order.len() {
                let start = ws.set.row_start[k];
                let block = ws.set.block(ws.set.order[k]);
                let rows = block.rows();
                let residual = &block.value;
                ws.rows.rows_mut(start, rows).copy_from(residual);
            }
            violation = ws.rows.amax();
            if violation <= tolerance {
                break;
            }
            mass_weighted_correction(ws)?;
            ws.correction.neg_mut();
            self.displace(c, &ws.correction);
        }
        if violation > tolerance {
            return Err(format!(
                "constraint projection did not converge (residual {violation:.2e})"
            ));
        }
        self.assemble(ws, c, None, angle_reference);
        for k in 0..ws.set.order.len() {
            let start = ws.set.row_start[k];
            let id = ws.set.order[k];
            let rows = ws.set.block(id).rows();
            let target = ws.rows.rows_mut(start, rows);
            ws.set.block(id).rate_into(&c.velocity, target);
        }
        mass_weighted_correction(ws)?;
        c.velocity -= &ws.correction;
        Ok(violation)
    }

    /// Moves the positions by a displacement given in velocity coordinates (δr, body-axes
    /// rotation δπ, δq_f, rotor angles).
    pub fn displace(&self, c: &mut Coordinates, delta: &DVector<f64>) {
        for b in self.layout.bodies() {
            for k in 0..3 {
                c.position[b.origin() + k] += delta[b.linear() + k];
            }
            let w = b.angular();
            let rotation = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(
                delta[w],
                delta[w + 1],
                delta[w + 2],
            ));
            let q = crate::state::quaternion_at(&c.position, b) * rotation;
            crate::state::set_quaternion(&mut c.position, b, &q);
            for k in 0..b.modal_count {
                c.position[b.modal_position() + k] += delta[b.modal_velocity() + k];
            }
        }
        for j in 0..self.joint_count() {
            c.rotor_angle[j] += delta[self.rotor_offset(j)];
        }
    }
}
