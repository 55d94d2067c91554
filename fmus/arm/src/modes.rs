//! Assumed modes of the flexible links (clamped-free Euler-Bernoulli beams).
//!
//! A flexible link (see [`crate::Flexible`]) is a uniform beam whose neutral axis runs along
//! the body x-axis from the joint (x = 0, clamped) to x = `length` (free). Its deformation
//! is the assumed-mode expansion of the paper's (2): `u_f(x) = S(x) q_f`, so that a point of
//! the beam sits at `u(x) = u0(x) + S(x) q_f` in the body frame with `u0 = [x, 0, 0]`, the
//! paper's (1), (3).
//!
//! # Conventions
//!
//! * **Mode shapes** are the clamped-free beam's eigenfunctions
//!   `φ_n(x) = cosh βx − cos βx − σ_n (sinh βx − sin βx)` ([`ClampedFreeMode`]), scaled so
//!   that `φ_n(L) = 1`: a modal coordinate is that mode's tip deflection in metres.
//! * **Modal coordinates**: with `m` modes per direction, `q_f` has `n = 2m` entries
//!   `[y-mode 1, ..., y-mode m, z-mode 1, ..., z-mode m]`, each that mode's tip deflection
//!   in metres.
//! * **Shape matrix** `S(x)` (3 × n): row 0 (axial) is zero, row 1 holds `φ_j(x)` in the
//!   y columns, row 2 holds `φ_j(x)` in the z columns.
//! * **Slope matrix** `Θ(x)` (3 × n, rad per m of modal coordinate): the small rotation of
//!   the cross-section at x is `θ(x) = Θ(x) q_f`, a rotation vector in body axes. A
//!   y-deflection v turns the cross-section about +z by `dv/dx` (row 2, y columns:
//!   `+φ_j'`); a z-deflection w turns it about +y by `−dw/dx` (row 1, z columns: `−φ_j'`);
//!   there is no torsion (row 0 zero).
//!
//! # Mass matrix and inertial forces
//!
//! With the body's angular velocity `ω` in body axes as the rotational velocity and `A` the
//! body-to-inertial rotation, the kinetic energy (5), (6) of the beam is
//! `½ [Ṙ; ω; q̇_f]ᵀ M [Ṙ; ω; q̇_f]` with the blocks of (7), (8):
//!
//! ```text
//! M_RR = m_b I         M_Rθ = −A s̃_t(q_f)           M_Rf = A S̄
//!                      M_θθ = I_θθ(q_f)             M_θf = ∫ρ ũ S dx   (3 × n)
//!                                                   M_ff = ∫ρ Sᵀ S dx
//! ```
//!
//! where `s_t = s0 + S̄ q_f` is the deformed first moment and `I_θθ = ∫ρ ũᵀũ dx` the inertia
//! about the body origin. All of them follow from the constant shape integrals
//! `S̄_kl = ∫ρ S_kᵀ S_l dx` and `s̄_kl = ∫ρ u0_k S_l dx` (Shabana, *Dynamics of Multibody
//! Systems*, ch. 5), computed once in [`LinkModes::new`]. The velocity-product terms of
//! (18), (19) are [`LinkModes::quadratic_velocity`]; the strain energy of (9), (10) gives
//! the modal stiffness `K_ff` (the paper's `S_ff`).

use crate::Flexible;
use nalgebra::{DMatrix, DVector, DVectorView, Matrix3, Matrix3xX, RowDVector, Vector3};
use std::f64::consts::PI;

/// Most modes per bending direction a link accepts. Euler-Bernoulli theory stops describing a
/// real boom well before this (shear and rotary inertia matter once a half-wave nears a few
/// section depths); the cap keeps every accepted mode inside the range the tests check.
pub const MAX_MODES_PER_DIRECTION: usize = 20;

/// Gauss-Legendre points per panel of the composite rule for the modal integrals.
const GAUSS_POINTS: usize = 16;

/// Fewest panels of the composite rule.
const MIN_PANELS: usize = 8;

/// Largest phase (rad) the fastest integrand (a product of two highest-mode terms, phase
/// 2βx) may run through within one panel. A 16-point rule is exact to degree 31, and the
/// Taylor series of such an oscillation over 8 rad has converged to rounding well before
/// that; the tests find the modal masses exact to 1e-14 up to the 20th mode.
const MAX_PANEL_PHASE: f64 = 8.0;

/// A position past the free end by this fraction of the length still counts as the end, so
/// that a child placed at `length` by a rounded number is accepted.
const END_TOLERANCE: f64 = 1e-12;

/// The dimensionless eigenvalue βL of the `n`-th clamped-free beam mode (`n` = 1, 2, ...),
/// the n-th positive root of the frequency equation `cos βL cosh βL = −1`: 1.8751040687,
/// 4.6940911330, 7.8547574382, 10.9955407349, ..., tending to (2n − 1)π/2.
///
/// The mode's natural frequency is `ω_n = (βL)² sqrt(EI / (ρ L⁴))`.
pub fn beta_l(n: usize) -> Result<f64, String> {
    if n == 0 {
        return Err("beta_l: mode number n = 0; modes are numbered from 1".into());
    }
    // Divided by cosh z the frequency equation becomes cos z + sech z = 0: the same roots,
    // finite for every z (cosh itself overflows past z ≈ 710).
    let frequency_equation = |z: f64| z.cos() + 1.0 / z.cosh();
    // sech z < 0.09 beyond π, so the n-th root is the only sign change of the equation in
    // ((n − 1)π, nπ), close to the zero of cos at (2n − 1)π/2; bisection cannot miss it.
    let (mut lo, mut hi) = ((n - 1) as f64 * PI, n as f64 * PI);
    let lo_positive = frequency_equation(lo) > 0.0;
    loop {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let value = frequency_equation(mid);
        if value == 0.0 {
            return Ok(mid);
        }
        if (value > 0.0) == lo_positive {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(
        if frequency_equation(lo).abs() <= frequency_equation(hi).abs() {
            lo
        } else {
            hi
        },
    )
}

/// One clamped-free Euler-Bernoulli beam mode, scaled to unit tip deflection: the assumed
/// mode φ_n of the paper's (2),
///
/// `φ_n(x) = c_n [cosh βx − cos βx − σ_n (sinh βx − sin βx)]`,
/// `σ_n = (cosh βL + cos βL) / (sinh βL + sin βL)`, with `c_n` chosen so that `φ_n(L) = 1`.
///
/// It satisfies φ(0) = φ'(0) = 0 (clamped) and φ''(L) = φ'''(L) = 0 (free). The shape is
/// evaluated as `c_n [g e^{−β(L−x)} + h e^{−βx} − cos βx + σ sin βx]` with
/// `g = (1 − σ) e^{βL} / 2` and `h = (1 + σ) / 2`: the textbook form subtracts two numbers
/// of size e^{βx} to leave one of size 1, losing log10 e^{βL} digits (7 of 16 by βL ≈ 16,
/// all of them by βL ≈ 37).
#[derive(Clone, Debug, PartialEq)]
pub struct ClampedFreeMode {
    number: usize,
    length: f64,
    beta_l: f64,
    /// β, 1/m.
    beta: f64,
    sigma: f64,
    /// `(1 − σ) e^{βL} / 2`, computed without forming 1 − σ (which is e^{−βL}-small).
    growing: f64,
    /// `(1 + σ) / 2`.
    decaying: f64,
    /// `c_n`, the inverse of the textbook shape's tip deflection (which is ±2).
    tip_scale: f64,
}

impl ClampedFreeMode {
    /// The `number`-th mode (from 1) of a beam of `length` metres.
    pub fn new(number: usize, length: f64) -> Result<Self, String> {
        if !(length.is_finite() && length > 0.0) {
            return Err(format!("length = {length} m must be positive and finite"));
        }
        let beta_l = beta_l(number)?;
        // σ and (1 − σ) e^{βL}/2 with numerator and denominator divided by e^{βL}/2, so
        // that nothing overflows or cancels for large βL.
        let decay = (-beta_l).exp();
        let (sin, cos) = beta_l.sin_cos();
        let denominator = 1.0 - decay * decay + 2.0 * decay * sin;
        let sigma = (1.0 + decay * decay + 2.0 * decay * cos) / denominator;
        let mut mode = Self {
            number,
            length,
            beta_l,
            beta: beta_l / length,
            sigma,
            growing: (sin - cos - decay) / denominator,
            decaying: 0.5 * (1.0 + sigma),
            tip_scale: 1.0,
        };
        mode.tip_scale = 1.0 / mode.textbook(beta_l)[0];
        Ok(mode)
    }

    /// The mode number n (from 1).
    pub fn number(&self) -> usize {
        self.number
    }

    /// The beam length L, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The dimensionless eigenvalue βL (see [`beta_l`]).
    pub fn beta_l(&self) -> f64 {
        self.beta_l
    }

    /// The wavenumber β = βL / L, 1/m.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// σ_n = (cosh βL + cos βL) / (sinh βL + sin βL).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// `[φ(x), φ'(x), φ''(x), φ'''(x)]` at `x` in [0, L]: the deflection (m per m of tip
    /// deflection) and its derivatives along x (1/m, 1/m², 1/m³).
    pub fn derivatives(&self, x: f64) -> Result<[f64; 4], String> {
        Ok(self.derivatives_unchecked(on_beam(x, self.length)?))
    }

    fn derivatives_unchecked(&self, x: f64) -> [f64; 4] {
        let [value, slope, curvature, shear] = self.textbook(self.beta * x);
        let scale = self.tip_scale;
        [
            scale * value,
            scale * self.beta * slope,
            scale * self.beta.powi(2) * curvature,
            scale * self.beta.powi(3) * shear,
        ]
    }

    /// The textbook (unscaled) shape and its derivatives with respect to ξ = βx.
    fn textbook(&self, xi: f64) -> [f64; 4] {
        let growing = self.growing * (xi - self.beta_l).exp();
        let decaying = self.decaying * (-xi).exp();
        let (sin, cos) = xi.sin_cos();
        let sigma = self.sigma;
        [
            growing + decaying - cos + sigma * sin,
            growing - decaying + sin + sigma * cos,
            growing + decaying + cos - sigma * sin,
            growing - decaying - sin - sigma * cos,
        ]
    }
}

/// `x` if it lies on a beam of `length` (a point past the free end by rounding is the end).
fn on_beam(x: f64, length: f64) -> Result<f64, String> {
    if x.is_finite() && (0.0..=length * (1.0 + END_TOLERANCE)).contains(&x) {
        Ok(x.min(length))
    } else {
        Err(format!(
            "x = {x} m lies outside the flexible link (0..{length} m)"
        ))
    }
}

/// A Gauss-Legendre rule on [−1, 1]: `points` nodes that integrate polynomials of degree up to
/// `2 points − 1` exactly. Nodes are the roots of the Legendre polynomial P_points, found by
/// Newton's method from the estimate `cos(π (i + 3/4) / (points + 1/2))`; the weights are
/// `2 / ((1 − z²) P'(z)²)`.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussLegendre {
    nodes: Vec<f64>,
    weights: Vec<f64>,
}

impl GaussLegendre {
    /// Most points a rule accepts (tested up to this); no integral here needs more.
    pub const MAX_POINTS: usize = 512;

    pub fn new(points: usize) -> Result<Self, String> {
        if !(1..=Self::MAX_POINTS).contains(&points) {
            return Err(format!(
                "points = {points}: a Gauss-Legendre rule takes 1..={} points",
                Self::MAX_POINTS
            ));
        }
        let order = points as f64;
        // The non-negative roots, largest first; the others are their mirror images.
        let roots: Vec<(f64, f64)> = (0..points.div_ceil(2))
            .map(|i| {
                let mut z = (PI * (i as f64 + 0.75) / (order + 0.5)).cos();
                for _ in 0..100 {
                    let (value, derivative) = legendre(points, z);
                    let step = value / derivative;
                    z -= step;
                    if step.abs() <= 1e-15 {
                        break;
                    }
                }
                let (_, derivative) = legendre(points, z);
                (z, 2.0 / ((1.0 - z * z) * derivative * derivative))
            })
            .collect();
        // With an odd count the last root is the middle node 0, which has no mirror image.
        let mirrored = &roots[..points / 2];
        let ascending: Vec<(f64, f64)> = roots
            .iter()
            .map(|&(z, w)| (-z, w))
            .chain(mirrored.iter().rev().copied())
            .collect();
        Ok(Self {
            nodes: ascending.iter().map(|&(z, _)| z).collect(),
            weights: ascending.iter().map(|&(_, w)| w).collect(),
        })
    }

    /// Nodes on [−1, 1], ascending.
    pub fn nodes(&self) -> &[f64] {
        &self.nodes
    }

    /// Weights of [`Self::nodes`]; they sum to 2.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// `∫_a^b f(x) dx` by this rule on each of `panels` equal panels.
    pub fn integrate(
        &self,
        a: f64,
        b: f64,
        panels: usize,
        mut integrand: impl FnMut(f64) -> f64,
    ) -> Result<f64, String> {
        if !(a.is_finite() && b.is_finite()) {
            return Err(format!(
                "integration bounds a = {a}, b = {b} must be finite"
            ));
        }
        if panels == 0 {
            return Err("panels = 0: the composite rule needs at least one panel".into());
        }
        Ok(self
            .composite(a, b, panels)
            .map(|(x, w)| w * integrand(x))
            .sum())
    }

    /// The nodes and weights of the composite rule on [a, b] with `panels` equal panels.
    fn composite(&self, a: f64, b: f64, panels: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let half_width = 0.5 * (b - a) / panels as f64;
        (0..panels).flat_map(move |panel| {
            let centre = a + (2 * panel + 1) as f64 * half_width;
            self.nodes
                .iter()
                .zip(&self.weights)
                .map(move |(&z, &w)| (centre + half_width * z, half_width * w))
        })
    }
}

/// `(P_n(z), P_n'(z))` by the three-term recurrence, for |z| < 1.
fn legendre(n: usize, z: f64) -> (f64, f64) {
    let (mut current, mut previous) = (1.0, 0.0);
    for j in 1..=n {
        let j = j as f64;
        let next = ((2.0 * j - 1.0) * z * current - (j - 1.0) * previous) / j;
        previous = current;
        current = next;
    }
    let derivative = n as f64 * (z * current - previous) / (z * z - 1.0);
    (current, derivative)
}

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

/// The velocity-product (Coriolis and centrifugal) generalized forces of one flexible body,
/// the paper's (18), (19) moved to the right-hand side: with body-axis angular velocity ω the
/// equations read `M [R̈; ω̇; q̈_f] = Q_applied + Q_v − [0; 0; K_ff q_f + D_ff q̇_f]`.
#[derive(Clone, Debug, PartialEq)]
pub struct QuadraticVelocity {
    /// `−(ω̃ω̃ s_t + 2 ω̃ S̄ q̇_f)`, N, in body axes (the translational equation in inertial
    /// axes takes `A` times this).
    pub force: Vector3<f64>,
    /// `−(ω̃ I_θθ ω + İ_θθ ω + ω̃ M_θf q̇_f)`, N m, body axes, about the body origin.
    pub torque: Vector3<f64>,
    /// `−∫ρ Sᵀ (ω̃ω̃ u + 2 ω̃ S q̇_f) dx` (n), N per m of modal coordinate.
    pub elastic: DVector<f64>,
}

/// The assumed-mode model of one flexible link: mode shapes in both transverse directions
/// and the modal integrals of the floating-frame-of-reference formulation (module docs).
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

    /// The deformed first moment `s_t = ∫ρ u dx = s0 + S̄ q_f` in body axes, kg m.
    pub fn deformed_first_moment(&self, q_f: &[f64]) -> Result<Vector3<f64>, String> {
        let q_f = self.coordinates_view("q_f", q_f)?;
        Ok(self.first_moment + &self.modal_first_moment * q_f)
    }

    /// `M_θθ = I_θθ(q_f) = ∫ρ ũᵀũ dx`, the deformed beam's inertia about the body origin in
    /// body axes, kg m², from the shape integrals: with `J = ∫ρ u uᵀ dx`,
    /// `J_kl = ∫ρ u0_k u0_l + s̄_kl q + s̄_lk q + qᵀ S̄_kl q` and `I_θθ = tr(J) I − J`.
    pub fn inertia(&self, q_f: &[f64]) -> Result<Matrix3<f64>, String> {
        check_length("q_f", q_f, self.coordinates())?;
        let products = self.reference_products
            + Matrix3::from_fn(|k, l| {
                row_dot(&self.reference_shape_products[k][l], q_f)
                    + row_dot(&self.reference_shape_products[l][k], q_f)
                    + bilinear(&self.shape_products[k][l], q_f, q_f)
            });
        Ok(products_to_inertia(&products))
    }

    /// `dI_θθ/dt` for modal velocities `q̇_f`, kg m²/s.
    pub fn inertia_rate(&self, q_f: &[f64], qdot_f: &[f64]) -> Result<Matrix3<f64>, String> {
        let rates = self.velocity_products(q_f, qdot_f)?;
        Ok(products_to_inertia(&(rates + rates.transpose())))
    }

    /// `M_θf(q_f) = ∫ρ ũ S dx` (3 × n), kg m, written into `coupling`: the coupling of the
    /// body's rotation with its deformation in (7). Row r is the r-th component of
    /// `∫ρ u × S_j dx` for each column j.
    pub fn rotation_coupling_into(
        &self,
        q_f: &[f64],
        coupling: &mut Matrix3xX<f64>,
    ) -> Result<(), String> {
        let n = self.coordinates();
        check_length("q_f", q_f, n)?;
        if coupling.ncols() != n {
            return Err(format!(
                "coupling has {} columns; the link has {n} modal coordinates",
                coupling.ncols()
            ));
        }
        // ∫ρ u_k S_l,j dx = s̄_kl,j + (qᵀ S̄_kl)_j: the moment of mode column j's shape row l
        // about the deformed beam's coordinate k.
        let moment = |k: usize, l: usize, j: usize| {
            self.reference_shape_products[k][l][j]
                + self.shape_products[k][l]
                    .column(j)
                    .iter()
                    .zip(q_f)
                    .map(|(s, q)| s * q)
                    .sum::<f64>()
        };
        for j in 0..n {
            coupling[(0, j)] = moment(1, 2, j) - moment(2, 1, j);
            coupling[(1, j)] = moment(2, 0, j) - moment(0, 2, j);
            coupling[(2, j)] = moment(0, 1, j) - moment(1, 0, j);
        }
        Ok(())
    }

    /// `M_θf(q_f)` (see [`Self::rotation_coupling_into`]).
    pub fn rotation_coupling(&self, q_f: &[f64]) -> Result<Matrix3xX<f64>, String> {
        let mut coupling = Matrix3xX::zeros(self.coordinates());
        self.rotation_coupling_into(q_f, &mut coupling)?;
        Ok(coupling)
    }

    /// A zeroed [`QuadraticVelocity`] sized for this link, to reuse across evaluations.
    pub fn quadratic_velocity_buffer(&self) -> QuadraticVelocity {
        QuadraticVelocity {
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
            elastic: DVector::zeros(self.coordinates()),
        }
    }

    /// The velocity-product forces `Q_v` of the body at modal state (`q_f`, `q̇_f`) turning at
    /// `omega` (rad/s, body axes), written into `out` without allocating: the term
    /// `C(q, q̇) q̇` of (18), (19), on the right-hand side (so with the opposite sign). With the
    /// quasi-velocity ω it is not found by differentiating M but by integrating each point's
    /// Coriolis and centrifugal acceleration `ω̃ω̃ u + 2 ω̃ S q̇_f` over the beam; with the
    /// mass-matrix blocks of the module docs it makes the body's equations complete.
    pub fn quadratic_velocity(
        &self,
        q_f: &[f64],
        qdot_f: &[f64],
        omega: &Vector3<f64>,
        out: &mut QuadraticVelocity,
    ) -> Result<(), String> {
        let n = self.coordinates();
        check_length("q_f", q_f, n)?;
        check_length("qdot_f", qdot_f, n)?;
        if out.elastic.len() != n {
            return Err(format!(
                "out.elastic has {} entries; the link has {n} modal coordinates",
                out.elastic.len()
            ));
        }
        if !omega.iter().all(|w| w.is_finite()) {
            return Err(format!("omega = {omega:?} must be finite"));
        }
        let spin = omega.cross_matrix();
        let centripetal = spin * spin;
        let first_moment = self.deformed_first_moment(q_f)?;
        let first_moment_rate = &self.modal_first_moment * DVectorView::from_slice(qdot_f, n);
        out.force = -(centripetal * first_moment + 2.0 * spin * first_moment_rate);

        let rates = self.velocity_products(q_f, qdot_f)?;
        let inertia_rate = products_to_inertia(&(rates + rates.transpose()));
        // M_θf q̇ = ∫ρ u × u̇ dx, the antisymmetric part of ∫ρ u u̇ᵀ dx.
        let deformation_momentum = Vector3::new(
            rates[(1, 2)] - rates[(2, 1)],
            rates[(2, 0)] - rates[(0, 2)],
            rates[(0, 1)] - rates[(1, 0)],
        );
        let inertia = self.inertia(q_f)?;
        out.torque =
            -(spin * (inertia * omega) + inertia_rate * omega + spin * deformation_momentum);

        // −Σ_kl [ (ω̃ω̃)_kl ∫ρ S_kᵀ u_l + 2 ω̃_kl ∫ρ S_kᵀ S_l q̇ ], with
        // ∫ρ S_kᵀ u_l = s̄_lkᵀ + S̄_kl q.
        for (j, elastic) in out.elastic.iter_mut().enumerate() {
            let mut sum = 0.0;
            for (k, (products, centripetal_row)) in self
                .shape_products
                .iter()
                .zip(centripetal.row_iter())
                .enumerate()
            {
                for (l, product) in products.iter().enumerate() {
                    let row = product.row(j);
                    let displacement = self.reference_shape_products[l][k][j]
                        + row.iter().zip(q_f).map(|(s, q)| s * q).sum::<f64>();
                    let velocity = row.iter().zip(qdot_f).map(|(s, v)| s * v).sum::<f64>();
                    sum += centripetal_row[l] * displacement + 2.0 * spin[(k, l)] * velocity;
                }
            }
            *elastic = -sum;
        }
        Ok(())
    }

    /// `q_f` as a column, checked against the number of modal coordinates.
    fn coordinates_view<'a>(
        &self,
        name: &str,
        values: &'a [f64],
    ) -> Result<DVectorView<'a, f64>, String> {
        check_length(name, values, self.coordinates())?;
        Ok(DVectorView::from_slice(values, values.len()))
    }

    /// `a_kl = ∫ρ u_k u̇_l dx = s̄_kl q̇ + qᵀ S̄_kl q̇`, whose symmetric part is `dJ/dt / 2`.
    fn velocity_products(&self, q_f: &[f64], qdot_f: &[f64]) -> Result<Matrix3<f64>, String> {
        let n = self.coordinates();
        check_length("q_f", q_f, n)?;
        check_length("qdot_f", qdot_f, n)?;
        Ok(Matrix3::from_fn(|k, l| {
            row_dot(&self.reference_shape_products[k][l], qdot_f)
                + bilinear(&self.shape_products[k][l], q_f, qdot_f)
        }))
    }
}

/// `∫ρ ũᵀũ dx = tr(J) I − J` for `J = ∫ρ u uᵀ dx` (and the same for their rates).
fn products_to_inertia(products: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::identity() * products.trace() - products
}

fn row_dot(row: &RowDVector<f64>, x: &[f64]) -> f64 {
    row.iter().zip(x).map(|(a, b)| a * b).sum()
}

/// `xᵀ A y` without forming `A y`.
fn bilinear(a: &DMatrix<f64>, x: &[f64], y: &[f64]) -> f64 {
    a.column_iter()
        .zip(y)
        .map(|(column, y_j)| y_j * column.iter().zip(x).map(|(a, x)| a * x).sum::<f64>())
        .sum()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ArmDescription;
    use std::path::Path;

    /// βL of the first five clamped-free modes (Blevins, "Formulas for Natural Frequency and
    /// Mode Shape", table 8-1, gives 1.87510407, 4.69409113, ...; the further digits are
    /// mpmath's root of cos z cosh z + 1 at 40 digits, rounded to f64).
    const TEXTBOOK_BETA_L: [f64; 5] = [
        1.875_104_068_711_961,
        4.694_091_132_974_175,
        7.854_757_438_237_613,
        10.995_540_734_875_467,
        14.137_168_391_046_47,
    ];

    /// σ_n of the first five modes (Blevins, table 8-1; mpmath agrees to all nine digits).
    const TEXTBOOK_SIGMA: [f64; 5] = [
        0.734_095_514,
        1.018_467_319,
        0.999_224_497,
        1.000_033_553,
        0.999_998_550,
    ];

    fn boom() -> Flexible {
        // Different EI about the two axes, so that a y/z mix-up shows.
        Flexible {
            length: 0.6,
            mass_per_length: 0.3,
            bending_stiffness_y: 530.0,
            bending_stiffness_z: 320.0,
        }
    }

    /// The textbook shape cosh − cos − σ(sinh − sin) and its x-derivatives, straight from the
    /// formula (fine for the low modes, where nothing cancels badly).
    fn textbook_shape(number: usize, length: f64, x: f64) -> [f64; 4] {
        let a = TEXTBOOK_BETA_L[number - 1];
        let beta = a / length;
        let sigma = (a.cosh() + a.cos()) / (a.sinh() + a.sin());
        let z = beta * x;
        [
            z.cosh() - z.cos() - sigma * (z.sinh() - z.sin()),
            beta * (z.sinh() + z.sin() - sigma * (z.cosh() - z.cos())),
            beta.powi(2) * (z.cosh() + z.cos() - sigma * (z.sinh() + z.sin())),
            beta.powi(3) * (z.sinh() - z.sin() - sigma * (z.cosh() + z.cos())),
        ]
    }

    /// The textbook shape's tip deflection, 2 (−1)^(n+1) (an identity of the frequency
    /// equation; checked to 40 digits with mpmath).
    fn textbook_tip(number: usize) -> f64 {
        if number % 2 == 1 {
            2.0
        } else {
            -2.0
        }
    }

    /// The textbook shape scaled to unit tip deflection.
    fn unit_tip_shape(number: usize, length: f64, x: f64) -> [f64; 4] {
        textbook_shape(number, length, x).map(|d| d / textbook_tip(number))
    }

    /// Composite Simpson on [0, length] with `intervals` (even) intervals: an integrator
    /// that shares nothing with the Gauss rule.
    fn simpson_weights(length: f64, intervals: usize) -> impl Iterator<Item = (f64, f64)> {
        let h = length / intervals as f64;
        (0..=intervals).map(move |i| {
            let factor = if i == 0 || i == intervals {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            (i as f64 * h, factor * h / 3.0)
        })
    }

    fn relative_error(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn gauss_legendre_rule_is_the_textbook_rule() {
        let two = GaussLegendre::new(2).unwrap();
        let third = 1.0 / 3f64.sqrt();
        assert!((two.nodes()[0] + third).abs() < 1e-15 && (two.nodes()[1] - third).abs() < 1e-15);
        assert!(two.weights().iter().all(|w| (w - 1.0).abs() < 1e-15));
        let three = GaussLegendre::new(3).unwrap();
        let outer = (3.0f64 / 5.0).sqrt();
        for (node, expected) in three.nodes().iter().zip([-outer, 0.0, outer]) {
            assert!((node - expected).abs() < 1e-15, "{node} vs {expected}");
        }
        for (weight, expected) in three
            .weights()
            .iter()
            .zip([5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])
        {
            assert!((weight - expected).abs() < 1e-15, "{weight} vs {expected}");
        }
        for points in [1, 4, 7, 16, 64, GaussLegendre::MAX_POINTS] {
            let rule = GaussLegendre::new(points).unwrap();
            assert!((rule.weights().iter().sum::<f64>() - 2.0).abs() < 1e-14);
            assert!(
                rule.nodes().windows(2).all(|w| w[0] < w[1]),
                "{points} not ascending"
            );
        }
    }

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let rule = GaussLegendre::new(GAUSS_POINTS).unwrap();
        let (a, b) = (0.0f64, 0.6f64);
        for degree in 0..2 * GAUSS_POINTS as i32 {
            let exact = (b.powi(degree + 1) - a.powi(degree + 1)) / f64::from(degree + 1);
            for panels in [1, 3, 8] {
                let integral = rule.integrate(a, b, panels, |x| x.powi(degree)).unwrap();
                assert!(
                    relative_error(integral, exact) < 1e-13,
                    "x^{degree} on {panels} panels: {integral} vs {exact}"
                );
            }
        }
        // Past degree 2N − 1 the rule is no longer exact: x⁶ with three points.
        let three = GaussLegendre::new(3).unwrap();
        let integral = three.integrate(-1.0, 1.0, 1, |x| x.powi(6)).unwrap();
        assert!((integral - 0.24).abs() < 1e-15, "{integral}");
        assert!(GaussLegendre::new(0).unwrap_err().contains("points"));
        assert!(rule
            .integrate(0.0, 1.0, 0, |x| x)
            .unwrap_err()
            .contains("panels"));
        assert!(rule
            .integrate(0.0, f64::NAN, 1, |x| x)
            .unwrap_err()
            .contains("b = NaN"));
    }

    #[test]
    fn beta_l_matches_the_textbook_roots() {
        for (n, expected) in TEXTBOOK_BETA_L.iter().enumerate() {
            let root = beta_l(n + 1).unwrap();
            assert!(
                (root - expected).abs() < 1e-9,
                "mode {}: {root} vs {expected}",
                n + 1
            );
            let residual = root.cos() * root.cosh() + 1.0;
            assert!(
                residual.abs() < 1e-14 * root.cosh(),
                "mode {}: residual {residual}",
                n + 1
            );
        }
        // Higher roots approach (2n − 1)π/2 from alternating sides, at a distance ≈ 2e^{−βL}.
        for n in [6, 10, 20, 200, 1000] {
            let root = beta_l(n).unwrap();
            let asymptote = (2 * n - 1) as f64 * PI / 2.0;
            let expected_gap = 2.0 * (-asymptote).exp();
            assert!(
                (root - asymptote).abs() <= expected_gap * 1.01 + 4.0 * f64::EPSILON * root,
                "mode {n}: {root} vs {asymptote}"
            );
        }
        assert!(beta_l(0).unwrap_err().contains("n = 0"));
    }

    #[test]
    fn sigma_matches_the_textbook_values() {
        for (n, expected) in TEXTBOOK_SIGMA.iter().enumerate() {
            let mode = ClampedFreeMode::new(n + 1, 1.0).unwrap();
            assert!(
                (mode.sigma() - expected).abs() < 2e-9,
                "mode {}: {}",
                n + 1,
                mode.sigma()
            );
        }
    }

    #[test]
    fn stable_form_agrees_with_the_textbook_formula() {
        let length = 0.6;
        for number in 1..=4 {
            let mode = ClampedFreeMode::new(number, length).unwrap();
            for i in 0..=24 {
                let x = length * f64::from(i) / 24.0;
                let stable = mode.derivatives(x).unwrap();
                let textbook = unit_tip_shape(number, length, x);
                // The textbook form itself loses digits like ε e^{βL}.
                let textbook_rounding = 1e-15 * mode.beta_l().exp();
                for (k, (s, t)) in stable.iter().zip(textbook).enumerate() {
                    let scale = mode.beta().powi(k as i32);
                    assert!(
                        (s - t).abs() < textbook_rounding * scale,
                        "mode {number}, derivative {k} at x = {x}: {s} vs {t}"
                    );
                }
            }
        }
    }

    #[test]
    fn modes_meet_the_clamped_and_free_boundary_conditions() {
        let length = 0.6;
        for number in 1..=MAX_MODES_PER_DIRECTION {
            let mode = ClampedFreeMode::new(number, length).unwrap();
            let beta = mode.beta();
            let [root_value, root_slope, ..] = mode.derivatives(0.0).unwrap();
            let [tip_value, _, tip_curvature, tip_shear] = mode.derivatives(length).unwrap();
            // Low modes to the brief's 1e-8; all modes far tighter in the stable form.
            let tolerance = if number <= 4 { 1e-12 } else { 1e-10 };
            assert!(
                root_value.abs() < tolerance,
                "mode {number}: φ(0) = {root_value}"
            );
            assert!(
                root_slope.abs() < tolerance * beta,
                "mode {number}: φ'(0) = {root_slope}"
            );
            assert!(
                (tip_value - 1.0).abs() < 1e-14,
                "mode {number}: φ(L) = {tip_value}"
            );
            assert!(
                tip_curvature.abs() < tolerance * beta.powi(2),
                "mode {number}: φ''(L) = {tip_curvature}"
            );
            assert!(
                tip_shear.abs() < tolerance * beta.powi(3),
                "mode {number}: φ'''(L) = {tip_shear}"
            );
            // Bounded along the beam: no e^{βx} growth leaking out of the stable form.
            let largest = (0..=400)
                .map(|i| mode.derivatives(length * f64::from(i) / 400.0).unwrap()[0].abs())
                .fold(0.0, f64::max);
            assert!(largest < 1.5, "mode {number}: max |φ| = {largest}");
        }
        let mode = ClampedFreeMode::new(1, length).unwrap();
        assert!(mode.derivatives(-0.1).unwrap_err().contains("x = -0.1"));
        assert!(mode.derivatives(0.7).unwrap_err().contains("x = 0.7"));
        assert!(mode.derivatives(length * (1.0 + 1e-14)).is_ok());
        assert!(ClampedFreeMode::new(1, 0.0).unwrap_err().contains("length"));
    }

    #[test]
    fn natural_frequencies_are_the_beam_theory_frequencies() {
        let flexible = boom();
        let link = LinkModes::new(&flexible, MAX_MODES_PER_DIRECTION).unwrap();
        let (length, density) = (flexible.length, flexible.mass_per_length);
        let m = link.modes_per_direction();
        let frequencies = link.natural_frequencies();
        for (j, mode) in link.modes().iter().enumerate() {
            let a = mode.beta_l();
            for (column, stiffness) in [
                (j, flexible.bending_stiffness_y),
                (m + j, flexible.bending_stiffness_z),
            ] {
                let expected = a * a * (stiffness / (density * length.powi(4))).sqrt();
                assert!(
                    relative_error(frequencies[column], expected) < 1e-10,
                    "column {column}: {} vs {expected}",
                    frequencies[column]
                );
                // Unit tip deflection: ∫φ² = L/4 and ∫φ''² = β⁴ L/4 (the textbook shape's
                // integrals are L and β⁴L, its tip ±2).
                let mass = link.modal_mass()[(column, column)];
                assert!(
                    relative_error(mass, density * length / 4.0) < 1e-13,
                    "M {column}"
                );
                let modal_stiffness = link.modal_stiffness()[(column, column)];
                let expected_stiffness = stiffness * a.powi(4) / (4.0 * length.powi(3));
                assert!(
                    relative_error(modal_stiffness, expected_stiffness) < 1e-12,
                    "K {column}: {modal_stiffness} vs {expected_stiffness}"
                );
            }
        }
    }

    #[test]
    fn modes_are_mass_and_stiffness_orthogonal() {
        let link = LinkModes::new(&boom(), MAX_MODES_PER_DIRECTION).unwrap();
        for matrix in [link.modal_mass(), link.modal_stiffness()] {
            for i in 0..link.coordinates() {
                for j in 0..link.coordinates() {
                    if i != j {
                        let scale = (matrix[(i, i)] * matrix[(j, j)]).sqrt();
                        assert!(
                            matrix[(i, j)].abs() < 1e-10 * scale,
                            "({i}, {j}): {} against {scale}",
                            matrix[(i, j)]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn rigid_and_modal_first_moments_match_closed_forms() {
        let flexible = boom();
        let link = LinkModes::new(&flexible, 4).unwrap();
        let (length, density) = (flexible.length, flexible.mass_per_length);
        assert!(relative_error(link.mass(), density * length) < 1e-14);
        assert!(relative_error(link.first_moment().x, density * length * length / 2.0) < 1e-14);
        assert_eq!(link.first_moment().yz(), nalgebra::Vector2::zeros());
        assert!(relative_error(link.second_moment(), density * length.powi(3) / 3.0) < 1e-14);
        // From φ'''' = β⁴ φ and the boundary conditions: the textbook shape has
        // ∫φ dx = 2σ/β and ∫x φ dx = 2/β².
        let m = link.modes_per_direction();
        for (j, mode) in link.modes().iter().enumerate() {
            let tip = textbook_tip(j + 1);
            let beta = mode.beta();
            let area = density * 2.0 * mode.sigma() / (beta * tip);
            let moment = density * 2.0 / (beta * beta * tip);
            let first = link.modal_first_moment();
            assert!(relative_error(first[(1, j)], area) < 1e-12, "S̄ y {j}");
            assert!(relative_error(first[(2, m + j)], area) < 1e-12, "S̄ z {j}");
            assert_eq!(
                (first[(0, j)], first[(2, j)], first[(1, m + j)]),
                (0.0, 0.0, 0.0)
            );
            let reference = link.reference_shape_products();
            assert!(
                relative_error(reference[0][1][j], moment) < 1e-12,
                "s̄_01 {j}"
            );
            assert!(
                relative_error(reference[0][2][m + j], moment) < 1e-12,
                "s̄_02 {j}"
            );
            assert_eq!((reference[0][1][m + j], reference[0][2][j]), (0.0, 0.0));
        }
        for (k, row) in link.reference_shape_products().iter().enumerate().skip(1) {
            assert!(
                row.iter().all(|r| r.iter().all(|&v| v == 0.0)),
                "s̄_{k}l must be 0"
            );
        }
    }

    #[test]
    fn shape_integrals_have_their_symmetries() {
        let link = LinkModes::new(&boom(), 3).unwrap();
        let products = link.shape_products();
        for (k, row) in products.iter().enumerate() {
            for (l, product) in row.iter().enumerate() {
                assert_eq!(product, &products[l][k].transpose(), "S̄_{k}{l}");
            }
            // No axial shape: the x-row products vanish.
            assert!(products[0][k].iter().all(|&v| v == 0.0));
        }
        assert_eq!(link.modal_mass(), &link.modal_mass().transpose());
        assert_eq!(link.modal_stiffness(), &link.modal_stiffness().transpose());
        let inertia = link
            .inertia(&[0.02, -0.01, 0.003, 0.01, 0.004, -0.002])
            .unwrap();
        assert!((inertia - inertia.transpose()).abs().max() < 1e-18);
    }

    #[test]
    fn undeformed_inertia_is_the_slender_rod() {
        let flexible = boom();
        let link = LinkModes::new(&flexible, 2).unwrap();
        let inertia = link.inertia(&[0.0; 4]).unwrap();
        let rod = flexible.mass_per_length * flexible.length.powi(3) / 3.0;
        let expected = Matrix3::from_diagonal(&Vector3::new(0.0, rod, rod));
        assert!((inertia - expected).abs().max() < 1e-15 * rod, "{inertia}");
    }

    /// Everything the module derives from the shape integrals, integrated directly over the
    /// deformed beam `u = [x, Σ φ_j q_yj, Σ φ_j q_zj]` with the textbook shapes and Simpson.
    struct BruteForce {
        first_moment: Vector3<f64>,
        inertia: Matrix3<f64>,
        inertia_rate: Matrix3<f64>,
        coupling: Matrix3xX<f64>,
        force: Vector3<f64>,
        torque: Vector3<f64>,
        elastic: DVector<f64>,
    }

    fn brute_force(
        flexible: &Flexible,
        m: usize,
        q: &[f64],
        qdot: &[f64],
        omega: &Vector3<f64>,
    ) -> BruteForce {
        let n = 2 * m;
        let spin = omega.cross_matrix();
        let mut result = BruteForce {
            first_moment: Vector3::zeros(),
            inertia: Matrix3::zeros(),
            inertia_rate: Matrix3::zeros(),
            coupling: Matrix3xX::zeros(n),
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
            elastic: DVector::zeros(n),
        };
        for (x, weight) in simpson_weights(flexible.length, 6000) {
            let mass = weight * flexible.mass_per_length;
            let mut shape = Matrix3xX::<f64>::zeros(n);
            for j in 0..m {
                let value = unit_tip_shape(j + 1, flexible.length, x)[0];
                shape[(1, j)] = value;
                shape[(2, m + j)] = value;
            }
            let u = Vector3::new(x, 0.0, 0.0) + &shape * DVector::from_column_slice(q);
            let udot = &shape * DVector::from_column_slice(qdot);
            result.first_moment += mass * u;
            result.inertia += mass * (Matrix3::identity() * u.dot(&u) - u * u.transpose());
            result.inertia_rate += mass
                * (Matrix3::identity() * 2.0 * u.dot(&udot)
                    - udot * u.transpose()
                    - u * udot.transpose());
            result.coupling += mass * u.cross_matrix() * &shape;
            let acceleration = spin * spin * u + 2.0 * spin * udot;
            result.force -= mass * acceleration;
            result.torque -= mass * u.cross(&acceleration);
            result.elastic -= mass * shape.transpose() * acceleration;
        }
        result
    }

    /// Entry-wise agreement to `tolerance` relative to the largest expected entry.
    fn assert_close<'a>(
        what: &str,
        actual: impl IntoIterator<Item = &'a f64>,
        expected: impl IntoIterator<Item = &'a f64>,
        tolerance: f64,
    ) {
        let actual: Vec<f64> = actual.into_iter().copied().collect();
        let expected: Vec<f64> = expected.into_iter().copied().collect();
        assert_eq!(actual.len(), expected.len(), "{what}: sizes differ");
        let scale = expected.iter().fold(0.0, |m: f64, e| m.max(e.abs()));
        let error = actual
            .iter()
            .zip(&expected)
            .fold(0.0, |m: f64, (a, e)| m.max((a - e).abs()));
        assert!(
            error <= tolerance * scale,
            "{what}: error {error} against {scale}\nactual {actual:?}\nexpected {expected:?}"
        );
    }

    #[test]
    fn deformed_inertia_matches_direct_integration() {
        let flexible = boom();
        let link = LinkModes::new(&flexible, 3).unwrap();
        // Tip deflections of a few cm: the quadratic terms are well above rounding.
        let q = [0.04, -0.012, 0.003, -0.03, 0.008, -0.002];
        let qdot = [0.5, 0.3, -0.2, -0.4, 0.1, 0.25];
        let omega = Vector3::new(0.7, -1.3, 2.1);
        let truth = brute_force(&flexible, 3, &q, &qdot, &omega);

        assert_close(
            "s_t",
            &link.deformed_first_moment(&q).unwrap(),
            &truth.first_moment,
            1e-12,
        );
        assert_close("I_θθ", &link.inertia(&q).unwrap(), &truth.inertia, 1e-12);
        assert_close(
            "dI_θθ/dt",
            &link.inertia_rate(&q, &qdot).unwrap(),
            &truth.inertia_rate,
            1e-12,
        );
        assert_close(
            "M_θf",
            &link.rotation_coupling(&q).unwrap(),
            &truth.coupling,
            1e-12,
        );

        let mut forces = link.quadratic_velocity_buffer();
        link.quadratic_velocity(&q, &qdot, &omega, &mut forces)
            .unwrap();
        assert_close("Q_v force", &forces.force, &truth.force, 1e-12);
        assert_close("Q_v torque", &forces.torque, &truth.torque, 1e-12);
        assert_close("Q_v elastic", &forces.elastic, &truth.elastic, 1e-12);

        // The deformation changes the inertia noticeably, so the test is not vacuous.
        let undeformed = link.inertia(&[0.0; 6]).unwrap();
        assert!((truth.inertia - undeformed).abs().max() > 1e-6 * undeformed.abs().max());
    }

    #[test]
    fn inertia_rate_is_the_derivative_of_inertia() {
        let link = LinkModes::new(&boom(), 2).unwrap();
        let q = [0.03, -0.01, 0.02, 0.005];
        let qdot = [0.4, -0.2, 0.1, 0.3];
        // I_θθ is quadratic in q, so the central difference is exact up to rounding.
        let step = 1e-3;
        let shifted = |sign: f64| -> Vec<f64> {
            q.iter()
                .zip(&qdot)
                .map(|(q, v)| q + sign * step * v)
                .collect()
        };
        let difference = (link.inertia(&shifted(1.0)).unwrap()
            - link.inertia(&shifted(-1.0)).unwrap())
            / (2.0 * step);
        assert_close(
            "dI/dt",
            &link.inertia_rate(&q, &qdot).unwrap(),
            &difference,
            1e-10,
        );
    }

    #[test]
    fn shape_and_slope_follow_the_conventions() {
        let flexible = boom();
        let link = LinkModes::new(&flexible, 2).unwrap();
        let tip = link.attachment(flexible.length).unwrap();
        let q = [0.01, 0.02, -0.03, 0.005];
        // Unit tip deflections: the tip moves by the sum of each direction's coordinates.
        assert_close(
            "tip",
            &tip.deflection(&q).unwrap(),
            &Vector3::new(0.0, 0.03, -0.025),
            1e-14,
        );
        let x = 0.37;
        let at = link.attachment(x).unwrap();
        assert_eq!(at.shape(), &link.shape(x).unwrap());
        assert_eq!(at.slope(), &link.slope(x).unwrap());
        // Rotation about z is +dv/dx, about y is −dw/dx: compare with finite differences
        // of the deflection.
        let h = 1e-6;
        let ahead = link.attachment(x + h).unwrap().deflection(&q).unwrap();
        let behind = link.attachment(x - h).unwrap().deflection(&q).unwrap();
        let gradient = (ahead - behind) / (2.0 * h);
        let rotation = at.rotation(&q).unwrap();
        assert_eq!(rotation.x, 0.0);
        assert!(
            (rotation.z - gradient.y).abs() < 1e-8,
            "{rotation} vs {gradient}"
        );
        assert!(
            (rotation.y + gradient.z).abs() < 1e-8,
            "{rotation} vs {gradient}"
        );
        let mut shape = Matrix3xX::zeros(4);
        let mut slope = Matrix3xX::zeros(4);
        link.shape_and_slope_into(x, &mut shape, &mut slope)
            .unwrap();
        assert_eq!((&shape, &slope), (at.shape(), at.slope()));
    }

    #[test]
    fn modal_damping_gives_each_mode_its_ratio() {
        let link = LinkModes::new(&boom(), 3).unwrap();
        let zeta = 0.02;
        let damping = link.modal_damping(zeta).unwrap();
        for j in 0..link.coordinates() {
            let critical =
                2.0 * (link.modal_stiffness()[(j, j)] * link.modal_mass()[(j, j)]).sqrt();
            assert!(relative_error(damping[(j, j)] / critical, zeta) < 1e-14);
        }
        assert_eq!(damping, damping.transpose());
        assert_eq!(
            damping.iter().filter(|&&d| d != 0.0).count(),
            link.coordinates()
        );
        assert!(link.modal_damping(-0.1).unwrap_err().contains("zeta"));
        assert!(link.modal_damping(f64::NAN).unwrap_err().contains("zeta"));
    }

    #[test]
    fn rigid_link_has_no_modal_coordinates() {
        let link = LinkModes::new(&boom(), 0).unwrap();
        assert_eq!(link.coordinates(), 0);
        assert_eq!(link.modal_mass().shape(), (0, 0));
        assert!(link.inertia(&[]).unwrap()[(1, 1)] > 0.0);
        let mut forces = link.quadratic_velocity_buffer();
        link.quadratic_velocity(&[], &[], &Vector3::new(0.0, 0.0, 1.0), &mut forces)
            .unwrap();
        // The rod spun about z: the centrifugal force pulls its centre of mass outward.
        assert!(forces.force.x > 0.0);
        assert_eq!(link.attachment(0.6).unwrap().shape().ncols(), 0);
    }

    #[test]
    fn bad_input_is_refused_with_the_parameter_named() {
        let mut flexible = boom();
        flexible.bending_stiffness_z = -1.0;
        let err = LinkModes::new(&flexible, 2).unwrap_err();
        assert!(err.contains("bending_stiffness_z"), "{err}");
        flexible = boom();
        flexible.length = f64::NAN;
        assert!(LinkModes::new(&flexible, 2).unwrap_err().contains("length"));
        let err = LinkModes::new(&boom(), MAX_MODES_PER_DIRECTION + 1).unwrap_err();
        assert!(err.contains("modes_per_direction"), "{err}");

        let link = LinkModes::new(&boom(), 2).unwrap();
        assert!(link.inertia(&[0.0; 3]).unwrap_err().contains("q_f"));
        assert!(link
            .inertia(&[0.0, f64::NAN, 0.0, 0.0])
            .unwrap_err()
            .contains("q_f"));
        assert!(link
            .inertia_rate(&[0.0; 4], &[0.0; 5])
            .unwrap_err()
            .contains("qdot_f"));
        assert!(link.attachment(0.61).unwrap_err().contains("x = 0.61"));
        assert!(link.attachment(-1e-9).is_err());
        let mut wrong = Matrix3xX::zeros(3);
        let mut slope = Matrix3xX::zeros(4);
        let err = link
            .shape_and_slope_into(0.3, &mut wrong, &mut slope)
            .unwrap_err();
        assert!(err.contains("shape"), "{err}");
        assert!(link
            .rotation_coupling_into(&[0.0; 4], &mut wrong)
            .unwrap_err()
            .contains("coupling"));
        let mut forces = link.quadratic_velocity_buffer();
        let spin = Vector3::new(f64::INFINITY, 0.0, 0.0);
        let err = link
            .quadratic_velocity(&[0.0; 4], &[0.0; 4], &spin, &mut forces)
            .unwrap_err();
        assert!(err.contains("omega"), "{err}");
        let mut small = LinkModes::new(&boom(), 1)
            .unwrap()
            .quadratic_velocity_buffer();
        let err = link
            .quadratic_velocity(&[0.0; 4], &[0.0; 4], &Vector3::zeros(), &mut small)
            .unwrap_err();
        assert!(err.contains("out.elastic"), "{err}");
        let tip = link.attachment(0.6).unwrap();
        assert!(tip.deflection(&[0.0; 2]).unwrap_err().contains("q_f"));
    }

    #[test]
    fn shipped_boom_frequencies() {
        // Run with --nocapture to see them: the booms alone, clamped-free, no tip mass.
        for name in crate::SHIPPED {
            let arm =
                ArmDescription::load(name, Some(Path::new(env!("CARGO_MANIFEST_DIR")))).unwrap();
            let mut booms = 0;
            for (i, body) in arm.bodies.iter().enumerate() {
                let Some(flexible) = &body.flexible else {
                    continue;
                };
                booms += 1;
                let link = LinkModes::new(flexible, 3).unwrap();
                let hertz: Vec<String> = link
                    .natural_frequencies()
                    .iter()
                    .map(|w| format!("{:.2}", w / (2.0 * PI)))
                    .collect();
                println!(
                    "{name} body {} ('{}'), L = {} m: [y1 y2 y3 z1 z2 z3] = [{}] Hz",
                    i + 1,
                    body.name,
                    flexible.length,
                    hertz.join(", ")
                );
                let first = link.natural_frequencies()[0];
                let a = beta_l(1).unwrap();
                let expected = a
                    * a
                    * (flexible.bending_stiffness_y
                        / (flexible.mass_per_length * flexible.length.powi(4)))
                    .sqrt();
                assert!(relative_error(first, expected) < 1e-10);
            }
            assert_eq!(booms, 2, "{name}");
        }
    }
}
