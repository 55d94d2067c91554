//! Clamped-free Euler-Bernoulli beam modes: the eigenvalues βL of the frequency equation
//! and the mode shapes with their derivatives, in a form stable for high modes.

use std::f64::consts::PI;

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

    pub(super) fn derivatives_unchecked(&self, x: f64) -> [f64; 4] {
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
pub(super) fn on_beam(x: f64, length: f64) -> Result<f64, String> {
    if x.is_finite() && (0.0..=length * (1.0 + END_TOLERANCE)).contains(&x) {
        Ok(x.min(length))
    } else {
        Err(format!(
            "x = {x} m lies outside the flexible link (0..{length} m)"
        ))
    }
}
