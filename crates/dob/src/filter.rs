//! Allocation-free runtime realisation of discrete transfer functions.
//!
//! A [`Filter`] is a cascade of second-order sections (biquads in transposed
//! direct form II), built from the zeros and poles so that no polynomial of
//! degree above two is ever evaluated in direct form: the high-order direct
//! form's pole sensitivity grows with the pole clustering near `z = 1` that
//! every fast-sampled plant has.
//!
//! A filter holds its coefficients only; its signal memory is a [`FilterState`]
//! ([`FirState`] for a [`Fir`]), made by the filter at rest and passed to each
//! step, so that one design runs any number of states and a state can be
//! copied, saved and restored without the coefficients. All memory is
//! allocated when the state is made; a step only does arithmetic.

use clone_from::CloneFrom;
use nalgebra::Complex;

use crate::error::{DesignError, StateMismatch};
use crate::poly::{split_conjugate_pairs, TransferFunction, Zpk};

/// One second-order section
/// `(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`
/// in transposed direct form II; its two state variables are kept by the
/// [`FilterState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    /// Numerator `[b0, b1, b2]`.
    pub b: [f64; 3],
    /// Denominator `[a1, a2]` (`a0 = 1`).
    pub a: [f64; 2],
}

impl Biquad {
    #[inline]
    fn step(&self, state: &mut [f64; 2], x: f64) -> f64 {
        let y = self.b[0] * x + state[0];
        state[0] = self.b[1] * x - self.a[0] * y + state[1];
        state[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// A causal discrete filter: `gain * z^-delay * prod(sections)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    sections: Vec<Biquad>,
    gain: f64,
    delay: usize,
}

/// The signal memory of a [`Filter`]: the state variables of each section and
/// the delay line.
#[derive(Debug, CloneFrom, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FilterState {
    sections: Vec<[f64; 2]>,
    delay_line: Vec<f64>,
    delay_position: usize,
}

/// A root (or conjugate pair of roots) still to be placed into a section.
#[derive(Debug, Clone, Copy)]
enum Factor {
    Real(f64),
    Pair(Complex<f64>),
}

impl Factor {
    fn location(self) -> Complex<f64> {
        match self {
            Self::Real(r) => Complex::new(r, 0.0),
            Self::Pair(r) => r,
        }
    }

    /// The monic polynomial `(1 - r z^-1)` or `(1 - r z^-1)(1 - conj(r) z^-1)`.
    fn coefficients(self) -> [f64; 3] {
        match self {
            Self::Real(r) => [1.0, -r, 0.0],
            Self::Pair(r) => [1.0, -2.0 * r.re, r.norm_sqr()],
        }
    }
}

fn factors(roots: &[Complex<f64>]) -> Result<Vec<Factor>, DesignError> {
    let (reals, pairs) = split_conjugate_pairs(roots)?;
    Ok(pairs
        .into_iter()
        .map(Factor::Pair)
        .chain(reals.into_iter().map(Factor::Real))
        .collect())
}

/// Removes and returns the factor of `pool` nearest to `target`, preferring
/// real factors if `real_only`.
fn take_nearest(pool: &mut Vec<Factor>, target: Complex<f64>, real_only: bool) -> Option<Factor> {
    let index = pool
        .iter()
        .enumerate()
        .filter(|(_, f)| !real_only || matches!(f, Factor::Real(_)))
        .min_by(|(_, a), (_, b)| {
            (a.location() - target)
                .norm()
                .total_cmp(&(b.location() - target).norm())
        })
        .map(|(k, _)| k)?;
    Some(pool.swap_remove(index))
}

fn multiply(first: [f64; 3], second: [f64; 3]) -> [f64; 3] {
    // Only used for two first-order factors, so the product has degree <= 2.
    [
        first[0] * second[0],
        first[0] * second[1] + first[1] * second[0],
        first[0] * second[2] + first[1] * second[1] + first[2] * second[0],
    ]
}

/// Up to two zeros for a section whose (first) pole is at `target`: the
/// nearest zero factor, completed by the nearest real zero if it was real.
fn zeros_for_section(zeros: &mut Vec<Factor>, target: Complex<f64>) -> [f64; 3] {
    match take_nearest(zeros, target, false) {
        None => [1.0, 0.0, 0.0],
        Some(pair @ Factor::Pair(_)) => pair.coefficients(),
        Some(first @ Factor::Real(_)) => match take_nearest(zeros, target, true) {
            Some(second) => multiply(first.coefficients(), second.coefficients()),
            None => first.coefficients(),
        },
    }
}

impl Filter {
    /// Realises `zpk` as a cascade of second-order sections.
    ///
    /// Pairing (as scipy's `zpk2sos` with `pairing='nearest'`): poles are
    /// taken closest-to-the-unit-circle first, each with its nearest zeros,
    /// so that the sections with the sharpest resonances are damped by the
    /// zeros next to them and no section has an excessive gain.
    pub fn from_zpk(zpk: &Zpk) -> Result<Self, DesignError> {
        if !zpk.gain.is_finite() {
            return Err(DesignError::invalid("gain", "must be finite"));
        }
        let mut poles = factors(&zpk.poles)?;
        let mut zeros = factors(&zpk.zeros)?;
        let mut sections = Vec::with_capacity(zpk.poles.len().max(zpk.zeros.len()) / 2 + 1);
        while !poles.is_empty() {
            let closest = poles
                .iter()
                .enumerate()
                .min_by(|(_, a), (_, b)| {
                    (a.location().norm() - 1.0)
                        .abs()
                        .total_cmp(&(b.location().norm() - 1.0).abs())
                })
                .map(|(k, _)| k)
                .unwrap_or(0);
            let first = poles.swap_remove(closest);
            let target = first.location();
            let den = match first {
                Factor::Pair(_) => first.coefficients(),
                Factor::Real(_) => match take_nearest(&mut poles, target, true) {
                    Some(second) => multiply(first.coefficients(), second.coefficients()),
                    None => first.coefficients(),
                },
            };
            let num = zeros_for_section(&mut zeros, target);
            sections.push(Biquad {
                b: num,
                a: [den[1], den[2]],
            });
        }
        while !zeros.is_empty() {
            let target = zeros[0].location();
            let num = zeros_for_section(&mut zeros, target);
            sections.push(Biquad {
                b: num,
                a: [0.0, 0.0],
            });
        }
        if sections
            .iter()
            .any(|s| s.b.iter().chain(&s.a).any(|c| !c.is_finite()))
        {
            return Err(DesignError::invalid(
                "zpk",
                "zeros and poles must be finite",
            ));
        }
        Ok(Self {
            sections,
            gain: zpk.gain,
            delay: zpk.delay,
        })
    }

    /// Realises `tf` (its denominator must have `den[0] != 0`, i.e. be
    /// causal) by computing its zeros and poles; prefer
    /// [`Filter::from_zpk`] when the factors are known, since multiple roots
    /// are only recovered to `eps^(1/m)` (see [`crate::roots`]).
    pub fn from_tf(tf: &TransferFunction) -> Result<Self, DesignError> {
        if !tf.num.is_finite() || !tf.den.is_finite() {
            return Err(DesignError::invalid("tf", "coefficients must be finite"));
        }
        let lead = tf.den.coeff(0);
        if lead == 0.0 {
            return Err(DesignError::invalid(
                "den",
                "den[0] must be non-zero for a causal filter",
            ));
        }
        if tf.num.is_zero() {
            return Self::from_zpk(&Zpk {
                zeros: Vec::new(),
                poles: tf.den.roots()?,
                gain: 0.0,
                delay: 0,
            });
        }
        let delay = tf.num.leading_delay();
        Self::from_zpk(&Zpk {
            zeros: tf.num.roots()?,
            poles: tf.den.roots()?,
            gain: tf.num.coeffs[delay] / lead,
            delay,
        })
    }

    /// The memory of the filter at rest (as if the input had always been 0).
    pub fn rest(&self) -> FilterState {
        FilterState {
            sections: vec![[0.0; 2]; self.sections.len()],
            delay_line: vec![0.0; self.delay],
            delay_position: 0,
        }
    }

    /// One sample: feeds `x`, returns the output.
    pub fn step(&self, state: &mut FilterState, x: f64) -> f64 {
        let mut signal = x;
        if !state.delay_line.is_empty() {
            let delayed = state.delay_line[state.delay_position];
            state.delay_line[state.delay_position] = signal;
            state.delay_position = (state.delay_position + 1) % state.delay_line.len();
            signal = delayed;
        }
        for (section, memory) in self.sections.iter().zip(&mut state.sections) {
            signal = section.step(memory, signal);
        }
        // The gain goes last so that the section states are scaled like the
        // input, whatever the (possibly large) overall gain.
        self.gain * signal
    }

    /// Whether `state`, given from outside, is a memory of this filter: one
    /// state per section, a delay line of the delay's length and a position
    /// on it.
    pub fn check_state(&self, state: &FilterState) -> Result<(), StateMismatch> {
        if state.sections.len() != self.sections.len() {
            return Err(StateMismatch::new(
                "sections",
                format!(
                    "the states of {} second-order sections, the filter has {}",
                    state.sections.len(),
                    self.sections.len()
                ),
            ));
        }
        if state.delay_line.len() != self.delay {
            return Err(StateMismatch::new(
                "delay_line",
                format!(
                    "{} values, the filter's delay is {} samples",
                    state.delay_line.len(),
                    self.delay
                ),
            ));
        }
        let position_ok = if state.delay_line.is_empty() {
            state.delay_position == 0
        } else {
            state.delay_position < state.delay_line.len()
        };
        if !position_ok {
            return Err(StateMismatch::new(
                "delay_position",
                format!(
                    "{} is outside the delay line of {}",
                    state.delay_position,
                    state.delay_line.len()
                ),
            ));
        }
        Ok(())
    }

    /// Sets `state` to the steady state for the constant input `x` (as if
    /// `x` had always been applied), so that a filter started on a non-zero
    /// signal shows no start-up transient. A section with a pole at `z = 1`
    /// has no steady state; the cascade is then left at zero from it on.
    pub fn settle(&self, state: &mut FilterState, x: f64) {
        state.delay_line.fill(x);
        state.delay_position = 0;
        let mut input = x;
        let mut settled = true;
        for (section, memory) in self.sections.iter().zip(&mut state.sections) {
            let den_dc = 1.0 + section.a[0] + section.a[1];
            if !settled || den_dc == 0.0 || !input.is_finite() {
                settled = false;
                *memory = [0.0; 2];
                continue;
            }
            let output = (section.b[0] + section.b[1] + section.b[2]) / den_dc * input;
            // TDF-II at rest: y = b0 x + s0, s0 = b1 x - a1 y + s1,
            // s1 = b2 x - a2 y.
            *memory = [
                output - section.b[0] * input,
                section.b[2] * input - section.a[1] * output,
            ];
            input = output;
        }
    }

    /// The second-order sections, input side first.
    pub fn sections(&self) -> &[Biquad] {
        &self.sections
    }

    /// The overall gain applied after the sections.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// The pure delay in samples.
    pub fn delay(&self) -> usize {
        self.delay
    }
}

impl FilterState {
    /// Zeroes all state (as if the input had always been 0).
    pub fn reset(&mut self) {
        self.sections.fill([0.0; 2]);
        self.delay_line.fill(0.0);
        self.delay_position = 0;
    }

    /// Whether every state variable is finite.
    pub fn is_finite(&self) -> bool {
        self.sections
            .iter()
            .all(|s| s.iter().all(|v| v.is_finite()))
            && self.delay_line.iter().all(|v| v.is_finite())
    }
}

/// A finite-impulse-response filter `sum_k coeffs[k] x(n - k)`. Direct form
/// is safe here: without feedback there is no pole to be sensitive.
#[derive(Debug, Clone, PartialEq)]
pub struct Fir {
    coeffs: Vec<f64>,
}

/// The signal memory of a [`Fir`]: its last inputs, newest first.
#[derive(Debug, CloneFrom, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FirState {
    history: Vec<f64>,
}

impl Fir {
    /// A FIR filter with these taps (`coeffs[k]` multiplies `z^-k`).
    pub fn new(coeffs: &[f64]) -> Self {
        let coeffs = if coeffs.is_empty() {
            vec![0.0]
        } else {
            coeffs.to_vec()
        };
        Self { coeffs }
    }

    /// The memory of the filter at rest: a history of zeros, one per tap.
    pub fn rest(&self) -> FirState {
        FirState {
            history: vec![0.0; self.coeffs.len()],
        }
    }

    /// One sample: feeds `x`, returns the output.
    pub fn step(&self, state: &mut FirState, x: f64) -> f64 {
        state.history.rotate_right(1);
        state.history[0] = x;
        self.coeffs
            .iter()
            .zip(&state.history)
            .map(|(c, h)| c * h)
            .sum()
    }

    /// Whether `state`, given from outside, is a memory of this filter: a
    /// history as long as the taps.
    pub fn check_state(&self, state: &FirState) -> Result<(), StateMismatch> {
        if state.history.len() != self.coeffs.len() {
            return Err(StateMismatch::new(
                "history",
                format!(
                    "{} values for {} taps",
                    state.history.len(),
                    self.coeffs.len()
                ),
            ));
        }
        Ok(())
    }
}

impl FirState {
    /// Zeroes the history.
    pub fn reset(&mut self) {
        self.history.fill(0.0);
    }

    /// Fills the history with `x`, as if `x` had always been the input.
    pub fn settle(&mut self, x: f64) {
        self.history.fill(x);
    }

    /// Whether the history is finite.
    pub fn is_finite(&self) -> bool {
        self.history.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::Poly;

    fn c(re: f64, im: f64) -> Complex<f64> {
        Complex::new(re, im)
    }

    /// Reference: the difference equation in direct form.
    fn direct_form(tf: &TransferFunction, input: &[f64]) -> Vec<f64> {
        let b = &tf.num.coeffs;
        let a = &tf.den.coeffs;
        let mut output: Vec<f64> = Vec::with_capacity(input.len());
        for n in 0..input.len() {
            let mut y: f64 = (0..b.len())
                .filter(|&k| k <= n)
                .map(|k| b[k] * input[n - k])
                .sum();
            y -= (1..a.len())
                .filter(|&k| k <= n)
                .map(|k| a[k] * output[n - k])
                .sum::<f64>();
            output.push(y / a[0]);
        }
        output
    }

    /// Deterministic pseudo-random input in [-1, 1).
    fn noise(length: usize, seed: u64) -> Vec<f64> {
        let mut state = seed;
        (0..length)
            .map(|_| {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
            })
            .collect()
    }

    fn cases() -> Vec<Zpk> {
        vec![
            Zpk {
                zeros: vec![c(-1.0, 0.0)],
                poles: vec![c(0.9, 0.0)],
                gain: 0.05,
                delay: 0,
            },
            Zpk {
                zeros: vec![c(-1.0, 0.0), c(-1.0, 0.0)],
                poles: vec![c(0.9, 0.1), c(0.9, -0.1)],
                gain: 0.01,
                delay: 1,
            },
            Zpk {
                zeros: vec![c(0.5, 0.5), c(0.5, -0.5), c(-0.3, 0.0)],
                poles: vec![c(0.8, 0.3), c(0.8, -0.3), c(0.6, 0.0), c(-0.2, 0.0)],
                gain: 2.0,
                delay: 2,
            },
            // more zeros than poles, and an integrator-like pole close to 1
            Zpk {
                zeros: vec![c(1.0, 0.0), c(0.99, 0.0), c(-1.0, 0.0)],
                poles: vec![c(0.999, 0.0)],
                gain: 3.0,
                delay: 0,
            },
        ]
    }

    #[test]
    fn matches_direct_form_for_low_orders() {
        for (k, zpk) in cases().iter().enumerate() {
            let tf = zpk.to_tf().unwrap();
            let input = noise(400, k as u64 + 1);
            let expected = direct_form(&tf, &input);
            let filter = Filter::from_zpk(zpk).unwrap();
            let mut state = filter.rest();
            let found: Vec<f64> = input.iter().map(|&x| filter.step(&mut state, x)).collect();
            let scale = expected.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (f, e) in found.iter().zip(&expected) {
                assert!((f - e).abs() <= 1e-12 * scale, "case {k}: {f} vs {e}");
            }
            // from_tf (re-rooting) realises the same filter
            let again = Filter::from_tf(&tf).unwrap();
            let mut state = again.rest();
            let found_again: Vec<f64> = input.iter().map(|&x| again.step(&mut state, x)).collect();
            for (f, e) in found_again.iter().zip(&expected) {
                assert!((f - e).abs() <= 1e-10 * scale, "case {k}: {f} vs {e}");
            }
        }
    }

    #[test]
    fn steady_state_sinusoid_matches_frequency_response() {
        let sample_time = 1e-3;
        for zpk in cases().into_iter().filter(|z| z.spectral_radius() < 0.99) {
            for frequency in [3.0, 40.0, 170.0] {
                let response = zpk.frequency_response(frequency, sample_time);
                let filter = Filter::from_zpk(&zpk).unwrap();
                let mut state = filter.rest();
                let omega = 2.0 * std::f64::consts::PI * frequency * sample_time;
                let mut worst: f64 = 0.0;
                for n in 0..3000 {
                    let y = filter.step(&mut state, (omega * n as f64).cos());
                    if n >= 2000 {
                        let expected = (response * Complex::from_polar(1.0, omega * n as f64)).re;
                        worst = worst.max((y - expected).abs());
                    }
                }
                assert!(
                    worst < 1e-9 * response.norm().max(1e-3),
                    "{zpk:?} at {frequency} Hz"
                );
            }
        }
    }

    #[test]
    fn sections_have_at_most_two_poles_and_zeros_and_reset_clears_state() {
        let zpk = &cases()[2];
        let filter = Filter::from_zpk(zpk).unwrap();
        assert_eq!(filter.sections().len(), 2);
        assert_eq!(filter.delay(), 2);
        let mut state = filter.rest();
        let first: Vec<f64> = (0..20).map(|n| filter.step(&mut state, n as f64)).collect();
        state.reset();
        assert_eq!(state, filter.rest());
        let second: Vec<f64> = (0..20).map(|n| filter.step(&mut state, n as f64)).collect();
        assert_eq!(first, second);
        assert!(state.is_finite());
    }

    #[test]
    fn settle_starts_in_the_steady_state() {
        for zpk in cases().into_iter().filter(|z| z.spectral_radius() < 1.0) {
            let filter = Filter::from_zpk(&zpk).unwrap();
            let mut state = filter.rest();
            filter.settle(&mut state, 2.5);
            let expected = zpk.dc_gain() * 2.5;
            for _ in 0..50 {
                let y = filter.step(&mut state, 2.5);
                assert!(
                    (y - expected).abs() < 1e-12 * expected.abs().max(1.0),
                    "{y} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn invalid_filters_are_errors() {
        let unpaired = Zpk {
            zeros: vec![],
            poles: vec![c(0.5, 0.5)],
            gain: 1.0,
            delay: 0,
        };
        assert!(Filter::from_zpk(&unpaired).is_err());
        let acausal = TransferFunction {
            num: Poly::one(),
            den: Poly::new(vec![0.0, 1.0]),
        };
        assert_eq!(
            Filter::from_tf(&acausal).unwrap_err().parameter(),
            Some("den")
        );
        let bad_gain = Zpk {
            gain: f64::NAN,
            ..unpaired
        };
        assert!(Filter::from_zpk(&bad_gain).is_err());
    }

    #[test]
    fn a_state_of_another_shape_is_named() {
        let filter = Filter::from_zpk(&cases()[2]).unwrap();
        assert_eq!(filter.check_state(&filter.rest()), Ok(()));
        let field = |edit: fn(&mut FilterState)| {
            let mut state = filter.rest();
            edit(&mut state);
            filter.check_state(&state).unwrap_err().field
        };
        assert_eq!(field(|s| s.sections.push([0.0; 2])), "sections");
        assert_eq!(
            field(|s| {
                s.delay_line.pop();
            }),
            "delay_line"
        );
        assert_eq!(field(|s| s.delay_position = 2), "delay_position");
        let fir = Fir::new(&[1.0, 2.0]);
        let mut state = fir.rest();
        state.history.push(0.0);
        assert_eq!(fir.check_state(&state).unwrap_err().field, "history");
    }

    #[test]
    fn fir_is_a_convolution() {
        let fir = Fir::new(&[1.0, -2.0, 0.5]);
        let mut state = fir.rest();
        let out: Vec<f64> = [1.0, 0.0, 0.0, 0.0, 2.0]
            .iter()
            .map(|&x| fir.step(&mut state, x))
            .collect();
        assert_eq!(out, vec![1.0, -2.0, 0.5, 0.0, 2.0]);
        state.reset();
        assert_eq!(fir.step(&mut state, 3.0), 3.0);
    }
}
