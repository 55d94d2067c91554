//! Polynomials in the backward shift `z^-1`, and discrete transfer functions
//! in coefficient and in factored (zero-pole-gain) form.
//!
//! Convention (the paper's, (45)-(57)): `Poly { coeffs }` is
//! `coeffs[0] + coeffs[1] z^-1 + ... + coeffs[n] z^-n`, and a transfer function
//! is `B(z^-1) / A(z^-1)` with `A` monic (`A[0] = 1`).

use std::f64::consts::PI;
use std::ops::{Add, Mul, Neg, Sub};

use nalgebra::Complex;

use crate::error::DesignError;
use crate::roots::polynomial_roots;

/// Two roots closer than this (relative to their size) are taken as an
/// exact conjugate pair; looser pairs are an error. Roots computed here come
/// in exact pairs, so this only absorbs round-off of roots built elsewhere.
const CONJUGATE_TOLERANCE: f64 = 1e-8;

/// A real polynomial in `z^-1`: `coeffs[k]` multiplies `z^-k`.
#[derive(Debug, Clone, PartialEq)]
pub struct Poly {
    /// Coefficients, `coeffs[k]` multiplying `z^-k`.
    pub coeffs: Vec<f64>,
}

impl Poly {
    /// The polynomial with these coefficients (an empty vector is the zero
    /// polynomial).
    pub fn new(coeffs: Vec<f64>) -> Self {
        if coeffs.is_empty() {
            Self { coeffs: vec![0.0] }
        } else {
            Self { coeffs }
        }
    }

    /// The constant polynomial `value`.
    pub fn constant(value: f64) -> Self {
        Self {
            coeffs: vec![value],
        }
    }

    /// The constant polynomial 1.
    pub fn one() -> Self {
        Self::constant(1.0)
    }

    /// `z^-samples`, a pure delay.
    pub fn delay(samples: usize) -> Self {
        let mut coeffs = vec![0.0; samples + 1];
        coeffs[samples] = 1.0;
        Self { coeffs }
    }

    /// `1 - z^-1`, the discrete integrator's denominator used for integral
    /// action in (56).
    pub fn difference() -> Self {
        Self {
            coeffs: vec![1.0, -1.0],
        }
    }

    /// The coefficient of `z^-k` (0 beyond the stored ones).
    pub fn coeff(&self, k: usize) -> f64 {
        self.coeffs.get(k).copied().unwrap_or(0.0)
    }

    /// The coefficients, never empty (the public field may be set to an
    /// empty vector, which means the zero polynomial).
    fn terms(&self) -> &[f64] {
        if self.coeffs.is_empty() {
            &[0.0]
        } else {
            &self.coeffs
        }
    }

    /// Index of the highest non-zero coefficient (0 for constants and for the
    /// zero polynomial).
    pub fn degree(&self) -> usize {
        self.coeffs.iter().rposition(|&c| c != 0.0).unwrap_or(0)
    }

    /// Number of leading zero coefficients, i.e. the `d` in `z^-d (b_d + ...)`
    /// (0 for the zero polynomial).
    pub fn leading_delay(&self) -> usize {
        self.coeffs.iter().position(|&c| c != 0.0).unwrap_or(0)
    }

    /// Whether all coefficients are zero.
    pub fn is_zero(&self) -> bool {
        self.coeffs.iter().all(|&c| c == 0.0)
    }

    /// Whether all coefficients are finite.
    pub fn is_finite(&self) -> bool {
        self.coeffs.iter().all(|c| c.is_finite())
    }

    /// The same polynomial without trailing zero coefficients.
    pub fn trimmed(&self) -> Self {
        Self::new(self.terms()[..=self.degree()].to_vec())
    }

    /// `factor * self`.
    pub fn scale(&self, factor: f64) -> Self {
        Self::new(self.coeffs.iter().map(|c| c * factor).collect())
    }

    /// `z^-samples * self`.
    pub fn shifted(&self, samples: usize) -> Self {
        let mut coeffs = vec![0.0; samples];
        coeffs.extend_from_slice(&self.coeffs);
        Self::new(coeffs)
    }

    /// Largest coefficient magnitude.
    pub fn max_abs_coeff(&self) -> f64 {
        self.coeffs.iter().fold(0.0, |m, c| m.max(c.abs()))
    }

    /// The value at a (non-zero) point `z` of the complex plane.
    ///
    /// Horner in `z^-1` outside the unit circle and in `z` inside it, so that
    /// the powers never grow and the evaluation stays well scaled.
    pub fn eval(&self, z: Complex<f64>) -> Complex<f64> {
        if z.norm() >= 1.0 {
            let w = z.inv();
            self.terms()
                .iter()
                .rev()
                .fold(Complex::new(0.0, 0.0), |acc, &c| acc * w + c)
        } else {
            let n = self.terms().len() - 1;
            let in_z = self
                .terms()
                .iter()
                .fold(Complex::new(0.0, 0.0), |acc, &c| acc * z + c);
            in_z * z.inv().powi(n as i32)
        }
    }

    /// The value on the unit circle at `frequency_hz` for sample time
    /// `sample_time` (s), i.e. at `z = exp(j 2 pi f Ts)`.
    pub fn frequency_response(&self, frequency_hz: f64, sample_time: f64) -> Complex<f64> {
        self.eval(unit_circle_point(frequency_hz, sample_time))
    }

    /// The DC gain: the value at `z = 1`, the sum of the coefficients.
    pub fn dc_gain(&self) -> f64 {
        self.coeffs.iter().sum()
    }

    /// The monic polynomial `prod (1 - r_i z^-1)` with the given roots (in
    /// `z`). The roots must be closed under conjugation so that the
    /// coefficients are real; conjugate pairs are multiplied out as real
    /// quadratics, so the result has no imaginary round-off to discard.
    pub fn from_roots(roots: &[Complex<f64>]) -> Result<Self, DesignError> {
        let (reals, pairs) = split_conjugate_pairs(roots)?;
        let mut product = Self::one();
        for r in reals {
            product = &product * &Self::new(vec![1.0, -r]);
        }
        for r in pairs {
            product = &product * &Self::new(vec![1.0, -2.0 * r.re, r.norm_sqr()]);
        }
        Ok(product)
    }

    /// The roots in `z`: the values where `z^n P(z^-1) = 0`, i.e. the roots
    /// of `c[d] z^(n-d) + ... + c[n]` where `d` is the leading delay and `n`
    /// the degree. (A delay `z^-d` has no finite root; it is a pole at
    /// `z = 0` of the transfer function, not a zero.) See [`crate::roots`]
    /// for the accuracy.
    pub fn roots(&self) -> Result<Vec<Complex<f64>>, DesignError> {
        let delay = self.leading_delay();
        polynomial_roots(&self.terms()[delay..=self.degree()])
    }

    /// The reciprocal polynomial `z^-m P(z)` (`m` the degree): the
    /// coefficients reversed, the roots mirrored at the unit circle
    /// (`r -> 1/r`), the value at `z = 1` unchanged. This is the paper's
    /// `conj(B-)` of (52) that turns `B- / conj(B-)` into an all-pass (53).
    pub fn reciprocal(&self) -> Self {
        let mut coeffs = self.terms()[..=self.degree()].to_vec();
        coeffs.reverse();
        Self::new(coeffs)
    }
}

impl Add<&Poly> for &Poly {
    type Output = Poly;

    fn add(self, other: &Poly) -> Poly {
        let length = self.coeffs.len().max(other.coeffs.len());
        Poly::new(
            (0..length)
                .map(|k| self.coeff(k) + other.coeff(k))
                .collect(),
        )
    }
}

impl Sub<&Poly> for &Poly {
    type Output = Poly;

    fn sub(self, other: &Poly) -> Poly {
        self + &(-other)
    }
}

impl Neg for &Poly {
    type Output = Poly;

    fn neg(self) -> Poly {
        self.scale(-1.0)
    }
}

impl Mul<&Poly> for &Poly {
    type Output = Poly;

    fn mul(self, other: &Poly) -> Poly {
        let (left, right) = (self.terms(), other.terms());
        let mut coeffs = vec![0.0; left.len() + right.len() - 1];
        for (i, a) in left.iter().enumerate() {
            for (j, b) in right.iter().enumerate() {
                coeffs[i + j] += a * b;
            }
        }
        Poly::new(coeffs)
    }
}

/// `exp(j 2 pi f Ts)`.
pub fn unit_circle_point(frequency_hz: f64, sample_time: f64) -> Complex<f64> {
    Complex::from_polar(1.0, 2.0 * PI * frequency_hz * sample_time)
}

/// Splits a conjugate-closed list of roots into the real ones and one
/// representative (positive imaginary part) of each complex pair.
pub(crate) fn split_conjugate_pairs(
    roots: &[Complex<f64>],
) -> Result<(Vec<f64>, Vec<Complex<f64>>), DesignError> {
    if let Some(bad) = roots
        .iter()
        .find(|r| !(r.re.is_finite() && r.im.is_finite()))
    {
        return Err(DesignError::invalid(
            "roots",
            format!("must be finite, got {bad}"),
        ));
    }
    let mut reals = Vec::new();
    let mut upper: Vec<Complex<f64>> = Vec::new();
    let mut lower: Vec<Complex<f64>> = Vec::new();
    for &r in roots {
        match r.im.partial_cmp(&0.0) {
            Some(std::cmp::Ordering::Greater) => upper.push(r),
            Some(std::cmp::Ordering::Less) => lower.push(r),
            _ => reals.push(r.re),
        }
    }
    let mut pairs = Vec::with_capacity(upper.len());
    for u in upper {
        let nearest = lower
            .iter()
            .enumerate()
            .map(|(k, l)| (k, (l.conj() - u).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match nearest {
            Some((k, distance)) if distance <= CONJUGATE_TOLERANCE * u.norm().max(1.0) => {
                let l = lower.swap_remove(k);
                pairs.push(Complex::new(0.5 * (u.re + l.re), 0.5 * (u.im - l.im)));
            }
            _ if u.im <= CONJUGATE_TOLERANCE * u.norm().max(1.0) => reals.push(u.re),
            _ => {
                return Err(DesignError::invalid(
                    "roots",
                    format!("are not closed under conjugation: {u} has no partner"),
                ))
            }
        }
    }
    for l in lower {
        if -l.im <= CONJUGATE_TOLERANCE * l.norm().max(1.0) {
            reals.push(l.re);
        } else {
            return Err(DesignError::invalid(
                "roots",
                format!("are not closed under conjugation: {l} has no partner"),
            ));
        }
    }
    Ok((reals, pairs))
}

/// A discrete transfer function `num(z^-1) / den(z^-1)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    /// Numerator.
    pub num: Poly,
    /// Denominator (monic for the designs of this crate).
    pub den: Poly,
}

impl TransferFunction {
    /// The value at a (non-zero) point `z`.
    pub fn eval(&self, z: Complex<f64>) -> Complex<f64> {
        self.num.eval(z) / self.den.eval(z)
    }

    /// The frequency response at `frequency_hz` for sample time `sample_time`.
    pub fn frequency_response(&self, frequency_hz: f64, sample_time: f64) -> Complex<f64> {
        self.eval(unit_circle_point(frequency_hz, sample_time))
    }

    /// `num(1) / den(1)`.
    pub fn dc_gain(&self) -> f64 {
        self.num.dc_gain() / self.den.dc_gain()
    }

    /// The poles (roots of the denominator in `z`).
    pub fn poles(&self) -> Result<Vec<Complex<f64>>, DesignError> {
        self.den.roots()
    }
}

/// A discrete transfer function in factored form,
/// `gain * z^-delay * prod(1 - zeros_i z^-1) / prod(1 - poles_i z^-1)`.
///
/// The designs keep this form because their factors are known exactly (the
/// ZOH poles `exp(p Ts)`, the Q-filter's zeros at `z = -1`, ...); expanding
/// and re-rooting would lose the multiple roots to `eps^(1/m)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Zpk {
    /// Zeros in `z` (conjugate-closed).
    pub zeros: Vec<Complex<f64>>,
    /// Poles in `z` (conjugate-closed).
    pub poles: Vec<Complex<f64>>,
    /// Leading coefficient of the numerator (the denominator is monic).
    pub gain: f64,
    /// Pure delay in samples.
    pub delay: usize,
}

impl Zpk {
    /// Expands into coefficient form (monic denominator).
    pub fn to_tf(&self) -> Result<TransferFunction, DesignError> {
        Ok(TransferFunction {
            num: Poly::from_roots(&self.zeros)?
                .scale(self.gain)
                .shifted(self.delay),
            den: Poly::from_roots(&self.poles)?,
        })
    }

    /// The value at a (non-zero) point `z`, evaluated factor by factor.
    pub fn eval(&self, z: Complex<f64>) -> Complex<f64> {
        let w = z.inv();
        let numerator: Complex<f64> = self.zeros.iter().map(|r| 1.0 - r * w).product();
        let denominator: Complex<f64> = self.poles.iter().map(|r| 1.0 - r * w).product();
        numerator / denominator * self.gain * w.powi(self.delay as i32)
    }

    /// The frequency response at `frequency_hz` for sample time `sample_time`.
    pub fn frequency_response(&self, frequency_hz: f64, sample_time: f64) -> Complex<f64> {
        self.eval(unit_circle_point(frequency_hz, sample_time))
    }

    /// The DC gain, the value at `z = 1`.
    pub fn dc_gain(&self) -> f64 {
        self.eval(Complex::new(1.0, 0.0)).re
    }

    /// Largest pole modulus (0 without poles); below 1 means stable.
    pub fn spectral_radius(&self) -> f64 {
        self.poles.iter().fold(0.0, |m, p| m.max(p.norm()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(re: f64, im: f64) -> Complex<f64> {
        Complex::new(re, im)
    }

    #[test]
    fn arithmetic() {
        let a = Poly::new(vec![1.0, 2.0]);
        let b = Poly::new(vec![3.0, 0.0, -1.0]);
        assert_eq!((&a + &b).coeffs, vec![4.0, 2.0, -1.0]);
        assert_eq!((&a - &b).coeffs, vec![-2.0, 2.0, 1.0]);
        assert_eq!((&a * &b).coeffs, vec![3.0, 6.0, -1.0, -2.0]);
        assert_eq!(a.scale(2.0).coeffs, vec![2.0, 4.0]);
        assert_eq!(a.shifted(2).coeffs, vec![0.0, 0.0, 1.0, 2.0]);
        assert_eq!(Poly::delay(2).coeffs, vec![0.0, 0.0, 1.0]);
        assert_eq!(b.dc_gain(), 2.0);
    }

    #[test]
    fn degree_and_delay() {
        let p = Poly::new(vec![0.0, 0.0, 1.0, 2.0, 0.0]);
        assert_eq!(p.degree(), 3);
        assert_eq!(p.leading_delay(), 2);
        assert_eq!(p.trimmed().coeffs, vec![0.0, 0.0, 1.0, 2.0]);
        assert!(Poly::new(vec![]).is_zero());
        // an empty field (it is public) is the zero polynomial, not a panic
        let empty = Poly { coeffs: vec![] };
        assert_eq!(empty.eval(Complex::new(0.5, 0.0)), Complex::new(0.0, 0.0));
        assert_eq!(empty.trimmed().coeffs, vec![0.0]);
        assert_eq!((&empty * &empty).coeffs, vec![0.0]);
        assert_eq!(empty.reciprocal().coeffs, vec![0.0]);
        assert!(empty.roots().is_err());
        assert_eq!(empty.coeff(3), 0.0);
        assert_eq!(Poly::new(vec![0.0, 0.0]).degree(), 0);
    }

    #[test]
    fn eval_inside_and_outside_the_unit_circle() {
        // P = 1 - 0.5 z^-1 + 0.25 z^-2
        let p = Poly::new(vec![1.0, -0.5, 0.25]);
        for z in [c(2.0, 1.0), c(0.3, -0.2), c(-1.0, 0.0), c(0.0, 1.0)] {
            let direct = 1.0 - 0.5 / z + 0.25 / (z * z);
            assert!((p.eval(z) - direct).norm() < 1e-14 * direct.norm().max(1.0));
        }
    }

    #[test]
    fn from_roots_and_roots_round_trip() {
        let roots = vec![c(0.5, 0.0), c(0.9, 0.2), c(0.9, -0.2), c(-0.3, 0.0)];
        let p = Poly::from_roots(&roots).unwrap();
        assert_eq!(p.coeffs[0], 1.0);
        for r in &roots {
            assert!(p.eval(*r).norm() < 1e-14);
        }
        let mut found = p.roots().unwrap();
        found.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        let mut expected = roots.clone();
        expected.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        for (f, e) in found.iter().zip(&expected) {
            assert!((f - e).norm() < 1e-13, "{f} vs {e}");
        }
    }

    #[test]
    fn from_roots_rejects_unpaired_complex_roots() {
        let err = Poly::from_roots(&[c(0.5, 0.5)]).unwrap_err();
        assert_eq!(err.parameter(), Some("roots"));
        assert!(Poly::from_roots(&[c(f64::NAN, 0.0)]).is_err());
        // Round-off-sized imaginary parts are accepted as real.
        let p = Poly::from_roots(&[c(0.5, 1e-17)]).unwrap();
        assert_eq!(p.coeffs, vec![1.0, -0.5]);
    }

    #[test]
    fn roots_ignore_the_delay() {
        // z^-1 (2 + z^-1): one zero at z = -0.5
        let p = Poly::new(vec![0.0, 2.0, 1.0]);
        assert_eq!(p.roots().unwrap(), vec![c(-0.5, 0.0)]);
    }

    #[test]
    fn reciprocal_mirrors_roots_and_keeps_dc_gain() {
        // (1 + 2 z^-1): zero at -2 -> reciprocal (2 + z^-1): zero at -0.5
        let p = Poly::new(vec![1.0, 2.0]);
        let r = p.reciprocal();
        assert_eq!(r.coeffs, vec![2.0, 1.0]);
        assert_eq!(r.dc_gain(), p.dc_gain());
        // |P / reciprocal(P)| = 1 on the unit circle: the all-pass of (53).
        for k in 1..10 {
            let z = unit_circle_point(k as f64 * 40.0, 1e-3);
            assert!(((p.eval(z) / r.eval(z)).norm() - 1.0).abs() < 1e-14);
        }
    }

    #[test]
    fn zpk_expansion_matches_factored_evaluation() {
        let zpk = Zpk {
            zeros: vec![c(-1.0, 0.0), c(0.2, 0.3), c(0.2, -0.3)],
            poles: vec![c(0.9, 0.1), c(0.9, -0.1), c(0.5, 0.0)],
            gain: 0.7,
            delay: 2,
        };
        let tf = zpk.to_tf().unwrap();
        for z in [c(1.0, 0.0), c(0.0, 1.0), c(-0.5, 0.8), c(3.0, 0.0)] {
            let a = zpk.eval(z);
            let b = tf.eval(z);
            assert!((a - b).norm() < 1e-12 * a.norm(), "{a} vs {b}");
        }
        assert!((zpk.spectral_radius() - 0.82f64.sqrt()).abs() < 1e-15);
        assert_eq!(tf.num.leading_delay(), 2);
    }
}
