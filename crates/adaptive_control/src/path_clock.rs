//! A clock that reads a joint path given as a function of time (a network's joint path of
//! the task, `nn_adaptive`) at its own time τ, whose rate s = dτ/dt starts at rest and is
//! changed only as fast as the joints' acceleration bounds allow. A task that starts at
//! full speed from rest then asks the drives for the accelerations they can give, as the
//! online IK's bound does for the IK's reference (`reference::ReferenceParameters::
//! max_acceleration`): the path's points are kept, and the reference runs along them late
//! at first and catches up with the task's time.
//!
//! Along the path p(τ), with p' and p'' its derivatives at the nominal pace (τ = t), the
//! reference is q = p(τ), q̇ = p' s and q̈ = p'' s² + p' ṡ. The rate aims at
//! s* = 1 + k (t − τ), the task's pace plus a first-order catch-up of the lag at the rate
//! k (the IK's gain on the end-effector error), and within [0, [`LARGEST_RATE`]]; its
//! change ṡ is the one that reaches s* over the step, cut to the interval in which every
//! bounded joint's rate changes over the step by no more than its bound allows (to second
//! order in the step), as the IK's rates do. That interval is never empty where the
//! path's curvature at the largest rate, |p''| [`LARGEST_RATE`]², is within the bounds (a
//! task's path at a pace the drives can follow); where it is not, s* is also kept below
//! the pace at which the curvature alone takes a joint's bound, and a rate reached before
//! the curvature grew gets the change that exceeds the bounds least.

use rigid_arm::JointVector;
use serde::{Deserialize, Serialize};

/// The fastest the clock runs, in the task's time per time: while it catches up, the
/// reference moves along the path at up to twice the task's pace.
pub const LARGEST_RATE: f64 = 2.0;

/// The clock's signals (the FMU keeps them in its state).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathClock {
    /// τ, s: where along the path (in the path's own time) the reference is.
    pub time: f64,
    /// s = dτ/dt.
    pub rate: f64,
    /// ṡ over the step that starts now, 1/s (chosen by [`PathClock::rate_change`]).
    pub rate_change: f64,
}

impl PathClock {
    /// At the path's start, at rest.
    pub fn at_rest() -> Self {
        PathClock {
            time: 0.0,
            rate: 0.0,
            rate_change: 0.0,
        }
    }

    /// Whether restored signals are ones the clock can have: finite, τ not negative, s
    /// within [0, [`LARGEST_RATE`]].
    pub fn check(&self) -> Result<(), String> {
        if !(self.time.is_finite() && self.time >= 0.0) {
            return Err(format!(
                "time = {} must be finite and not negative",
                self.time
            ));
        }
        if !(self.rate.is_finite() && (0.0..=LARGEST_RATE).contains(&self.rate)) {
            return Err(format!(
                "rate = {} must be within [0, {LARGEST_RATE}]",
                self.rate
            ));
        }
        if !self.rate_change.is_finite() {
            return Err(format!("rate_change = {} must be finite", self.rate_change));
        }
        Ok(())
    }

    /// Chooses ṡ for the step of `step` seconds (`None`: an instant, at initialisation,
    /// where the rate turns towards its aim as fast as the bounds allow) from the task's
    /// time `task_time`, the catch-up rate `catch_up` (1/s), the path's rate `path_rate`
    /// (p') and acceleration `path_acceleration` (p'') at τ, and the joints' bounds
    /// `bound` (rad/s², 0: none).
    pub fn rate_change(
        &mut self,
        task_time: f64,
        catch_up: f64,
        path_rate: &JointVector,
        path_acceleration: &JointVector,
        bound: &JointVector,
        step: Option<f64>,
    ) {
        let bounded = || {
            (0..bound.len())
                .filter(|&i| bound[i] > 0.0)
                .map(|i| (bound[i], path_rate[i], path_acceleration[i]))
        };
        // No faster than the pace at which the path's own curvature, p'' s², takes a
        // joint's whole bound: beyond it no change of the rate keeps that joint within.
        let curvature_pace = bounded()
            .filter(|(_, _, d2)| *d2 != 0.0)
            .map(|(a, _, d2)| (a / d2.abs()).sqrt())
            .fold(LARGEST_RATE, f64::min);
        let aim = (1.0 + catch_up * (task_time - self.time)).clamp(0.0, curvature_pace);
        let s2 = self.rate * self.rate;
        // The reference's rate changes over the step by h (p'' s̄² + p' ṡ) to second order,
        // s̄ = s + ṡ h / 2 the step's mean rate: ṡ keeps joint i within its bound where
        // −a ≤ p'' s² + (p' + p'' s h) ṡ ≤ a, as the IK bounds its rates' change per step.
        let h = step.unwrap_or(0.0);
        let (mut low, mut high) = (f64::NEG_INFINITY, f64::INFINITY);
        for (a, d1, d2) in bounded() {
            let d1 = d1 + d2 * self.rate * h;
            if d1 == 0.0 {
                continue;
            }
            let (x, y) = ((-a - d2 * s2) / d1, (a - d2 * s2) / d1);
            let (lo, hi) = if d1 > 0.0 { (x, y) } else { (y, x) };
            low = low.max(lo);
            high = high.min(hi);
        }
        let wanted = match step {
            Some(h) => (aim - self.rate) / h,
            None if aim > self.rate => f64::INFINITY,
            None if aim < self.rate => f64::NEG_INFINITY,
            None => 0.0,
        };
        let change = if low <= high {
            wanted.clamp(low, high)
        } else {
            // The rate is above what the path's curvature allows somewhere (it was
            // reached before the curvature grew): the change that asks least of the
            // joints, relative to their bounds.
            let demand = |x: f64| {
                bounded()
                    .map(|(a, d1, d2)| (d2 * s2 + (d1 + d2 * self.rate * h) * x).abs() / a)
                    .fold(0.0, f64::max)
            };
            least_of_convex(demand, high.min(low), high.max(low))
        };
        // With no bound at all an instant's change is unbounded: then it is none, and the
        // step's change brings the rate to its aim.
        self.rate_change = if change.is_finite() { change } else { 0.0 };
    }

    /// The reference along the path at the clock: q = p(τ), q̇ = p' s, q̈ = p'' s² + p' ṡ.
    pub fn reference(
        &self,
        path: &JointVector,
        path_rate: &JointVector,
        path_acceleration: &JointVector,
    ) -> crate::JointReference {
        crate::JointReference {
            q: *path,
            dq: path_rate * self.rate,
            ddq: path_acceleration * (self.rate * self.rate) + path_rate * self.rate_change,
        }
    }

    /// Advances the clock over `step` seconds with the rate changing by the chosen ṡ.
    pub fn advance(&mut self, step: f64) {
        let rate = (self.rate + self.rate_change * step).clamp(0.0, LARGEST_RATE);
        self.time += 0.5 * (self.rate + rate) * step;
        self.rate = rate;
    }
}

/// The minimum of a convex function of one variable on [a, b], by golden-section search to
/// the interval's rounding.
fn least_of_convex(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..200 {
        if b - a <= 1e-12 * (1.0 + a.abs().max(b.abs())) {
            break;
        }
        let (x, y) = (b - ratio * (b - a), a + ratio * (b - a));
        if f(x) <= f(y) {
            b = y;
        } else {
            a = x;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A path that moves joint 1 at 1 rad/s and joint 2 along a sine.
    fn path(t: f64) -> (JointVector, JointVector, JointVector) {
        let mut p = JointVector::zeros();
        let mut d1 = JointVector::zeros();
        let mut d2 = JointVector::zeros();
        p[0] = t;
        d1[0] = 1.0;
        p[1] = 0.3 * (2.0 * t).sin();
        d1[1] = 0.6 * (2.0 * t).cos();
        d2[1] = -1.2 * (2.0 * t).sin();
        (p, d1, d2)
    }

    /// The clock run at steps of `h` for `seconds` on the test path: each bounded joint's
    /// largest change of the reference's rate over a step, relative to its bound times the
    /// step; the largest difference between the reference's rate and the integral of its
    /// acceleration (trapezoidal); and the clock at the end.
    fn run(h: f64, seconds: f64, bound: &JointVector) -> ([f64; 2], f64, PathClock) {
        let mut clock = PathClock::at_rest();
        let mut largest = [0.0f64; 2];
        let mut integral = JointVector::zeros();
        let mut previous: Option<crate::JointReference> = None;
        let mut drift = 0.0f64;
        for k in 0..(seconds / h).round() as usize {
            let t = k as f64 * h;
            let (p, d1, d2) = path(clock.time);
            clock.rate_change(t, 20.0, &d1, &d2, bound, Some(h));
            let r = clock.reference(&p, &d1, &d2);
            if k == 0 {
                assert_eq!(r.dq, JointVector::zeros(), "the reference starts at rest");
            }
            if let Some(before) = previous {
                integral += (before.ddq + r.ddq) * (0.5 * h);
                for i in 0..2 {
                    largest[i] = largest[i].max((r.dq[i] - before.dq[i]).abs() / (bound[i] * h));
                }
            }
            drift = drift.max((r.dq - integral).amax());
            previous = Some(r);
            clock.advance(h);
        }
        (largest, drift, clock)
    }

    /// The reference starts at rest, keeps every bound, is the rate its accelerations
    /// integrate to (the difference falls with the step: no jump that the bound does not
    /// see), catches up with the task's time and then runs at its pace.
    #[test]
    fn the_reference_keeps_the_bounds_and_catches_up_with_the_task() {
        let mut bound = JointVector::zeros();
        bound[0] = 2.0;
        // Joint 2's curvature at the largest rate, 1.2 x 2², within its bound: the bounds
        // then hold at every step (the module's precondition).
        bound[1] = 5.0;
        let (largest, drift, clock) = run(1e-3, 5.0, &bound);
        let (_, finer_drift, _) = run(5e-4, 5.0, &bound);
        // What the second order leaves: half the path's third derivative (2.4 rad/s³ on
        // joint 2) at the largest rate over a step, 0.5 x 2.4 x 2³ x 1 ms / 5 rad/s², 0.2 %.
        assert!(
            largest.iter().all(|&x| x <= 1.0 + 2e-3),
            "the rates' change per step, {largest:?} of the bounds"
        );
        assert!(
            largest[0] >= 0.99,
            "joint 1's bound never acts: {largest:?}"
        );
        assert!(
            drift < 1e-2 && finer_drift < 0.6 * drift,
            "rate against the integral of the acceleration: {drift:.2e} at 1 ms, {finer_drift:.2e} at 0.5 ms"
        );
        assert!(
            (clock.time - 5.0).abs() < 1e-9 && (clock.rate - 1.0).abs() < 1e-9,
            "after 5 s the clock is at {} s, rate {}",
            clock.time,
            clock.rate
        );
        // Without a bound the clock keeps the task's pace from the first step.
        let h = 1e-3;
        let mut free = PathClock::at_rest();
        let (_, d1, d2) = path(0.0);
        free.rate_change(0.0, 20.0, &d1, &d2, &JointVector::zeros(), Some(h));
        free.advance(h);
        assert!((free.rate - 1.0).abs() < 1e-12, "rate {}", free.rate);
    }

    #[test]
    fn restored_signals_out_of_range_are_refused() {
        let at_rest = PathClock::at_rest();
        let with = |time, rate, rate_change| PathClock {
            time,
            rate,
            rate_change,
        };
        for (clock, what) in [
            (with(0.0, 2.5, 0.0), "rate"),
            (with(0.0, -0.1, 0.0), "rate"),
            (with(f64::NAN, 0.0, 0.0), "time"),
            (with(-1.0, 0.0, 0.0), "time"),
            (with(0.0, 0.0, f64::INFINITY), "rate_change"),
        ] {
            let e = clock.check().unwrap_err();
            assert!(e.starts_with(what), "{e}");
        }
        assert!(at_rest.check().is_ok());
    }
}
