//! One flexible link: its modes in both bending directions, the shape and slope matrices at
//! points of the beam, and the constant modal integrals of the floating frame of reference
//! formulation (module docs of [`crate::modes`]), computed once at construction.

use super::beam::{on_beam, ClampedFreeMode};
use super::quadrature::GaussLegendre;
use super::MAX_MODES_PER_DIRECTION;
use crate::Flexible;
use nalgebra::{DMatrix, DVector, DVectorView, Matrix3, Matrix3xX, RowDVector, Vector3};

/// Gauss-Legendre points per panel of the composite rule for the modal integrals.
pub(super) const GAUSS_POINTS: usize = 16;

/// Fewest panels of the composite rule.
const MIN_PANELS: usize = 8;

/// Largest phase (rad) the fastest integrand (a product of two highest-mode terms, phase
/// 2βx) may run through within one panel. A 16-point rule is exact to degree 31, and the
/// Taylor series of such an oscillation over 8 rad has converged to rounding well before
/// that; the tests find the modal masses exact to 1e-14 up to the 20th mode.
const MAX_PANEL_PHASE: f64 = 8.0;

/// The shape and slope matrices `S(x)`, `Θ(x)` at one point of a link, evaluated once (at
/// construction) for a point that does not move along the beam, such as a child joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Attachment {
    x: f64,
    shape: Matrix3xX<f64>,
    slope: Matrix3xX<f64>,
}

impl Attachment {
    /// Where along the link, m.
    pub fn x(&self) -> f64 {
        self.x
    }

    /// `S(x)` (3 × n): the deflection is `S(x) q_f`, m.
    pub fn shape(&self) -> &Matrix3xX<f64> {
        &self.shape
    }

    /// `Θ(x)` (3 × n): the cross-section's small rotation is `Θ(x) q_f`, rad.
    pub fn slope(&self) -> &Matrix3xX<f64> {
        &self.slope
    }

    /// The deflection `u_f(x) = S(x) q_f` in body axes, m.
    pub fn deflection(&self, q_f: &[f64]) -> Result<Vector3<f64>, String> {
        check_length("q_f", q_f, self.shape.ncols())?;
        Ok(&self.shape * DVectorView::from_slice(q_f, q_f.len()))
    }

    /// The cross-section's rotation vector `θ(x) = Θ(x) q_f` in body axes, rad.
    pub fn rotation(&self, q_f: &[f64]) -> Result<Vector3<f64>, String> {
        check_length("q_f", q_f, self.slope.ncols())?;
        Ok(&self.slope * DVectorView::from_slice(q_f, q_f.len()))
    }
}

/// Everything the dynamics evaluates per step ([`Attachment`], [`Self::inertia`],
/// [`Self::quadratic_velocity`], ...) works from these precomputed integrals without
/// allocating.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkModes {
    flexible: Flexible,
    /// The modes of one direction; y and z share them (same beam), only EI differs.
    modes: Vec<ClampedFreeMode>,
    mass: f64,
    first_moment: Vector3<f64>,
    /// `∫ρ u0 u0ᵀ dx`.
    reference_products: Matrix3<f64>,
    /// `S̄ = ∫ρ S dx`.
    modal_first_moment: Matrix3xX<f64>,
    /// `S̄_kl = ∫ρ S_kᵀ S_l dx` (n × n), S_k the k-th row of S.
    shape_products: [[DMatrix<f64>; 3]; 3],
    /// `s̄_kl = ∫ρ u0_k S_l dx` (1 × n).
    reference_shape_products: [[RowDVector<f64>; 3]; 3],
    modal_mass: DMatrix<f64>,
    modal_stiffness: DMatrix<f64>,
}

impl LinkModes {
    /// The link `flexible` with `modes_per_direction` modes (0..=[`MAX_MODES_PER_DIRECTION`];
    /// 0 is a rigid link) for each bending direction.
    pub fn new(flexible: &Flexible, modes_per_direction: usize) -> Result<Self, String> {
        for (name, value) in [
            ("length", flexible.length),
            ("mass_per_length", flexible.mass_per_length),
            ("bending_stiffness_y", flexible.bending_stiffness_y),
            ("bending_stiffness_z", flexible.bending_stiffness_z),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(format!(
                    "flexible.{name} = {value} must be positive and finite"
                ));
            }
        }
        if modes_per_direction > MAX_MODES_PER_DIRECTION {
            return Err(format!(
                "modes_per_direction = {modes_per_direction} exceeds the \
                 {MAX_MODES_PER_DIRECTION} modes per direction a link supports"
            ));
        }
        let length = flexible.length;
        let density = flexible.mass_per_length;
        let modes = (1..=modes_per_direction)
            .map(|number| ClampedFreeMode::new(number, length))
            .collect::<Result<Vec<_>, _>>()?;
        let n = 2 * modes_per_direction;

        let highest_beta_l = modes.last().map_or(0.0, ClampedFreeMode::beta_l);
        let panels = MIN_PANELS.max((2.0 * highest_beta_l / MAX_PANEL_PHASE).ceil() as usize);
        let rule = GaussLegendre::new(GAUSS_POINTS)?;

        let mut link = Self {
            flexible: flexible.clone(),
            modes,
            mass: 0.0,
            first_moment: Vector3::zeros(),
            reference_products: Matrix3::zeros(),
            modal_first_moment: Matrix3xX::zeros(n),
            shape_products: std::array::from_fn(|_| std::array::from_fn(|_| DMatrix::zeros(n, n))),
            reference_shape_products: std::array::from_fn(|_| {
                std::array::from_fn(|_| RowDVector::zeros(n))
            }),
            modal_mass: DMatrix::zeros(n, n),
            modal_stiffness: DMatrix::zeros(n, n),
        };
        let mut shape = Matrix3xX::zeros(n);
        let mut curvature = DVector::zeros(n);
        for (x, weight) in rule.composite(0.0, length, panels) {
            let element_mass = weight * density;
            let reference = Vector3::new(x, 0.0, 0.0);
            for (j, mode) in link.modes.iter().enumerate() {
                let [value, _, second, _] = mode.derivatives_unchecked(x);
                shape[(1, j)] = value;
                shape[(2, modes_per_direction + j)] = value;
                curvature[j] = second;
                curvature[modes_per_direction + j] = second;
            }
            link.mass += element_mass;
            link.first_moment += element_mass * reference;
            link.reference_products += element_mass * reference * reference.transpose();
            link.modal_first_moment += element_mass * &shape;
            for (k, products) in link.shape_products.iter_mut().enumerate() {
                for (l, product) in products.iter_mut().enumerate() {
                    *product += element_mass * shape.row(k).transpose() * shape.row(l);
                }
            }
            for (k, products) in link.reference_shape_products.iter_mut().enumerate() {
                for (l, product) in products.iter_mut().enumerate() {
                    *product += (element_mass * reference[k]) * shape.row(l);
                }
            }
            // Upper triangle only; the y and z directions bend independently (principal
            // axes), so the y-z block is exactly zero rather than rounding-level.
            for (j, column) in curvature.iter().enumerate() {
                let z_column = j >= modes_per_direction;
                let bending_stiffness = if z_column {
                    flexible.bending_stiffness_z
                } else {
                    flexible.bending_stiffness_y
                };
                for (i, row) in curvature.iter().enumerate().take(j + 1) {
                    if (i >= modes_per_direction) == z_column {
                        link.modal_stiffness[(i, j)] += weight * bending_stiffness * row * column;
                    }
                }
            }
        }
        link.modal_stiffness
            .fill_lower_triangle_with_upper_triangle();
        // Accumulation rounding leaves S̄_kl and S̄_lkᵀ a few ulp apart; averaging makes the
        // exact symmetries exact, so that M_ff and I_θθ are symmetric to the last bit.
        for k in 0..3 {
            for l in k..3 {
                let mean =
                    (&link.shape_products[k][l] + link.shape_products[l][k].transpose()) * 0.5;
                link.shape_products[l][k] = mean.transpose();
                link.shape_products[k][l] = mean;
            }
        }
        link.modal_mass =
            &link.shape_products[0][0] + &link.shape_products[1][1] + &link.shape_products[2][2];
        Ok(link)
    }

    /// The link's description.
    pub fn flexible(&self) -> &Flexible {
        &self.flexible
    }

    /// The modes of one bending direction (the same for y and z).
    pub fn modes(&self) -> &[ClampedFreeMode] {
        &self.modes
    }

    pub fn modes_per_direction(&self) -> usize {
        self.modes.len()
    }

    /// n, the number of modal coordinates (2 × modes per direction).
    pub fn coordinates(&self) -> usize {
        2 * self.modes.len()
    }

    /// The beam's mass `m_b = ∫ρ dx = ρL`, kg.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// The undeformed beam's first moment `s0 = ∫ρ u0 dx = [ρL²/2, 0, 0]`, kg m.
    pub fn first_moment(&self) -> Vector3<f64> {
        self.first_moment
    }

    /// `∫ρ x² dx = ρL³/3`, kg m².
    pub fn second_moment(&self) -> f64 {
        self.reference_products[(0, 0)]
    }

    /// `S̄ = ∫ρ S dx` (3 × n), kg: the first moment per unit modal coordinate.
    pub fn modal_first_moment(&self) -> &Matrix3xX<f64> {
        &self.modal_first_moment
    }

    /// `S̄_kl = ∫ρ S_kᵀ S_l dx` (n × n each, kg), indexed `[k][l]` by Cartesian rows of S
    /// (0 = x, 1 = y, 2 = z); `S̄_lk = S̄_klᵀ`.
    pub fn shape_products(&self) -> &[[DMatrix<f64>; 3]; 3] {
        &self.shape_products
    }

    /// `s̄_kl = ∫ρ u0_k S_l dx` (1 × n each, kg m), indexed `[k][l]`, u0 = [x, 0, 0].
    pub fn reference_shape_products(&self) -> &[[RowDVector<f64>; 3]; 3] {
        &self.reference_shape_products
    }

    /// `M_ff = ∫ρ Sᵀ S dx` (n × n), kg: diagonal up to rounding (the modes are orthogonal),
    /// ρL/4 for every mode with unit tip deflection.
    pub fn modal_mass(&self) -> &DMatrix<f64> {
        &self.modal_mass
    }

    /// `K_ff = ∫EI φ''ᵀ φ'' dx` (n × n), N/m, the paper's `S_ff` of (10): y modes with
    /// `bending_stiffness_y`, z modes with `bending_stiffness_z`, no y-z coupling.
    pub fn modal_stiffness(&self) -> &DMatrix<f64> {
        &self.modal_stiffness
    }

    /// The natural frequency of each modal coordinate, `sqrt(K_jj / M_jj)`, rad/s (the
    /// clamped beam without anything attached).
    pub fn natural_frequencies(&self) -> DVector<f64> {
        DVector::from_fn(self.coordinates(), |j, _| {
            (self.modal_stiffness[(j, j)] / self.modal_mass[(j, j)]).sqrt()
        })
    }

    /// The modal damping matrix that gives every mode the damping ratio `zeta`:
    /// `D_ff = diag(2 ζ ω_j M_jj)`, N s/m. The clamped-free modes are M- and K-orthogonal,
    /// so this is the classical modal damping `2ζ M^½ (M^-½ K M^-½)^½ M^½`.
    pub fn modal_damping(&self, zeta: f64) -> Result<DMatrix<f64>, String> {
        if !(zeta.is_finite() && zeta >= 0.0) {
            return Err(format!(
                "modal damping ratio zeta = {zeta} must be zero or positive"
            ));
        }
        let n = self.coordinates();
        Ok(DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                2.0 * zeta * (self.modal_stiffness[(j, j)] * self.modal_mass[(j, j)]).sqrt()
            } else {
                0.0
            }
        }))
    }

    /// Writes `S(x)` and `Θ(x)` (3 × n each) into `shape` and `slope` without allocating.
    pub fn shape_and_slope_into(
        &self,
        x: f64,
        shape: &mut Matrix3xX<f64>,
        slope: &mut Matrix3xX<f64>,
    ) -> Result<(), String> {
        let x = on_beam(x, self.flexible.length)?;
        let n = self.coordinates();
        for (name, matrix) in [("shape", &*shape), ("slope", &*slope)] {
            if matrix.ncols() != n {
                return Err(format!(
                    "{name} has {} columns; the link has {n} modal coordinates",
                    matrix.ncols()
                ));
            }
        }
        shape.fill(0.0);
        slope.fill(0.0);
        let m = self.modes.len();
        for (j, mode) in self.modes.iter().enumerate() {
            let [value, derivative, _, _] = mode.derivatives_unchecked(x);
            shape[(1, j)] = value;
            shape[(2, m + j)] = value;
            // Right-hand rule: a slope dv/dx turns x toward y (about +z), a slope dw/dx
            // turns x toward z (about −y).
            slope[(2, j)] = derivative;
            slope[(1, m + j)] = -derivative;
        }
        Ok(())
    }

    /// `S(x)` (3 × n), m per m of modal coordinate.
    pub fn shape(&self, x: f64) -> Result<Matrix3xX<f64>, String> {
        Ok(self.attachment(x)?.shape)
    }

    /// `Θ(x)` (3 × n), rad per m of modal coordinate.
    pub fn slope(&self, x: f64) -> Result<Matrix3xX<f64>, String> {
        Ok(self.attachment(x)?.slope)
    }

    /// `S(x)` and `Θ(x)` at a fixed point of the link (a child joint, the tip), for reuse.
    pub fn attachment(&self, x: f64) -> Result<Attachment, String> {
        let n = self.coordinates();
        let mut attachment = Attachment {
            x: on_beam(x, self.flexible.length)?,
            shape: Matrix3xX::zeros(n),
            slope: Matrix3xX::zeros(n),
        };
        self.shape_and_slope_into(x, &mut attachment.shape, &mut attachment.slope)?;
        Ok(attachment)
    }
}

fn check_length(name: &str, values: &[f64], expected: usize) -> Result<(), String> {
    if values.len() != expected {
        return Err(format!(
            "{name} has {} entries; the link has {expected} modal coordinates",
            values.len()
        ));
    }
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(format!("{name} contains {bad}; it must be finite"));
    }
    Ok(())
}
