//! The roll-off of the outer law's velocity feedback.
//!
//! The adaptive law and the PID feed the measured link-side rates back with a gain of
//! (Lambda M + E), about 23 M_ii on lab9. The wrist's gears put modes at 75-81 Hz, where a
//! sampled loop with one or two samples of delay has no phase left: fed back unfiltered, the
//! rates ring there (a limit cycle of the wrist torques under Gauss-Seidel, which grows
//! with a Jacobi master's extra sample). A second-order Butterworth low-pass on the rates of
//! the joints that need it keeps the law's gain at those modes below the loop's, and costs
//! only a little phase at the law's own crossover (a few hertz).
//!
//! Each joint's filter is the bilinear transform of the analogue Butterworth section with
//! its cutoff prewarped, so the digital filter's gain is exactly 1/sqrt(2) at the cutoff
//! for any step (the same coefficients as `scipy.signal.butter(2, f_c, fs=1/h)`). The
//! coefficients follow the step the master takes, which a master may change.

use rigid_arm::{JointVector, JOINTS};
use serde::{Deserialize, Serialize};

/// Steps within this relative difference are the same step: a master that computes its
/// step from accumulated or integer-nanosecond time (libcosim) changes the last bits of
/// every step, and retuning then would reset the filter's state at every step.
const SAME_STEP: f64 = 1e-9;

/// The coefficients of a second-order section in transposed direct form II (the default,
/// all zero, is the filter of a joint without cutoff or not yet stepped).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Section {
    b: [f64; 3],
    a: [f64; 2],
}

impl Section {
    /// The Butterworth low-pass at `cutoff` Hz for sampling step `step` s
    /// (0 < cutoff < 1 / (2 step)).
    fn butterworth(cutoff: f64, step: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff * step).tan();
        let norm = 1.0 / (1.0 + std::f64::consts::SQRT_2 * k + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [
                2.0 * (k * k - 1.0) * norm,
                (1.0 - std::f64::consts::SQRT_2 * k + k * k) * norm,
            ],
        }
    }

    fn step(&self, memory: &mut [f64; 2], x: f64) -> f64 {
        let y = self.b[0] * x + memory[0];
        memory[0] = self.b[1] * x - self.a[0] * y + memory[1];
        memory[1] = self.b[2] * x - self.a[1] * y;
        y
    }

    /// The memory of an input held at `x` for ever (the section's DC gain is one).
    fn settle(&self, x: f64) -> [f64; 2] {
        [x * (1.0 - self.b[0]), x * (self.b[2] - self.a[1])]
    }
}

/// A cutoff the filter cannot have: joint `joint` (1-based) and why.
#[derive(Clone, Debug, PartialEq)]
pub struct CutoffError {
    pub joint: usize,
    pub reason: String,
}

impl std::fmt::Display for CutoffError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "joint {}: {}", self.joint, self.reason)
    }
}

/// The filter's design: per joint a low-pass on the measured rates, or none (cutoff 0).
/// What it filters with is a [`FilterState`], the caller's to keep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VelocityFilter {
    /// Hz; 0: the joint's rate is used as measured.
    cutoff: [f64; JOINTS],
}

/// The filter's signals: the step it is tuned for and each section's memory. The sections'
/// coefficients are not kept: they are a function of the cutoffs and `step`, computed
/// again where they are used, so that no state can hold coefficients of another design.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterState {
    /// The step the sections are tuned for (0: not yet stepped).
    step: f64,
    /// Per joint; unused for a joint with cutoff 0.
    memory: [[f64; 2]; JOINTS],
    output: [f64; JOINTS],
}

impl FilterState {
    /// The last output.
    pub fn output(&self) -> JointVector {
        JointVector::from(self.output)
    }
}

impl VelocityFilter {
    /// The filter with cutoffs `cutoff` (Hz, each finite and >= 0; 0: no filter). An error
    /// names the 1-based joint of a cutoff that is not one.
    pub fn new(cutoff: [f64; JOINTS]) -> Result<Self, CutoffError> {
        if let Some(j) = cutoff.iter().position(|f| !(f.is_finite() && *f >= 0.0)) {
            return Err(CutoffError {
                joint: j + 1,
                reason: format!(
                    "the cutoff {} Hz must be finite and >= 0 (0: no filter)",
                    cutoff[j]
                ),
            });
        }
        Ok(Self { cutoff })
    }

    /// The filter at rest, not yet stepped.
    pub fn at_rest(&self) -> FilterState {
        FilterState {
            step: 0.0,
            memory: [[0.0; 2]; JOINTS],
            output: [0.0; JOINTS],
        }
    }

    /// Joint `joint`'s section when tuned for `step`.
    fn section(&self, joint: usize, step: f64) -> Section {
        if self.cutoff[joint] > 0.0 && step != 0.0 {
            Section::butterworth(self.cutoff[joint], step)
        } else {
            Section::default()
        }
    }

    /// `state` as if `rates` had been measured for ever; returns them.
    pub fn settle(&self, state: &mut FilterState, rates: &JointVector) -> JointVector {
        for (i, x) in rates.iter().enumerate() {
            state.memory[i] = self.section(i, state.step).settle(*x);
        }
        state.output = std::array::from_fn(|i| rates[i]);
        *rates
    }

    /// Filters one sample `rates` taken `step` s (> 0) after the last. An error if a
    /// cutoff is not below the sampling's Nyquist frequency 1 / (2 step); `state` is then
    /// unchanged.
    pub fn step(
        &self,
        state: &mut FilterState,
        rates: &JointVector,
        step: f64,
    ) -> Result<JointVector, CutoffError> {
        let same_step = (step - state.step).abs() <= SAME_STEP * state.step;
        if !same_step {
            let nyquist = 0.5 / step;
            if let Some(j) = self.cutoff.iter().position(|f| *f >= nyquist) {
                return Err(CutoffError {
                    joint: j + 1,
                    reason: format!(
                        "the cutoff {} Hz is not below half the sampling rate of the communication step {step} s ({nyquist} Hz)",
                        self.cutoff[j]
                    ),
                });
            }
            self.retune(state, step);
        }
        for i in 0..JOINTS {
            state.output[i] = if self.cutoff[i] > 0.0 {
                self.section(i, state.step)
                    .step(&mut state.memory[i], rates[i])
            } else {
                rates[i]
            };
        }
        Ok(JointVector::from(state.output))
    }

    /// Tuned for `step`, the memory set to the held output: a change of step starts the
    /// filter in steady state at its last output, without a jump.
    fn retune(&self, state: &mut FilterState, step: f64) {
        for i in 0..JOINTS {
            if self.cutoff[i] > 0.0 {
                state.memory[i] =
                    Section::butterworth(self.cutoff[i], step).settle(state.output[i]);
            }
        }
        state.step = step;
    }

    /// Whether `state`, given from outside (a restored FMU state), is one of this filter: a
    /// step that is one (0: not yet stepped) for which every cutoff is below Nyquist. The
    /// error names the field.
    pub fn check_state(&self, state: &FilterState) -> Result<(), String> {
        if !(state.step.is_finite() && state.step >= 0.0) {
            return Err(format!("step = {:?} is not a step size", state.step));
        }
        if state.step == 0.0 {
            return Ok(());
        }
        if let Some(j) = self.cutoff.iter().position(|&f| f >= 0.5 / state.step) {
            return Err(format!(
                "step = {} s, for which joint {}'s cutoff {} Hz is not below Nyquist",
                state.step,
                j + 1,
                self.cutoff[j]
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Cutoffs of the first two joints, the others unfiltered.
    fn cutoffs(first: f64, second: f64) -> [f64; JOINTS] {
        let mut c = [0.0; JOINTS];
        c[0] = first;
        c[1] = second;
        c
    }

    fn rates(first: f64, second: f64) -> JointVector {
        JointVector::from_fn(|i, _| [first, second].get(i).copied().unwrap_or(0.0))
    }

    /// The amplitude of the steady-state response to a sine at `f` Hz sampled every `h`:
    /// the least-squares fit of a sine and a cosine to the last of four seconds.
    fn gain(cutoff: f64, f: f64, h: f64) -> f64 {
        let filter = VelocityFilter::new(cutoffs(cutoff, 0.0)).unwrap();
        let mut state = filter.at_rest();
        let n = (4.0 / h).round() as usize;
        let (mut ss, mut cc, mut sc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 0..n {
            let phase = 2.0 * PI * f * k as f64 * h;
            let x = phase.sin();
            let y = filter.step(&mut state, &rates(x, x), h).unwrap();
            assert_eq!(y[1], x, "a joint with cutoff 0 is not filtered");
            if k >= 3 * n / 4 {
                let (s, c) = (phase.sin(), phase.cos());
                ss += s * s;
                cc += c * c;
                sc += s * c;
                ys += y[0] * s;
                yc += y[0] * c;
            }
        }
        let det = ss * cc - sc * sc;
        let (a, b) = ((ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det);
        a.hypot(b)
    }

    /// The bilinear transform's exact gain: the analogue Butterworth's at the prewarped
    /// frequency.
    fn exact(cutoff: f64, f: f64, h: f64) -> f64 {
        let warp = |f: f64| (PI * f * h).tan();
        1.0 / (1.0 + (warp(f) / warp(cutoff)).powi(4)).sqrt()
    }

    #[test]
    fn the_gain_is_the_butterworths_at_the_prewarped_frequency() {
        for (cutoff, h) in [(10.0, 1e-3), (10.0, 2e-3), (10.0, 5e-4), (40.0, 1e-3)] {
            for f in [1.0, 3.0, 10.0, 30.0, 80.0] {
                let (measured, expected) = (gain(cutoff, f, h), exact(cutoff, f, h));
                assert!(
                    (measured - expected).abs() <= 1e-9 * expected,
                    "cutoff {cutoff} Hz, h {h}: gain at {f} Hz {measured} vs {expected}"
                );
            }
            assert!((exact(cutoff, cutoff, h) - 0.5f64.sqrt()).abs() < 1e-15);
        }
    }

    #[test]
    fn a_settled_filter_passes_a_constant_rate_unchanged() {
        let filter = VelocityFilter::new(cutoffs(10.0, 20.0)).unwrap();
        let mut state = filter.at_rest();
        let held = rates(0.3, -1.5);
        filter
            .step(&mut state, &JointVector::zeros(), 1e-3)
            .unwrap();
        filter.settle(&mut state, &held);
        for _ in 0..100 {
            let y = filter.step(&mut state, &held, 1e-3).unwrap();
            assert!((y - held).abs().max() < 1e-12 * held.abs().max(), "{y}");
        }
        // a change of step starts from the output, without a jump
        let y = filter.step(&mut state, &held, 2e-3).unwrap();
        assert!((y - held).abs().max() < 1e-12 * held.abs().max(), "{y}");
    }

    /// A master's step that differs from the last in its last bits (libcosim's integer
    /// nanoseconds, accumulated time) is the same step: the filter runs on as if it were
    /// exact, where a retune would reset its state at every step.
    #[test]
    fn a_step_off_by_rounding_filters_as_the_exact_step() {
        let filter = VelocityFilter::new(cutoffs(10.0, 0.0)).unwrap();
        let mut exact = filter.at_rest();
        let mut rounded = exact;
        let h = 1e-3;
        let mut worst: f64 = 0.0;
        for k in 0..500 {
            let x = rates((2.0 * PI * 30.0 * k as f64 * h).sin(), 0.0);
            let jitter = if k % 2 == 0 {
                1.0 + 2e-16 * k as f64
            } else {
                1.0 - 3e-13
            };
            let a = filter.step(&mut exact, &x, h).unwrap();
            let b = filter.step(&mut rounded, &x, h * jitter).unwrap();
            worst = worst.max((a - b).abs().max());
        }
        assert!(worst < 1e-12, "{worst}");
    }

    #[test]
    fn a_cutoff_at_or_beyond_nyquist_is_refused_and_changes_nothing() {
        let filter = VelocityFilter::new(cutoffs(0.0, 300.0)).unwrap();
        let mut state = filter.at_rest();
        filter.step(&mut state, &rates(0.5, 0.5), 1e-3).unwrap();
        let before = state;
        let e = filter.step(&mut state, &rates(1.0, 1.0), 2e-3).unwrap_err();
        assert_eq!(e.joint, 2);
        assert!(e.reason.contains("250 Hz"), "{e}");
        assert_eq!(state, before);
        assert!(filter.step(&mut state, &rates(1.0, 1.0), 1e-3).is_ok());
        let e = VelocityFilter::new(cutoffs(f64::NAN, 1.0)).unwrap_err();
        assert_eq!(e.joint, 1);
        assert!(VelocityFilter::new(cutoffs(-1.0, 1.0)).is_err());
    }

    #[test]
    fn a_state_is_one_of_the_filter_for_a_step_it_can_sample() {
        let filter = VelocityFilter::new(cutoffs(0.0, 300.0)).unwrap();
        let mut state = filter.at_rest();
        filter.check_state(&state).unwrap();
        filter.step(&mut state, &rates(1.0, 1.0), 1e-3).unwrap();
        filter.check_state(&state).unwrap();
        // Tuned for 2 ms, the 300 Hz section would be beyond Nyquist (250 Hz).
        state.step = 2e-3;
        let e = filter.check_state(&state).unwrap_err();
        assert!(e.contains("joint 2") && e.contains("300 Hz"), "{e}");
        state.step = -1e-3;
        assert!(filter
            .check_state(&state)
            .unwrap_err()
            .starts_with("step = "));
    }
}
