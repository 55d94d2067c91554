//! The equations of motion (21)-(23): M v̇ + Φ_vᵀ λ = Q − q_v, Φ_v v̇ = γ, solved at the
//! acceleration level either through the Schur complement of the block-diagonal M (the
//! KKT system (23) with its structure: only 5×5 joint blocks and (6+n)² body blocks are
//! factored) or, when the constraint Jacobian is rank-deficient, by the null-space method
//! (24)-(25) with a numerical rank test.

use crate::constraints::ConstraintBlock;
use crate::model::ArmModel;
use crate::state::Coordinates;
use crate::terms::{body_inertia, gravity_force, mass_matrix, quadratic_velocity};
use nalgebra::{DMatrix, DVector, Vector3};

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
#[derive(Clone, Debug)]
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

struct Assembled {
    /// Diagonal blocks of M: (first column, block).
    mass_blocks: Vec<(usize, DMatrix<f64>)>,
    force: DVector<f64>,
    blocks: Vec<ConstraintBlock>,
    joint_angle: Vec<f64>,
    joint_rate: Vec<f64>,
    angle_parts: Vec<Vec<(usize, DVector<f64>)>>,
    angle_vp: Vec<f64>,
    spring_torque: Vec<f64>,
}

fn friction_torque(d: &arm::Drive, joint_rate: f64) -> f64 {
    // Viscous + smooth Coulomb on the motor side, seen at the joint (times N).
    let motor_rate = d.gear_ratio * joint_rate;
    d.gear_ratio
        * (d.viscous_friction * motor_rate
            + d.coulomb_friction * (motor_rate / d.coulomb_velocity).tanh())
}

impl ArmModel {
    fn assemble(&self, c: &Coordinates, loads: &Loads, angle_reference: &[f64]) -> Assembled {
        let nv = self.velocity_size + self.joint_count();
        let mut force = DVector::zeros(nv);
        let mut mass_blocks = Vec::with_capacity(self.bodies.len() + self.joint_count());
        for (b, body) in self.bodies.iter().enumerate() {
            let frame = self.body_frame(c, b);
            let (qf, qf_dot) = self.modal(c, b);
            let bi = body_inertia(body, &qf);
            let width = 6 + body.modal_count();
            let mut m = DMatrix::zeros(width, width);
            mass_matrix(body, &bi, &frame.rotation, &mut m);
            let mut qv = DVector::zeros(width);
            quadratic_velocity(
                body,
                &bi,
                &frame.rotation,
                &frame.angular_velocity,
                &qf_dot,
                &mut qv,
            );
            let mut q = -qv;
            gravity_force(body, &bi, &frame.rotation, &self.gravity, &mut q);
            if let Some(modes) = &body.modes {
                let elastic = &modes.stiffness * &qf + &modes.damping * &qf_dot;
                let mut tail = q.rows_mut(6, body.modal_count());
                tail -= elastic;
            }
            let o = self.velocity_offset[b];
            force.rows_mut(o, width).copy_from(&q);
            mass_blocks.push((o, m));
        }
        // External wrenches.
        let last = self.bodies.len() - 1;
        let ee_frame = self.body_frame(c, last);
        let f = Vector3::new(
            loads.end_effector_wrench[0],
            loads.end_effector_wrench[1],
            loads.end_effector_wrench[2],
        );
        let t = Vector3::new(
            loads.end_effector_wrench[3],
            loads.end_effector_wrench[4],
            loads.end_effector_wrench[5],
        );
        let o = self.velocity_offset[last];
        let moment = self.ee_origin.cross(&(ee_frame.rotation.transpose() * f))
            + ee_frame.rotation.transpose() * t;
        for k in 0..3 {
            force[o + k] += f[k];
            force[o + 3 + k] += moment[k];
        }
        if self.base_kind == arm::BaseKind::FreeFloating {
            let base = self.body_frame(c, 0);
            let w = &loads.base_wrench;
            let moment = base.rotation.transpose() * Vector3::new(w[3], w[4], w[5]);
            for k in 0..3 {
                force[k] += w[k];
                force[3 + k] += moment[k];
            }
        }

        let mut blocks = Vec::with_capacity(2 * self.joint_count());
        let mut joint_angle = Vec::with_capacity(self.joint_count());
        let mut joint_rate = Vec::with_capacity(self.joint_count());
        let mut angle_parts = Vec::with_capacity(self.joint_count());
        let mut angle_vp = Vec::with_capacity(self.joint_count());
        let mut spring_torque = vec![0.0; self.joint_count()];
        for (j, joint) in self.joints.iter().enumerate() {
            let terms = self.joint_terms(c, j, angle_reference[j]);
            let d = &joint.drive;
            let rotor = self.rotor_offset(j);
            let rotor_rate = c.velocity[rotor];
            let mut rotor_force = d.gear_ratio * d.torque_constant * loads.motor_current[j];
            if self.options.friction {
                rotor_force -= friction_torque(d, rotor_rate);
            }
            if self.options.rigid_joints {
                // θ_m − q = 0: the rotor is geared rigidly to the link.
                let mut parts: Vec<(usize, DMatrix<f64>)> = terms
                    .angle_parts
                    .iter()
                    .map(|(col, row)| {
                        (*col, -DMatrix::from_row_slice(1, row.len(), row.as_slice()))
                    })
                    .collect();
                parts.push((rotor, DMatrix::from_element(1, 1, 1.0)));
                blocks.push(ConstraintBlock {
                    value: DVector::from_element(1, c.rotor_angle[j] - terms.angle),
                    parts,
                    velocity_product: DVector::from_element(1, -terms.angle_velocity_product),
                });
            } else {
                let tau = d.joint_stiffness * (c.rotor_angle[j] - terms.angle)
                    + d.joint_damping * (rotor_rate - terms.angle_rate);
                spring_torque[j] = tau;
                rotor_force -= tau;
                for (col, row) in &terms.angle_parts {
                    let mut seg = force.rows_mut(*col, row.len());
                    seg += tau * row;
                }
            }
            force[rotor] += rotor_force;
            mass_blocks.push((rotor, DMatrix::from_element(1, 1, d.reflected_inertia())));
            joint_angle.push(terms.angle);
            joint_rate.push(terms.angle_rate);
            angle_parts.push(terms.angle_parts);
            angle_vp.push(terms.angle_velocity_product);
            blocks.push(terms.block);
        }
        if let Some(anchor) = &self.end_effector_anchor {
            blocks.push(self.anchor_block(c, anchor));
        }
        Assembled {
            mass_blocks,
            force,
            blocks,
            joint_angle,
            joint_rate,
            angle_parts,
            angle_vp,
            spring_torque,
        }
    }

    /// The end-effector anchor r_9 + A_9 ū_ee − p = 0 (the last link is rigid).
    fn anchor_block(&self, c: &Coordinates, anchor: &Vector3<f64>) -> ConstraintBlock {
        let last = self.bodies.len() - 1;
        let f = self.body_frame(c, last);
        let u = self.ee_origin;
        let w = f.angular_velocity;
        let value = f.origin + f.rotation * u - anchor;
        let mut jac = DMatrix::zeros(3, 6 + self.bodies[last].modal_count());
        for i in 0..3 {
            jac[(i, i)] = 1.0;
        }
        // d/dt (A ū) = A (ω̄ × ū) = −A ũ ω̄
        jac.view_mut((0, 3), (3, 3))
            .copy_from(&(-(f.rotation * crate::terms::skew(&u))));
        let vp = f.rotation * w.cross(&w.cross(&u));
        ConstraintBlock {
            value: DVector::from_column_slice(value.as_slice()),
            parts: vec![(self.velocity_offset[last], jac)],
            velocity_product: DVector::from_column_slice(vp.as_slice()),
        }
    }

    /// v̇ and the joint quantities at `c`.
    pub fn evaluate(
        &self,
        c: &Coordinates,
        loads: &Loads,
        angle_reference: &[f64],
        solver: Solver,
        stabilization: Stabilization,
    ) -> Result<Evaluation, String> {
        let a = self.assemble(c, loads, angle_reference);
        let rows: usize = a.blocks.iter().map(ConstraintBlock::rows).sum();
        let mut gamma = DVector::zeros(rows);
        let mut violation: f64 = 0.0;
        let mut r = 0;
        for block in &a.blocks {
            let rate = block.rate(&c.velocity);
            for i in 0..block.rows() {
                gamma[r + i] = -block.velocity_product[i]
                    - 2.0 * stabilization.alpha * rate[i]
                    - stabilization.beta * stabilization.beta * block.value[i];
                violation = violation.max(block.value[i].abs());
            }
            r += block.rows();
        }
        let (acceleration, multipliers, used_null_space) = match solver {
            Solver::NullSpace => {
                let (acc, lambda) = null_space_solve(&a, &gamma)?;
                (acc, lambda, true)
            }
            Solver::Kkt | Solver::Auto => match schur_solve(&a, &gamma) {
                Ok((acc, lambda)) => (acc, lambda, false),
                Err(e) if solver == Solver::Kkt => return Err(e),
                Err(_) => {
                    let (acc, lambda) = null_space_solve(&a, &gamma)?;
                    (acc, lambda, true)
                }
            },
        };
        let mut joint_acceleration = Vec::with_capacity(self.joint_count());
        for (parts, vp) in a.angle_parts.iter().zip(&a.angle_vp) {
            let mut q_ddot = *vp;
            for (col, row) in parts {
                q_ddot += row.dot(&acceleration.rows(*col, row.len()));
            }
            joint_acceleration.push(q_ddot);
        }
        let joint_torque = if self.options.rigid_joints {
            // The multiplier of each rotor's gear constraint is the torque it passes on.
            let mut torques = Vec::with_capacity(self.joint_count());
            let mut r = 0;
            for block in &a.blocks {
                if block.rows() == 1 {
                    torques.push(multipliers[r]);
                }
                r += block.rows();
            }
            torques
        } else {
            a.spring_torque.clone()
        };
        Ok(Evaluation {
            acceleration,
            joint_angle: a.joint_angle,
            joint_rate: a.joint_rate,
            joint_acceleration,
            joint_torque,
            constraint_violation: violation,
            used_null_space,
        })
    }
}

/// Factors of the diagonal blocks of M, by first column.
fn block_inverses(a: &Assembled) -> Result<Vec<(usize, DMatrix<f64>)>, String> {
    a.mass_blocks
        .iter()
        .map(|(col, m)| {
            // The rotors are 1×1 blocks: no factorisation needed.
            if m.nrows() == 1 {
                let x = m[(0, 0)];
                if !(x > 0.0 && x.is_finite()) {
                    return Err(format!("the rotor inertia at column {col} is not positive"));
                }
                return Ok((*col, DMatrix::from_element(1, 1, 1.0 / x)));
            }
            let chol = m.clone().cholesky().ok_or_else(|| {
                format!("the mass matrix block at column {col} is not positive definite")
            })?;
            Ok((*col, chol.inverse()))
        })
        .collect()
}

/// Relative size of the smallest pivot below which the Schur complement counts as singular.
const RANK_TOLERANCE: f64 = 1e-12;

/// A constraint part on one mass block: its constraint block's index, J, and M_b⁻¹ Jᵀ.
type PartOnBlock<'a> = (usize, &'a DMatrix<f64>, DMatrix<f64>);

fn schur_solve(
    a: &Assembled,
    gamma: &DVector<f64>,
) -> Result<(DVector<f64>, DVector<f64>), String> {
    let inverses = block_inverses(a)?;
    let m_inv_f = {
        let mut x = DVector::zeros(a.force.len());
        for (col, inv) in &inverses {
            let w = inv.nrows();
            x.rows_mut(*col, w)
                .copy_from(&(inv * a.force.rows(*col, w)));
        }
        x
    };
    let rows: usize = a.blocks.iter().map(ConstraintBlock::rows).sum();
    let mut row_start = Vec::with_capacity(a.blocks.len());
    let mut r = 0;
    for b in &a.blocks {
        row_start.push(r);
        r += b.rows();
    }
    // S = J M⁻¹ Jᵀ: only parts on the same body block interact. In a serial chain that
    // makes S banded (a joint's rows meet only its neighbours'); the bandwidth is measured
    // here and the factorisation below works inside the band.
    let mut schur = DMatrix::zeros(rows, rows);
    let mut bandwidth = 0usize;
    let mut rhs = -gamma.clone();
    // The constraint parts on each mass block, with Y = M_b⁻¹ Jᵀ for each (M_b⁻¹ is
    // symmetric, so Y = (J M_b⁻¹)ᵀ).
    let mut on_block: Vec<Vec<PartOnBlock>> = vec![Vec::new(); inverses.len()];
    for (bi, block) in a.blocks.iter().enumerate() {
        for (col, jac) in &block.parts {
            let mb = inverses
                .binary_search_by_key(col, |(c, _)| *c)
                .expect("every constraint part starts at a mass block");
            let inv = &inverses[mb].1;
            let y = (jac * inv).transpose();
            let seg = jac * m_inv_f.rows(*col, jac.ncols());
            let mut target = rhs.rows_mut(row_start[bi], block.rows());
            target += seg;
            on_block[mb].push((bi, jac, y));
        }
    }
    for parts in &on_block {
        for (bi, jac, _) in parts {
            for (bj, _, y) in parts {
                let (ri, rj) = (a.blocks[*bi].rows(), a.blocks[*bj].rows());
                let lower = row_start[*bi].min(row_start[*bj]);
                let upper = (row_start[*bi] + ri).max(row_start[*bj] + rj);
                bandwidth = bandwidth.max(upper - lower - 1);
                schur
                    .view_mut((row_start[*bi], row_start[*bj]), (ri, rj))
                    .gemm(1.0, jac, y, 1.0);
            }
        }
    }
    let lambda = banded_cholesky_solve(schur, bandwidth, rhs)?;
    // v̇ = M⁻¹ (F − Jᵀ λ)
    let mut reaction = a.force.clone();
    for (bi, block) in a.blocks.iter().enumerate() {
        let l = lambda.rows(row_start[bi], block.rows());
        for (col, jac) in &block.parts {
            let mut seg = reaction.rows_mut(*col, jac.ncols());
            seg -= jac.transpose() * l;
        }
    }
    let mut acc = DVector::zeros(a.force.len());
    for (col, inv) in &inverses {
        let w = inv.nrows();
        acc.rows_mut(*col, w)
            .copy_from(&(inv * reaction.rows(*col, w)));
    }
    Ok((acc, lambda))
}

/// Solves S x = b for the symmetric positive definite S whose entries vanish further than
/// `bandwidth` from the diagonal: a Cholesky factorisation inside the band (n p² instead of
/// n³/3 operations) with the rank test on its pivots.
fn banded_cholesky_solve(
    mut s: DMatrix<f64>,
    bandwidth: usize,
    mut b: DVector<f64>,
) -> Result<DVector<f64>, String> {
    let n = s.nrows();
    let max_diag = s.diagonal().amax();
    // Lower factor L in place (S = L Lᵀ), column by column.
    for j in 0..n {
        let first = j.saturating_sub(bandwidth);
        let mut d = s[(j, j)];
        for k in first..j {
            d -= s[(j, k)] * s[(j, k)];
        }
        if d.is_nan() || d <= RANK_TOLERANCE * max_diag {
            return Err(format!(
                "the constraint Jacobian is numerically rank-deficient (pivot ratio {:.1e})",
                d / max_diag
            ));
        }
        let d = d.sqrt();
        s[(j, j)] = d;
        let last = (j + bandwidth).min(n - 1);
        for i in j + 1..=last {
            let mut v = s[(i, j)];
            for k in i.saturating_sub(bandwidth).max(first)..j {
                v -= s[(i, k)] * s[(j, k)];
            }
            s[(i, j)] = v / d;
        }
    }
    // L y = b, then Lᵀ x = y.
    for i in 0..n {
        let mut v = b[i];
        for k in i.saturating_sub(bandwidth)..i {
            v -= s[(i, k)] * b[k];
        }
        b[i] = v / s[(i, i)];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..=(i + bandwidth).min(n - 1) {
            v -= s[(k, i)] * b[k];
        }
        b[i] = v / s[(i, i)];
    }
    Ok(b)
}

fn dense_jacobian(a: &Assembled, columns: usize) -> DMatrix<f64> {
    let rows: usize = a.blocks.iter().map(ConstraintBlock::rows).sum();
    let mut j = DMatrix::zeros(rows, columns);
    let mut r = 0;
    for block in &a.blocks {
        for (col, jac) in &block.parts {
            let mut view = j.view_mut((r, *col), (block.rows(), jac.ncols()));
            view += jac;
        }
        r += block.rows();
    }
    j
}

/// Relative singular value below which a direction counts as outside the Jacobian's range.
const NULL_SPACE_TOLERANCE: f64 = 1e-10;

/// The null-space method (24)-(25): with the SVD J = U Σ Vᵀ and the numerical rank k, the
/// admissible accelerations are v̇ = v̇_p + Z z, v̇_p = J⁺ γ, Z = the last n − k columns of V,
/// and z solves the reduced (positive definite) system Zᵀ M Z z = Zᵀ (F − M v̇_p).
fn null_space_solve(
    a: &Assembled,
    gamma: &DVector<f64>,
) -> Result<(DVector<f64>, DVector<f64>), String> {
    let n = a.force.len();
    let j = dense_jacobian(a, n);
    let mut m = DMatrix::zeros(n, n);
    for (col, block) in &a.mass_blocks {
        let w = block.nrows();
        m.view_mut((*col, *col), (w, w)).copy_from(block);
    }
    // SVD of Jᵀ (n × rows) so that V's null-space columns come from the full U.
    let svd = j.transpose().svd(true, true);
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
    let rhs = z.transpose() * (&a.force - &m * &vp);
    let chol = reduced
        .cholesky()
        .ok_or("the reduced mass matrix Zᵀ M Z is not positive definite")?;
    let acc = vp + &z * chol.solve(&rhs);
    // Multipliers from Jᵀ λ = F − M v̇ in the least-squares sense.
    let residual = &a.force - &m * &acc;
    let mut lambda = DVector::zeros(j.nrows());
    for &c in &range_cols {
        let coeff = u.column(c).dot(&residual) / sigma[c];
        lambda += coeff * vt.row(c).transpose();
    }
    Ok((acc, lambda))
}

/// Δ = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹ r: the smallest correction, in the kinetic-energy metric, that
/// changes the constraint rows by r.
fn mass_weighted_correction(a: &Assembled, r: &DVector<f64>) -> Result<DVector<f64>, String> {
    let inverses = block_inverses(a)?;
    let rows: usize = a.blocks.iter().map(ConstraintBlock::rows).sum();
    let j = dense_jacobian(a, a.force.len());
    let mut m_inv_jt = DMatrix::zeros(a.force.len(), rows);
    for (col, inv) in &inverses {
        let w = inv.nrows();
        let seg = inv * j.columns(*col, w).transpose();
        m_inv_jt.view_mut((*col, 0), (w, rows)).copy_from(&seg);
    }
    let schur = &j * &m_inv_jt;
    let mu = schur
        .lu()
        .solve(r)
        .ok_or("the constraint Jacobian is singular; cannot project")?;
    Ok(m_inv_jt * mu)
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
        let loads = Loads {
            motor_current: vec![0.0; self.joint_count()],
            ..Loads::default()
        };
        let mut violation = f64::INFINITY;
        for _ in 0..8 {
            let a = self.assemble(c, &loads, angle_reference);
            let residual = DVector::from_iterator(
                a.blocks.iter().map(ConstraintBlock::rows).sum(),
                a.blocks.iter().flat_map(|b| b.value.iter().copied()),
            );
            violation = residual.amax();
            if violation <= tolerance {
                break;
            }
            let delta = mass_weighted_correction(&a, &residual)?;
            self.displace(c, &(-delta));
        }
        if violation > tolerance {
            return Err(format!(
                "constraint projection did not converge (residual {violation:.2e})"
            ));
        }
        let a = self.assemble(c, &loads, angle_reference);
        let rate = DVector::from_iterator(
            a.blocks.iter().map(ConstraintBlock::rows).sum(),
            a.blocks
                .iter()
                .flat_map(|b| b.rate(&c.velocity).iter().copied().collect::<Vec<_>>()),
        );
        let delta = mass_weighted_correction(&a, &rate)?;
        c.velocity -= delta;
        Ok(violation)
    }

    /// Moves the positions by a displacement given in velocity coordinates (δr, body-axes
    /// rotation δπ, δq_f, rotor angles).
    pub fn displace(&self, c: &mut Coordinates, delta: &DVector<f64>) {
        for (b, body) in self.bodies.iter().enumerate() {
            let p = self.position_offset[b];
            let v = self.velocity_offset[b];
            for k in 0..3 {
                c.position[p + k] += delta[v + k];
            }
            let rotation = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(
                delta[v + 3],
                delta[v + 4],
                delta[v + 5],
            ));
            let q = crate::state::quaternion_at(&c.position, p) * rotation;
            crate::state::set_quaternion(&mut c.position, p, &q);
            for k in 0..body.modal_count() {
                c.position[p + 7 + k] += delta[v + 6 + k];
            }
        }
        for j in 0..self.joint_count() {
            c.rotor_angle[j] += delta[self.rotor_offset(j)];
        }
    }
}
