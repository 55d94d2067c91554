//! A clock that reads a joint path given as a function of time (a network's joint path of
//! the task, `nn_adaptive`) at its own time τ, whose rate s = dτ/dt starts at rest and
//! changes only as fast as the joints' acceleration bounds allow. A task that starts at
//! full speed from rest then asks the drives for the accelerations they can give, as the
//! online IK's bound does for the IK's reference (`reference::ReferenceParameters::
//! max_acceleration`): the path's points are kept, and the reference runs along them late
//! at first and catches up with the task's time.
//!
//! Along the path p(τ), with p' its rate at the task's pace (τ = t), the reference of a
//! step is q = p(τ), q̇ = p' s, and q̈ the change of q̇ from the step before over the step,
//! as the IK's (`ReferenceGenerator::advance`). Each step the rate aims at
//! s* = 1 + k (t − τ), the task's pace plus a catch-up of the lag at the rate k (the IK's
//! gain on the end-effector error, at most one over the step), within [0, [`LARGEST_RATE`]],
//! and is cut to the interval in which no bounded joint's q̇ changes from the step before
//! by more than its bound times the step. Where the joints leave no common interval (the
//! path turns faster at this pace than a bound allows) the rate is the one that exceeds
//! the bounds least, relative to them.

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
    /// s = dτ/dt over the step that starts at τ.
    pub rate: f64,
    /// q̇ of the last reference, rad/s: what the next one's change is measured from.
    pub reference_rate: JointVector,
}

impl PathClock {
    /// At the path's start, at rest.
    pub fn at_rest() -> Self {
        PathClock {
            time: 0.0,
            rate: 0.0,
            reference_rate: JointVector::zeros(),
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
        if let Some(i) = self.reference_rate.iter().position(|x| !x.is_finite()) {
            return Err(format!(
                "reference_rate[{i}] = {} must be finite",
                self.reference_rate[i]
            ));
        }
        Ok(())
    }

    /// The reference at the clock, the path being at `path` with the rate `path_rate` (p')
    /// there, for the step of `step` seconds that starts at the task's time `task_time`
    /// (`None`: an instant, at initialisation, where the rate stays as it is), with the
    /// catch-up rate `catch_up` (1/s) and the joints' bounds `bound` (rad/s², 0: none).
    /// Chooses the step's rate and keeps the reference's rate for the next step.
    pub fn reference(
        &mut self,
        task_time: f64,
        catch_up: f64,
        path: &JointVector,
        path_rate: &JointVector,
        bound: &JointVector,
        step: Option<f64>,
    ) -> crate::JointReference {
        let previous = self.reference_rate;
        if let Some(h) = step {
            self.rate = self.rate_for(task_time, catch_up, path_rate, bound, h);
        }
        let dq = path_rate * self.rate;
        let ddq = match step {
            Some(h) => (dq - previous) / h,
            None => JointVector::zeros(),
        };
        self.reference_rate = dq;
        crate::JointReference { q: *path, dq, ddq }
    }

    /// The rate of the step of `h` (see the module's documentation).
    fn rate_for(
        &self,
        task_time: f64,
        catch_up: f64,
        path_rate: &JointVector,
        bound: &JointVector,
        h: f64,
    ) -> f64 {
        // A gain beyond one over the step would overshoot the lag within the step.
        let gain = catch_up.min(1.0 / h);
        let aim = (1.0 + gain * (task_time - self.time)).clamp(0.0, LARGEST_RATE);
        // Joint i's rate p'_i s may change from the last reference's by a_i h: s within
        // [(q̇_i − a_i h) / p'_i, (q̇_i + a_i h) / p'_i]. A joint that the path does not move
        // here gets the change the path gives it whatever s is.
        let moved = || {
            (0..bound.len())
                .filter(|&i| bound[i] > 0.0 && path_rate[i] != 0.0)
                .map(|i| (bound[i] * h, path_rate[i], self.reference_rate[i]))
        };
        let (mut low, mut high) = (0.0f64, LARGEST_RATE);
        for (slack, d1, before) in moved() {
            let (x, y) = ((before - slack) / d1, (before + slack) / d1);
            low = low.max(x.min(y));
            high = high.min(x.max(y));
        }
        if low <= high {
            aim.clamp(low, high)
        } else {
            let excess = |s: f64| {
                moved()
                    .map(|(slack, d1, before)| (d1 * s - before).abs() / slack)
                    .fold(0.0, f64::max)
            };
            least_of_convex(excess, 0.0, LARGEST_RATE)
        }
    }

    /// Advances the clock over the `step` seconds of the reference just given.
    pub fn advance(&mut self, step: f64) {
        self.time += self.rate * step;
    }
}

/// The minimum of a convex function of one variable on [a, b], by golden-section search to
/// the interval's rounding.
fn least_of_convex(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    while b - a > 1e-12 * (1.0 + a.abs().max(b.abs())) {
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

    /// A path that moves joint 1 at 1 rad/s and joint 2 along a sine: its point and rate.
    fn path(t: f64) -> (JointVector, JointVector) {
        let mut p = JointVector::zeros();
        let mut d1 = JointVector::zeros();
        p[0] = t;
        d1[0] = 1.0;
        p[1] = 0.3 * (2.0 * t).sin();
        d1[1] = 0.6 * (2.0 * t).cos();
        (p, d1)
    }

    /// The clock run at steps of `h` for `seconds` on the test path: each joint's largest
    /// change of the reference's rate over a step relative to its bound times the step,
    /// and the clock at the end.
    fn run(h: f64, seconds: f64, bound: &JointVector) -> ([f64; 2], PathClock) {
        let mut clock = PathClock::at_rest();
        let mut largest = [0.0f64; 2];
        let mut previous: Option<JointVector> = None;
        for k in 0..(seconds / h).round() as usize {
            let t = k as f64 * h;
            let (p, d1) = path(clock.time);
            let r = clock.reference(t, 20.0, &p, &d1, bound, Some(h));
            assert_eq!(r.q, p, "the reference is on the path");
            let before = previous.unwrap_or_else(JointVector::zeros);
            for i in 0..2 {
                largest[i] = largest[i].max((r.dq[i] - before[i]).abs() / (bound[i] * h));
            }
            assert!(((r.dq - before) / h - r.ddq).amax() < 1e-9, "step {k}");
            previous = Some(r.dq);
            clock.advance(h);
        }
        (largest, clock)
    }

    /// The reference starts at rest, keeps every bound at every step, the bound acts, and
    /// the clock catches up with the task's time and then runs at its pace: at a step of
    /// 1 ms, and at 0.2 s, where the catch-up gain would overshoot within a step.
    #[test]
    fn the_reference_keeps_the_bounds_and_catches_up_with_the_task() {
        let mut bound = JointVector::zeros();
        bound[0] = 2.0;
        bound[1] = 5.0;
        for (h, seconds) in [(1e-3, 5.0), (0.2, 20.0)] {
            let (largest, clock) = run(h, seconds, &bound);
            assert!(
                largest.iter().all(|&x| x <= 1.0 + 1e-12),
                "h {h}: the rates' change per step, {largest:?} of the bounds"
            );
            assert!(
                largest[0] >= 1.0 - 1e-12,
                "h {h}: joint 1's bound never acts"
            );
            assert!(
                (clock.time - seconds).abs() < 1e-9 && (clock.rate - 1.0).abs() < 1e-9,
                "h {h}: after {seconds} s the clock is at {} s, rate {}",
                clock.time,
                clock.rate
            );
        }
        // At an instant (initialisation) the reference stays at rest.
        let mut clock = PathClock::at_rest();
        let (p, d1) = path(0.0);
        let r = clock.reference(0.0, 20.0, &p, &d1, &bound, None);
        assert_eq!((r.dq, r.ddq), (JointVector::zeros(), JointVector::zeros()));
        // Without a bound the clock keeps the task's pace from the first step.
        let r = clock.reference(0.0, 20.0, &p, &d1, &JointVector::zeros(), Some(1e-3));
        assert_eq!(r.dq, d1);
    }

    /// Where the path turns faster than a bound allows, the rate exceeds the bounds least.
    #[test]
    fn a_path_too_sharp_for_the_bounds_gets_the_least_excess() {
        let mut bound = JointVector::zeros();
        bound[0] = 1.0;
        bound[1] = 1.0;
        let mut clock = PathClock {
            rate: 1.0,
            ..PathClock::at_rest()
        };
        clock.reference_rate[0] = 1.0;
        clock.reference_rate[1] = 1.0;
        // Joint 1 wants s near 1, joint 2 (its rate now 3 along the path) near 1/3; with a
        // slack of 1e-3 each, the least excess is where both exceed alike, |1 - s| =
        // |3 s - 1| at s = 1/2.
        let mut rate = JointVector::zeros();
        rate[0] = 1.0;
        rate[1] = 3.0;
        let r = clock.reference(10.0, 20.0, &JointVector::zeros(), &rate, &bound, Some(1e-3));
        assert!((clock.rate - 0.5).abs() < 1e-9, "rate {}", clock.rate);
        assert!((r.dq[1] - 1.5).abs() < 1e-9);
    }

    #[test]
    fn restored_signals_out_of_range_are_refused() {
        let with = |time, rate, first_rate| {
            let mut clock = PathClock {
                time,
                rate,
                ..PathClock::at_rest()
            };
            clock.reference_rate[0] = first_rate;
            clock
        };
        for (clock, what) in [
            (with(0.0, 2.5, 0.0), "rate"),
            (with(0.0, -0.1, 0.0), "rate"),
            (with(f64::NAN, 0.0, 0.0), "time"),
            (with(-1.0, 0.0, 0.0), "time"),
            (with(0.0, 0.0, f64::INFINITY), "reference_rate[0]"),
        ] {
            let e = clock.check().unwrap_err();
            assert!(e.starts_with(what), "{e}");
        }
        assert!(PathClock::at_rest().check().is_ok());
    }
}
