//! Design of the discrete disturbance observer of the paper's section IV,
//! (49)-(53): the factorisation of the nominal numerator, the low-pass
//! `Q_f`, the filter `Q_d`, and the two observer filters `F_y = Q_d A_n` and
//! `F_u = Q_d B_n` with `d_hat = F_y y - F_u u`.

use std::f64::consts::PI;

use nalgebra::Complex;

use crate::error::{require_positive, DesignError};
use crate::poly::{Poly, TransferFunction, Zpk};
use crate::zoh::DiscretePlant;

/// Default radius below which a zero of `B_n` may be cancelled (49).
pub const DEFAULT_CANCELATION_RADIUS: f64 = 0.8;

/// Zeros whose argument exceeds this (in magnitude) are never cancelled,
/// whatever their radius. A cancelled zero becomes a pole of `Q_d`, and a
/// pole with `|arg z| > 0.75 pi` rings at more than 3/8 of the sampling
/// frequency with alternating sign from sample to sample, the ringing that
/// makes the ZOH sampling zeros (on the negative real axis) the textbook
/// non-cancelable zeros.
pub const MAX_CANCELABLE_ARGUMENT: f64 = 0.75 * PI;

/// Highest supported `Q_f` order.
pub const MAX_Q_FILTER_ORDER: usize = 4;

/// Default order of `Q_f`: the lowest with -20 dB at three times its cut-off.
pub const DEFAULT_Q_FILTER_ORDER: usize = 3;

/// Parameters of the disturbance-observer design.
#[derive(Debug, Clone, PartialEq)]
pub struct DobSpec {
    /// Zeros of `B_n` with `|z| <` this (and `|arg z| <`
    /// [`MAX_CANCELABLE_ARGUMENT`]) are cancelled by `Q_d`; in `(0, 1]`.
    pub cancelation_radius: f64,
    /// Order of the low-pass `Q_f`, 1..=4.
    pub q_filter_order: usize,
    /// -3 dB cut-off of `Q_f` in Hz, in `(0, 1/(4 Ts))` (below half the
    /// Nyquist frequency).
    pub cutoff_hz: f64,
}

impl Default for DobSpec {
    fn default() -> Self {
        Self {
            cancelation_radius: DEFAULT_CANCELATION_RADIUS,
            q_filter_order: DEFAULT_Q_FILTER_ORDER,
            cutoff_hz: 20.0,
        }
    }
}

/// The factorisation (49)-(50) of the nominal numerator
/// `B_n = z^-delay * leading_coefficient * B+ * B-`, with `B+` and `B-`
/// monic products `prod(1 - r z^-1)` over the listed zeros.
#[derive(Debug, Clone, PartialEq)]
pub struct NumeratorFactors {
    /// Pure delay `d` in samples (at least 1 for a sampled plant).
    pub delay: usize,
    /// `b_d`, the first non-zero coefficient of `B_n`.
    pub leading_coefficient: f64,
    /// Zeros of `B+`: `|z| < cancelation_radius` and
    /// `|arg z| < MAX_CANCELABLE_ARGUMENT`.
    pub cancelable: Vec<Complex<f64>>,
    /// Non-cancelable zeros strictly outside the unit circle: replaced by
    /// their mirror images `1/z` (the all-pass of (53)).
    pub non_cancelable_outside: Vec<Complex<f64>>,
    /// Non-cancelable zeros on or inside the unit circle: replaced by the
    /// factor's DC gain (the paper's mirror image would be an unstable pole).
    pub non_cancelable_inside: Vec<Complex<f64>>,
}

impl NumeratorFactors {
    /// `B+`, monic.
    pub fn cancelable_poly(&self) -> Result<Poly, DesignError> {
        Poly::from_roots(&self.cancelable)
    }

    /// `B-`, monic: the product over both kinds of non-cancelable zeros.
    pub fn non_cancelable_poly(&self) -> Result<Poly, DesignError> {
        let all: Vec<Complex<f64>> = self
            .non_cancelable_outside
            .iter()
            .chain(&self.non_cancelable_inside)
            .copied()
            .collect();
        Poly::from_roots(&all)
    }

    /// `X = reciprocal(B-_outside) * B-_inside(1)`, the stable replacement of
    /// `B-` in the denominator of `Q_d` ((51)-(52), with the DC-gain rule for
    /// zeros on or inside the unit circle).
    pub fn replacement_poly(&self) -> Result<Poly, DesignError> {
        let outside = Poly::from_roots(&self.non_cancelable_outside)?;
        let inside_dc = Poly::from_roots(&self.non_cancelable_inside)?.dc_gain();
        Ok(outside.reciprocal().scale(inside_dc))
    }

    /// `prod(-r)` over the zeros outside: the leading coefficient of
    /// `reciprocal(B-_outside)` (whose roots are the `1/r`).
    fn reciprocal_lead(&self) -> f64 {
        self.non_cancelable_outside
            .iter()
            .map(|r| -r)
            .product::<Complex<f64>>()
            .re
    }

    /// `B-_inside(1) = prod(1 - r)`.
    fn inside_dc_gain(&self) -> f64 {
        self.non_cancelable_inside
            .iter()
            .map(|r| 1.0 - r)
            .product::<Complex<f64>>()
            .re
    }

    fn mirrored_outside(&self) -> Vec<Complex<f64>> {
        self.non_cancelable_outside
            .iter()
            .map(|r| r.inv())
            .collect()
    }
}

/// Splits the zeros of `b` by the cancellation rule (49)-(50): a zero is
/// cancelable when `|z| < cancelation_radius` and `|arg z| <`
/// [`MAX_CANCELABLE_ARGUMENT`].
pub fn factor_numerator(
    b: &Poly,
    cancelation_radius: f64,
) -> Result<NumeratorFactors, DesignError> {
    require_positive("cancelation_radius", cancelation_radius)?;
    if cancelation_radius > 1.0 {
        return Err(DesignError::invalid(
            "cancelation_radius",
            format!("must be <= 1 (a cancelled zero becomes a pole), got {cancelation_radius}"),
        ));
    }
    if !b.is_finite() || b.is_zero() {
        return Err(DesignError::invalid(
            "b",
            "the plant numerator must be finite and not identically zero",
        ));
    }
    let delay = b.leading_delay();
    let mut factors = NumeratorFactors {
        delay,
        leading_coefficient: b.coeffs[delay],
        cancelable: Vec::new(),
        non_cancelable_outside: Vec::new(),
        non_cancelable_inside: Vec::new(),
    };
    for zero in b.roots()? {
        if zero.norm() < cancelation_radius && zero.arg().abs() < MAX_CANCELABLE_ARGUMENT {
            factors.cancelable.push(zero);
        } else if zero.norm() > 1.0 {
            factors.non_cancelable_outside.push(zero);
        } else {
            factors.non_cancelable_inside.push(zero);
        }
    }
    Ok(factors)
}

/// The low-pass `Q_f` of (51): a Butterworth prototype of order `order`
/// with its -3 dB point at `cutoff_hz`, discretised by the matched-pole
/// (pole-zero mapping) rule: poles `exp(p Ts)` of the continuous
/// Butterworth poles, all `order` zeros at `z = -1` (where the prototype's
/// zeros at infinity map to; this also makes the gain exactly 0 at Nyquist),
/// and the gain set so that `Q_f(1) = 1`.
///
/// Why Butterworth: for a given cut-off it has the steepest roll-off without
/// a pass-band ripple, so it reaches -20 dB at 3x the cut-off from order 3 on
/// (order 2: -19.5 dB; see the design tests).
pub fn q_filter(order: usize, cutoff_hz: f64, sample_time: f64) -> Result<Zpk, DesignError> {
    require_positive("sample_time", sample_time)?;
    if !(1..=MAX_Q_FILTER_ORDER).contains(&order) {
        return Err(DesignError::invalid(
            "q_filter_order",
            format!("must be in 1..={MAX_Q_FILTER_ORDER}, got {order}"),
        ));
    }
    require_positive("cutoff_hz", cutoff_hz)?;
    let limit = 0.25 / sample_time;
    if cutoff_hz >= limit {
        return Err(DesignError::invalid(
            "cutoff_hz",
            format!(
                "must be below half the Nyquist frequency, {limit} Hz at a sample time of \
                 {sample_time} s; got {cutoff_hz}"
            ),
        ));
    }
    let omega = 2.0 * PI * cutoff_hz;
    let mut poles = Vec::with_capacity(order);
    for k in 0..order / 2 {
        let angle = PI / 2.0 + PI * (2 * k + 1) as f64 / (2 * order) as f64;
        let z = (Complex::from_polar(omega, angle) * sample_time).exp();
        poles.push(z);
        poles.push(z.conj());
    }
    if order % 2 == 1 {
        poles.push(Complex::new((-omega * sample_time).exp(), 0.0));
    }
    let pole_product: f64 = poles.iter().map(|p| 1.0 - p).product::<Complex<f64>>().re;
    Ok(Zpk {
        zeros: vec![Complex::new(-1.0, 0.0); order],
        poles,
        gain: pole_product / 2f64.powi(order as i32),
        delay: 0,
    })
}

/// A designed filter in both forms: factored (for the runtime realisation)
/// and expanded (for reporting).
#[derive(Debug, Clone, PartialEq)]
pub struct DesignedFilter {
    /// Factored form, from the exactly known factors.
    pub zpk: Zpk,
    /// Coefficient form (monic denominator).
    pub tf: TransferFunction,
}

impl DesignedFilter {
    fn new(zpk: Zpk) -> Result<Self, DesignError> {
        let tf = zpk.to_tf()?;
        Ok(Self { zpk, tf })
    }
}

/// The complete disturbance-observer design for one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct DobDesign {
    /// The nominal plant `B_n / A_n` (46).
    pub plant: DiscretePlant,
    /// The factorisation (49)-(50) of `B_n`.
    pub factors: NumeratorFactors,
    /// The low-pass `Q_f`.
    pub q_f: DesignedFilter,
    /// `Q_d = Q_f / (b_d B+ X)` (51), with `X` from
    /// [`NumeratorFactors::replacement_poly`].
    pub q_d: DesignedFilter,
    /// `F_y = Q_d A_n`, applied to the measured angle.
    pub f_y: DesignedFilter,
    /// `F_u = Q_d B_n = z^-d (B-_out / reciprocal(B-_out))
    /// (B-_in / B-_in(1)) Q_f` (53), applied to the applied current.
    pub f_u: DesignedFilter,
}

/// Designs the observer for `plant` (from [`crate::zoh::zoh`] or
/// [`DiscretePlant::from_polys`]).
///
/// `d_hat = F_y y - F_u u` estimates an input disturbance `d` of
/// `y = B_n/A_n (u + d)`: it equals `Q_d B_n d`, which is `d` in the
/// pass band of `Q_f`. Both filters are causal (their denominators are
/// monic) and stable (poles: those of `Q_f`, the cancelled zeros, and the
/// mirrored outside zeros, all inside the unit circle); `F_u` keeps the
/// plant's delay, so `d_hat(k)` needs `u` only up to `k - 1`.
pub fn design_dob(plant: &DiscretePlant, spec: &DobSpec) -> Result<DobDesign, DesignError> {
    let sample_time = require_positive("sample_time", plant.sample_time)?;
    if plant.den.coeff(0) != 1.0 || !plant.den.is_finite() {
        return Err(DesignError::invalid(
            "a",
            "the plant denominator must be monic",
        ));
    }
    // The poles become zeros of F_y, so they must really be A's roots (the
    // fields are public; a hand-built plant could disagree with itself).
    let rebuilt = Poly::from_roots(&plant.poles)?;
    let mismatch = (&rebuilt - &plant.den.trimmed()).max_abs_coeff();
    if plant.poles.len() != plant.den.degree() || mismatch > 1e-9 * plant.den.max_abs_coeff() {
        return Err(DesignError::invalid(
            "poles",
            "the plant's poles are not the roots of its denominator",
        ));
    }
    let q_f = q_filter(spec.q_filter_order, spec.cutoff_hz, sample_time)?;
    let factors = factor_numerator(&plant.num, spec.cancelation_radius)?;
    if factors.delay == 0 {
        return Err(DesignError::invalid(
            "b",
            "the plant numerator needs a leading delay (B[0] = 0), as every sampled \
             strictly proper plant has",
        ));
    }
    let inside_dc = factors.inside_dc_gain();
    if inside_dc.abs() <= 1e-12 * (1.0 + factors.non_cancelable_inside.len() as f64) {
        return Err(DesignError::invalid(
            "b",
            "the plant has a zero at z = 1 (no DC gain), so no disturbance observer can \
             invert it",
        ));
    }
    let denominator_gain = factors.leading_coefficient * factors.reciprocal_lead() * inside_dc;

    let mut q_d_poles = q_f.poles.clone();
    q_d_poles.extend(&factors.cancelable);
    q_d_poles.extend(factors.mirrored_outside());
    let q_d = Zpk {
        zeros: q_f.zeros.clone(),
        poles: q_d_poles.clone(),
        gain: q_f.gain / denominator_gain,
        delay: 0,
    };
    let mut f_y_zeros = q_f.zeros.clone();
    f_y_zeros.extend(&plant.poles);
    let f_y = Zpk {
        zeros: f_y_zeros,
        poles: q_d_poles,
        gain: q_d.gain,
        delay: 0,
    };
    // B+ cancels exactly against Q_d's poles, so F_u is built without it.
    let mut f_u_zeros = q_f.zeros.clone();
    f_u_zeros.extend(&factors.non_cancelable_outside);
    f_u_zeros.extend(&factors.non_cancelable_inside);
    let mut f_u_poles = q_f.poles.clone();
    f_u_poles.extend(factors.mirrored_outside());
    let f_u = Zpk {
        zeros: f_u_zeros,
        poles: f_u_poles,
        gain: q_f.gain / (factors.reciprocal_lead() * inside_dc),
        delay: factors.delay,
    };
    for (name, zpk) in [("Q_d", &q_d), ("F_y", &f_y), ("F_u", &f_u)] {
        if !zpk.gain.is_finite() || zpk.spectral_radius() >= 1.0 {
            return Err(DesignError::numerical(
                "disturbance-observer design",
                format!(
                    "{name} is not stable (largest pole modulus {})",
                    zpk.spectral_radius()
                ),
            ));
        }
    }
    Ok(DobDesign {
        plant: plant.clone(),
        factors,
        q_f: DesignedFilter::new(q_f)?,
        q_d: DesignedFilter::new(q_d)?,
        f_y: DesignedFilter::new(f_y)?,
        f_u: DesignedFilter::new(f_u)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::zoh::{joint_module, zoh, ContinuousTf};

    const TS: f64 = 1e-3;

    fn default_joint() -> DiscretePlant {
        zoh(&joint_module(0.05, 0.02, 0.1, 100.0).unwrap(), TS).unwrap()
    }

    fn spec(order: usize, cutoff_hz: f64) -> DobSpec {
        DobSpec {
            q_filter_order: order,
            cutoff_hz,
            ..DobSpec::default()
        }
    }

    fn assert_poly_close(found: &Poly, expected: &Poly, tolerance: f64) {
        let scale = expected.max_abs_coeff().max(found.max_abs_coeff());
        let length = found.coeffs.len().max(expected.coeffs.len());
        for k in 0..length {
            let f = found.coeffs.get(k).copied().unwrap_or(0.0);
            let e = expected.coeffs.get(k).copied().unwrap_or(0.0);
            assert!(
                (f - e).abs() <= tolerance * scale,
                "{found:?} vs {expected:?}"
            );
        }
    }

    /// Transfer functions `f1` and `f2` are equal (cross-multiplied).
    fn assert_same_tf(f1: &TransferFunction, f2: &TransferFunction, tolerance: f64) {
        assert_poly_close(&(&f1.num * &f2.den), &(&f2.num * &f1.den), tolerance);
    }

    /// Round-off bound of `num(1)/den(1)` evaluated from coefficients.
    fn expanded_dc_tolerance(tf: &TransferFunction) -> f64 {
        let sum_abs = |p: &Poly| p.coeffs.iter().map(|c| c.abs()).sum::<f64>();
        let relative = |p: &Poly| sum_abs(p) / p.dc_gain().abs();
        1e-12_f64.max(8.0 * f64::EPSILON * (relative(&tf.num) + relative(&tf.den)))
    }

    /// Plants that exercise every branch of the factorisation.
    fn plants() -> Vec<(&'static str, DiscretePlant)> {
        let tf = |num: &[f64], den: &[f64]| ContinuousTf::new(num.to_vec(), den.to_vec()).unwrap();
        let mut plants = vec![("default joint", default_joint())];
        for (inertia, viscous, kt, n, ts) in [
            (0.01, 0.0, 0.05, 50.0, 1e-3),
            (0.5, 1.0, 0.2, 120.0, 1e-3),
            (0.05, 0.02, 0.1, 100.0, 1e-2),
            (2.0, 0.3, 0.08, 160.0, 5e-4),
        ] {
            plants.push((
                "joint grid",
                zoh(&joint_module(inertia, viscous, kt, n).unwrap(), ts).unwrap(),
            ));
        }
        // 1/s^3: sampling zeros at -3.73 (outside, mirrored) and -0.27 (inside
        // the radius but on the negative axis: DC-gain replacement).
        plants.push((
            "1/s^3",
            zoh(&tf(&[1.0], &[1.0, 0.0, 0.0, 0.0]), TS).unwrap(),
        ));
        // a zero at exp(-50 * 0.01) = 0.61: cancelable
        plants.push((
            "cancelable zero",
            zoh(&tf(&[1.0, 50.0], &[1.0, 11.0, 10.0, 0.0]), 1e-2).unwrap(),
        ));
        // non-minimum-phase continuous zero: exp(2 Ts) > 1, mirrored
        plants.push((
            "non-minimum phase",
            zoh(&tf(&[-1.0, 2.0], &[1.0, 9.0, 23.0, 15.0]), 1e-2).unwrap(),
        ));
        plants.push((
            "(s+2)/(s^3+3s^2+4s+1)",
            zoh(&tf(&[1.0, 2.0], &[1.0, 3.0, 4.0, 1.0]), TS).unwrap(),
        ));
        plants
    }

    #[test]
    fn default_joint_factorisation() {
        let factors = factor_numerator(&default_joint().num, DEFAULT_CANCELATION_RADIUS).unwrap();
        assert_eq!(factors.delay, 1);
        assert!(factors.cancelable.is_empty());
        assert!(factors.non_cancelable_outside.is_empty());
        // the ZOH zero, just inside z = -1
        assert_eq!(factors.non_cancelable_inside.len(), 1);
        let zero = factors.non_cancelable_inside[0];
        assert!(
            zero.re > -1.0 && zero.re < -0.999 && zero.im == 0.0,
            "{zero}"
        );
    }

    #[test]
    fn branches_of_the_factorisation_are_exercised() {
        let plants = plants();
        let factors = |name: &str| {
            let (_, plant) = plants.iter().find(|(n, _)| *n == name).unwrap();
            factor_numerator(&plant.num, DEFAULT_CANCELATION_RADIUS).unwrap()
        };
        let cubic = factors("1/s^3");
        assert_eq!(cubic.non_cancelable_outside.len(), 1);
        assert!((cubic.non_cancelable_outside[0].re + 2.0 + 3f64.sqrt()).abs() < 1e-9);
        assert_eq!(cubic.non_cancelable_inside.len(), 1);
        assert!(cubic.non_cancelable_inside[0].norm() < DEFAULT_CANCELATION_RADIUS);
        let cancel = factors("cancelable zero");
        assert_eq!(cancel.cancelable.len(), 1);
        // near exp(-50 Ts) = 0.61 (ZOH maps zeros only approximately)
        assert!((cancel.cancelable[0].re - (-0.5f64).exp()).abs() < 0.05);
        let nmp = factors("non-minimum phase");
        assert!(nmp.non_cancelable_outside.iter().any(|z| z.re > 1.0));
    }

    #[test]
    fn observer_filter_properties_hold_for_every_plant_and_setting() {
        for (name, plant) in plants() {
            let nyquist_half = 0.25 / plant.sample_time;
            for order in 1..=MAX_Q_FILTER_ORDER {
                for cutoff in [0.02, 0.1, 0.4].map(|f| f * nyquist_half) {
                    let design = design_dob(&plant, &spec(order, cutoff)).unwrap();
                    let what = format!("{name}, order {order}, cut-off {cutoff} Hz");
                    // B Q_d(1) = F_u(1) = 1: exactly (1e-12) in the factored
                    // form, and to the round-off of a coefficient sum in the
                    // expanded form (den(1) is a sum of O(1) terms cancelling
                    // to ~(2 pi f_c Ts)^n, so it carries ~eps / den(1)).
                    assert!((design.f_u.zpk.dc_gain() - 1.0).abs() < 1e-12, "{what}");
                    assert!((design.q_f.zpk.dc_gain() - 1.0).abs() < 1e-12, "{what}");
                    for filter in [&design.f_u, &design.q_f] {
                        let tolerance = expanded_dc_tolerance(&filter.tf);
                        assert!((filter.tf.dc_gain() - 1.0).abs() < tolerance, "{what}");
                    }
                    // F_y = Q_d A, F_u = Q_d B
                    let a = TransferFunction {
                        num: plant.den.clone(),
                        den: Poly::one(),
                    };
                    let b = TransferFunction {
                        num: plant.num.clone(),
                        den: Poly::one(),
                    };
                    let times = |x: &TransferFunction, y: &TransferFunction| TransferFunction {
                        num: &x.num * &y.num,
                        den: &x.den * &y.den,
                    };
                    assert_same_tf(&design.f_y.tf, &times(&design.q_d.tf, &a), 1e-10);
                    assert_same_tf(&design.f_u.tf, &times(&design.q_d.tf, &b), 1e-10);
                    // causal (monic denominators) and stable (poles of the
                    // expanded denominators, recomputed independently)
                    for filter in [&design.q_d, &design.f_y, &design.f_u] {
                        assert_eq!(filter.tf.den.coeffs[0], 1.0, "{what}");
                        for pole in filter.tf.poles().unwrap() {
                            assert!(pole.norm() < 1.0, "{what}: pole {pole}");
                        }
                    }
                    // F_u keeps the plant's delay: no algebraic loop
                    assert!(design.f_u.tf.num.leading_delay() >= 1, "{what}");
                    // |F_u| = |Q_f| * |B-_in / B-_in(1)| on the unit circle
                    // (the outside part is an exact all-pass)
                    let inside = Poly::from_roots(&design.factors.non_cancelable_inside).unwrap();
                    for f in [0.3, 1.0, 3.0].map(|x| x * cutoff) {
                        let expected = design
                            .q_f
                            .zpk
                            .frequency_response(f, plant.sample_time)
                            .norm()
                            * inside.frequency_response(f, plant.sample_time).norm()
                            / inside.dc_gain().abs();
                        let found = design
                            .f_u
                            .zpk
                            .frequency_response(f, plant.sample_time)
                            .norm();
                        assert!(
                            (found - expected).abs() < 1e-9 * expected.max(1e-9),
                            "{what}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn attenuation_at_three_times_the_cutoff() {
        // Default joint module, Ts = 1 ms, f_c = 20 Hz. Measured |F_u| at
        // 60 Hz: order 1: 0.307 (-10.3 dB), order 2: 0.106 (-19.5 dB),
        // order 3: 0.0351 (-29.1 dB), order 4: 0.0116 (-38.7 dB); no order
        // peaks above 1. So -20 dB at 3 f_c needs order >= 3; the default
        // order is 3.
        let plant = default_joint();
        let magnitudes: Vec<f64> = (1..=MAX_Q_FILTER_ORDER)
            .map(|order| {
                let design = design_dob(&plant, &spec(order, 20.0)).unwrap();
                design.f_u.zpk.frequency_response(60.0, TS).norm()
            })
            .collect();
        assert!(magnitudes[0] > 0.1 && magnitudes[1] > 0.1, "{magnitudes:?}");
        assert!(
            magnitudes[2] <= 0.1 && magnitudes[3] <= 0.1,
            "{magnitudes:?}"
        );
        let default = design_dob(&plant, &DobSpec::default()).unwrap();
        assert!(default.f_u.zpk.frequency_response(60.0, TS).norm() <= 0.1);
        // and -3 dB at the cut-off itself (the Butterworth definition; the
        // ZOH zero near -1 costs another 0.2 % at 20 Hz)
        for order in 1..=MAX_Q_FILTER_ORDER {
            let q_f = q_filter(order, 20.0, TS).unwrap();
            let magnitude = q_f.frequency_response(20.0, TS).norm();
            assert!(
                (magnitude - 0.5f64.sqrt()).abs() < 0.01,
                "order {order}: {magnitude}"
            );
        }
    }

    #[test]
    fn invalid_parameters_are_named() {
        let plant = default_joint();
        let err = |spec: DobSpec| design_dob(&plant, &spec).unwrap_err().parameter();
        assert_eq!(err(spec(0, 20.0)), Some("q_filter_order"));
        assert_eq!(err(spec(5, 20.0)), Some("q_filter_order"));
        assert_eq!(err(spec(2, 0.0)), Some("cutoff_hz"));
        assert_eq!(err(spec(2, -3.0)), Some("cutoff_hz"));
        assert_eq!(err(spec(2, f64::NAN)), Some("cutoff_hz"));
        assert_eq!(err(spec(2, 250.0)), Some("cutoff_hz"));
        for radius in [0.0, 1.5, f64::INFINITY] {
            let s = DobSpec {
                cancelation_radius: radius,
                ..DobSpec::default()
            };
            assert_eq!(err(s), Some("cancelation_radius"));
        }
        let mut no_delay = plant.clone();
        no_delay.num = Poly::new(vec![1.0, 0.5]);
        assert_eq!(
            design_dob(&no_delay, &DobSpec::default())
                .unwrap_err()
                .parameter(),
            Some("b")
        );
        let mut differentiator = plant.clone();
        differentiator.num = Poly::new(vec![0.0, 1.0, -1.0]);
        assert_eq!(
            design_dob(&differentiator, &DobSpec::default())
                .unwrap_err()
                .parameter(),
            Some("b")
        );
        let mut inconsistent = plant.clone();
        inconsistent.poles[0] = Complex::new(0.5, 0.0);
        assert_eq!(
            design_dob(&inconsistent, &DobSpec::default())
                .unwrap_err()
                .parameter(),
            Some("poles")
        );
        let mut bad_ts = plant.clone();
        bad_ts.sample_time = 0.0;
        assert_eq!(
            design_dob(&bad_ts, &DobSpec::default())
                .unwrap_err()
                .parameter(),
            Some("sample_time")
        );
    }
}
