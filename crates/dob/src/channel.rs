//! One DOB channel (the paper's Fig. 7 plus the servo of (56)-(57)): design
//! from physical or general parameters, and the allocation-free runtime. The
//! [`ChannelDesign`] holds everything the parameters make, the filters to run
//! included; a [`ChannelState`] holds the signals, which alone change as the
//! channel runs.

use clone_from::CloneFrom;

use crate::design::{design_dob, DesignedFilter, DobDesign, DobSpec, DEFAULT_CANCELATION_RADIUS};
use crate::error::{require_positive, DesignError, StateMismatch};
use crate::filter::{Filter, FilterState};
use crate::poly::{Poly, TransferFunction, Zpk};
use crate::servo::{design_servo, Servo, ServoDesign, ServoSpec, ServoState};
use crate::zoh::{joint_module, zoh, ContinuousTf, DiscretePlant};

/// `|d_hat|` is clamped to this multiple of `i_max`. Any estimate beyond
/// `2 i_max` already drives the command to a rail whatever the servo and
/// feed-forward contribute within `±i_max`, so the clamp changes nothing in
/// normal operation, but a measurement fault (a jump of the encoder, a
/// NaN) can no longer push the estimate towards infinity.
pub const D_HAT_BOUND_FACTOR: f64 = 2.0;

/// The nominal plant from current (A) to angle (rad).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum NominalPlant {
    /// The joint module `K_t N / (s (J s + b))`.
    Joint {
        /// Joint-side inertia `J_n`, kg m^2.
        inertia: f64,
        /// Viscous friction `b_n`, N m s/rad.
        viscous: f64,
        /// Motor torque constant `K_t`, N m/A.
        torque_constant: f64,
        /// Gear ratio `N`.
        gear_ratio: f64,
    },
    /// A general strictly proper `num(s)/den(s)` (highest power first).
    Continuous {
        /// Numerator coefficients.
        num: Vec<f64>,
        /// Denominator coefficients.
        den: Vec<f64>,
    },
}

impl NominalPlant {
    /// The continuous transfer function.
    pub fn continuous(&self) -> Result<ContinuousTf, DesignError> {
        match self {
            Self::Joint {
                inertia,
                viscous,
                torque_constant,
                gear_ratio,
            } => joint_module(*inertia, *viscous, *torque_constant, *gear_ratio),
            Self::Continuous { num, den } => ContinuousTf::new(num.clone(), den.clone()),
        }
    }
}

/// All parameters of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelParams {
    /// Nominal plant `G_n` (46).
    pub plant: NominalPlant,
    /// Sample time `T_s`, s.
    pub sample_time: f64,
    /// See [`DobSpec::cancelation_radius`].
    pub cancelation_radius: f64,
    /// Order of `Q_f`, 1..=4.
    pub q_filter_order: usize,
    /// -3 dB cut-off of `Q_f`, Hz.
    pub q_filter_cutoff_hz: f64,
    /// Servo bandwidth (natural frequency of `A_c`), Hz.
    pub servo_bandwidth_hz: f64,
    /// Servo damping ratio.
    pub servo_damping: f64,
    /// Servo observer pole (`A_o`), Hz.
    pub observer_pole_hz: f64,
    /// Current limit, A (> 0): `i_cmd` is saturated at `±i_max`.
    pub i_max: f64,
}

impl Default for ChannelParams {
    /// The default joint module of DESIGN.md (J = 0.05 kg m^2,
    /// b = 0.02 N m s/rad, K_t = 0.1 N m/A, N = 100) at 1 ms, `Q_f` of
    /// order 3 at 20 Hz (the lowest order with -20 dB at 60 Hz), a 4 Hz
    /// servo with damping 0.9 and 20 Hz observer poles, 5 A limit.
    fn default() -> Self {
        let servo = ServoSpec::default();
        let dob = DobSpec::default();
        Self {
            plant: NominalPlant::Joint {
                inertia: 0.05,
                viscous: 0.02,
                torque_constant: 0.1,
                gear_ratio: 100.0,
            },
            sample_time: 1e-3,
            cancelation_radius: DEFAULT_CANCELATION_RADIUS,
            q_filter_order: dob.q_filter_order,
            q_filter_cutoff_hz: dob.cutoff_hz,
            servo_bandwidth_hz: servo.bandwidth_hz,
            servo_damping: servo.damping,
            observer_pole_hz: servo.observer_pole_hz,
            i_max: 5.0,
        }
    }
}

/// A validated channel design: every polynomial, and the runtime filters
/// built from them, which [`ChannelDesign::step`] runs on a [`ChannelState`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelDesign {
    params: ChannelParams,
    dob: DobDesign,
    servo: ServoDesign,
    f_y_filter: Filter,
    /// `F_u z`: `F_u` has at least one sample of delay, which the channel
    /// supplies by feeding the previous sample's applied current.
    f_u_advanced_filter: Filter,
    servo_runtime: Servo,
}

impl ChannelDesign {
    /// Designs the channel; every error names the offending parameter.
    pub fn new(params: ChannelParams) -> Result<Self, DesignError> {
        require_positive("i_max", params.i_max)?;
        require_positive("sample_time", params.sample_time)?;
        let plant = zoh(&params.plant.continuous()?, params.sample_time)?;
        let dob = design_dob(
            &plant,
            &DobSpec {
                cancelation_radius: params.cancelation_radius,
                q_filter_order: params.q_filter_order,
                cutoff_hz: params.q_filter_cutoff_hz,
            },
        )
        .map_err(|e| rename(e, "cutoff_hz", "q_filter_cutoff_hz"))?;
        let servo = design_servo(
            &plant,
            &ServoSpec {
                bandwidth_hz: params.servo_bandwidth_hz,
                damping: params.servo_damping,
                observer_pole_hz: params.observer_pole_hz,
            },
        )
        .map_err(|e| rename(e, "bandwidth_hz", "servo_bandwidth_hz"))
        .map_err(|e| rename(e, "damping", "servo_damping"))?;
        let f_y_filter = Filter::from_zpk(&dob.f_y.zpk)?;
        let f_u_advanced_filter = Filter::from_zpk(&Zpk {
            delay: dob.f_u.zpk.delay - 1,
            ..dob.f_u.zpk.clone()
        })?;
        let servo_runtime = Servo::new(&servo)?;
        Ok(Self {
            params,
            dob,
            servo,
            f_y_filter,
            f_u_advanced_filter,
            servo_runtime,
        })
    }

    /// The parameters it was designed from.
    pub fn params(&self) -> &ChannelParams {
        &self.params
    }

    /// The discrete nominal plant `B_n / A_n` (46), (55).
    pub fn plant(&self) -> &DiscretePlant {
        &self.dob.plant
    }

    /// `A_n`.
    pub fn a(&self) -> &Poly {
        &self.dob.plant.den
    }

    /// `B_n`.
    pub fn b(&self) -> &Poly {
        &self.dob.plant.num
    }

    /// `Q_f`.
    pub fn q_f(&self) -> &DesignedFilter {
        &self.dob.q_f
    }

    /// `Q_d` (51).
    pub fn q_d(&self) -> &TransferFunction {
        &self.dob.q_d.tf
    }

    /// `F_y = Q_d A_n`.
    pub fn f_y(&self) -> &TransferFunction {
        &self.dob.f_y.tf
    }

    /// `F_u = Q_d B_n`.
    pub fn f_u(&self) -> &TransferFunction {
        &self.dob.f_u.tf
    }

    /// `R = (1 - z^-1) R'` (56).
    pub fn r(&self) -> &Poly {
        &self.servo.r
    }

    /// `S` (56).
    pub fn s(&self) -> &Poly {
        &self.servo.s
    }

    /// `T = A_o S(1) / A_o(1)` (= `A_o A_c(1) / B(1)`).
    pub fn t(&self) -> &Poly {
        &self.servo.t
    }

    /// `A_c A_o` (57).
    pub fn closed_loop(&self) -> &Poly {
        &self.servo.closed_loop
    }

    /// The whole observer design (factorisation, factored forms).
    pub fn dob(&self) -> &DobDesign {
        &self.dob
    }

    /// The servo's reference lag, s ([`ServoDesign::reference_lag`]).
    pub fn reference_lag(&self) -> f64 {
        self.servo.reference_lag()
    }

    /// The whole servo design.
    pub fn servo(&self) -> &ServoDesign {
        &self.servo
    }

    /// The clamp on `|d_hat|`: [`D_HAT_BOUND_FACTOR`] `* i_max`.
    pub fn d_hat_bound(&self) -> f64 {
        D_HAT_BOUND_FACTOR * self.params.i_max
    }

    /// The signals of the channel at rest (all zero).
    pub fn rest(&self) -> ChannelState {
        ChannelState {
            f_y: self.f_y_filter.rest(),
            f_u_advanced: self.f_u_advanced_filter.rest(),
            servo: self.servo_runtime.rest(),
            previous_unexplained: 0.0,
            last_q_ref: 0.0,
            last_q_meas: 0.0,
            last_i_ff: 0.0,
        }
    }

    /// Whether `state`, given from outside (a restored FMU state), is one this design can
    /// run: every filter memory of its filter's length. Its numbers are the caller's to
    /// check (finite); the error names the field.
    pub fn check_state(&self, state: &ChannelState) -> Result<(), StateMismatch> {
        self.f_y_filter
            .check_state(&state.f_y)
            .map_err(|e| e.within("f_y"))?;
        self.f_u_advanced_filter
            .check_state(&state.f_u_advanced)
            .map_err(|e| e.within("f_u_advanced"))?;
        self.servo_runtime
            .check_state(&state.servo)
            .map_err(|e| e.within("servo"))
    }

    /// `state` back to rest at the measured angle `q_meas` (with `q_ref = q_meas`
    /// and no current), so that a joint that starts away from zero gets no
    /// start-up transient from the observer (a step from 0 to `q_meas`
    /// through `F_y`) or the servo. A non-finite `q_meas` gives
    /// [`ChannelState::reset`].
    pub fn reset_at(&self, state: &mut ChannelState, q_meas: f64) {
        state.reset();
        if q_meas.is_finite() {
            self.f_y_filter.settle(&mut state.f_y, q_meas);
            state.servo.settle(q_meas);
            state.last_q_ref = q_meas;
            state.last_q_meas = q_meas;
        }
    }

    /// One sample of the channel in `state`:
    /// `d_hat = F_y q_meas - F_u (i_cmd - i_ff)` (the applied, saturated
    /// current, so the estimate stays consistent while the actuator
    /// saturates, less the feed-forward: the outer controller's torque is its
    /// model of the joint's load, so the observer estimates only what that
    /// model misses, and `i_ff` keeps acting within the Q-filter's band
    /// instead of being fought by the servo there),
    /// `i_cmd = sat(i_ff + v - d_hat)` with the terms switched by the flags,
    /// and the servo told the share of `i_cmd` it actually got (anti-windup).
    /// Does not allocate.
    pub fn step(&self, state: &mut ChannelState, inputs: &ChannelInputs) -> ChannelOutputs {
        let mut input_fault = false;
        let q_ref = sanitize(inputs.q_ref, &mut state.last_q_ref, &mut input_fault);
        let q_meas = sanitize(inputs.q_meas, &mut state.last_q_meas, &mut input_fault);
        let i_ff = sanitize(inputs.i_ff, &mut state.last_i_ff, &mut input_fault);

        let mut d_hat = self.f_y_filter.step(&mut state.f_y, q_meas)
            - self
                .f_u_advanced_filter
                .step(&mut state.f_u_advanced, state.previous_unexplained);
        if !d_hat.is_finite() {
            // Only an overflow of the filter states (a measurement of ~1e300)
            // gets here; restart the observer rather than carry NaN forever.
            state.f_y.reset();
            state.f_u_advanced.reset();
            d_hat = 0.0;
        }
        let bound = self.d_hat_bound();
        let d_hat = d_hat.clamp(-bound, bound);

        let v = self.servo_runtime.step(&mut state.servo, q_ref, q_meas);
        let servo_u = if inputs.enable_servo && v.is_finite() {
            v
        } else {
            0.0
        };
        let compensation = if inputs.enable_dob { d_hat } else { 0.0 };
        let unsaturated = i_ff + servo_u - compensation;
        let i_max = self.params.i_max;
        let i_cmd = unsaturated.clamp(-i_max, i_max);

        // The servo's share of what is applied; with the servo off it runs
        // as if saturated at 0, so its state stays bounded.
        if inputs.enable_servo {
            state.servo.applied(i_cmd - i_ff + compensation);
        } else {
            state.servo.applied(0.0);
        }
        if !state.servo.is_finite() {
            state.servo.reset();
        }
        state.previous_unexplained = i_cmd - i_ff;

        ChannelOutputs {
            i_cmd,
            d_hat,
            servo_u,
            saturated: unsaturated != i_cmd,
            input_fault,
        }
    }
}

fn rename(error: DesignError, from: &'static str, to: &'static str) -> DesignError {
    match error {
        DesignError::InvalidParameter { name, reason } if name == from => {
            DesignError::InvalidParameter { name: to, reason }
        }
        other => other,
    }
}

/// One sample's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelInputs {
    /// Reference angle, rad.
    pub q_ref: f64,
    /// Measured (motor-side, collocated) angle, rad.
    pub q_meas: f64,
    /// Feed-forward current from the outer controller, A.
    pub i_ff: f64,
    /// Subtract the disturbance estimate from the command.
    pub enable_dob: bool,
    /// Add the servo's output to the command.
    pub enable_servo: bool,
}

/// One sample's outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelOutputs {
    /// Current command, A, saturated at `±i_max`.
    pub i_cmd: f64,
    /// Disturbance estimate, A (an input-current disturbance: multiply by
    /// `K_t N` for the joint torque), of the load the feed-forward does not
    /// account for. Always estimated (from the applied current), subtracted only with `enable_dob`; clamped to
    /// `±D_HAT_BOUND_FACTOR * i_max`.
    pub d_hat: f64,
    /// The servo's (unsaturated) output `v`, A; 0 with the servo disabled.
    pub servo_u: f64,
    /// Whether `i_cmd` was clipped at `±i_max`.
    pub saturated: bool,
    /// Whether an input was not finite this sample (its last finite value
    /// was used instead).
    pub input_fault: bool,
}

/// The signals of one channel: the memories of its filters and the last finite inputs,
/// what [`ChannelDesign::step`] changes.
#[derive(Debug, CloneFrom, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChannelState {
    f_y: FilterState,
    f_u_advanced: FilterState,
    servo: ServoState,
    /// The applied current less the feed-forward, of the previous sample.
    previous_unexplained: f64,
    last_q_ref: f64,
    last_q_meas: f64,
    last_i_ff: f64,
}

/// `value` if finite, else `fallback` (and record the fault).
fn sanitize(value: f64, fallback: &mut f64, fault: &mut bool) -> f64 {
    if value.is_finite() {
        *fallback = value;
        value
    } else {
        *fault = true;
        *fallback
    }
}

impl ChannelState {
    /// Back to rest.
    pub fn reset(&mut self) {
        self.f_y.reset();
        self.f_u_advanced.reset();
        self.servo.reset();
        self.previous_unexplained = 0.0;
        self.last_q_ref = 0.0;
        self.last_q_meas = 0.0;
        self.last_i_ff = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Complex;

    use crate::exact_plant::ExactPlant;

    /// The exact ZOH model of a (possibly mismatched) joint module.
    fn joint_simulation(inertia: f64, viscous: f64, sample_time: f64) -> ExactPlant {
        ExactPlant::new(
            &zoh(
                &joint_module(inertia, viscous, 0.1, 100.0).unwrap(),
                sample_time,
            )
            .unwrap(),
        )
    }

    struct Run {
        q: Vec<f64>,
        d_hat: Vec<f64>,
        i_cmd: Vec<f64>,
    }

    fn run(
        design: &ChannelDesign,
        inertia: f64,
        steps: usize,
        q_ref: f64,
        disturbance: f64,
        enable_dob: bool,
        enable_servo: bool,
    ) -> Run {
        let mut plant = joint_simulation(inertia, 0.02, design.params().sample_time);
        let mut channel = design.rest();
        let mut result = Run {
            q: Vec::with_capacity(steps),
            d_hat: Vec::with_capacity(steps),
            i_cmd: Vec::with_capacity(steps),
        };
        for _ in 0..steps {
            let q = plant.output();
            let out = design.step(
                &mut channel,
                &ChannelInputs {
                    q_ref,
                    q_meas: q,
                    i_ff: 0.0,
                    enable_dob,
                    enable_servo,
                },
            );
            plant.apply(out.i_cmd + disturbance);
            result.q.push(q);
            result.d_hat.push(out.d_hat);
            result.i_cmd.push(out.i_cmd);
        }
        result
    }

    fn default_design() -> ChannelDesign {
        ChannelDesign::new(ChannelParams::default()).unwrap()
    }

    #[test]
    fn dob_and_servo_reject_a_constant_disturbance() {
        // 0.8 A input disturbance (8 N m at the joint), 0.5 rad reference,
        // 10 s. Measured: within 1 % of the reference after 194 ms, 0.12 %
        // overshoot; at the end |q - q_ref| = 2e-14 rad and
        // |d_hat - d| = 4e-13 A; i_cmd settles at -0.8 A (the DOB cancels d).
        let design = default_design();
        let result = run(&design, 0.05, 10_000, 0.5, 0.8, true, true);
        let q_end = *result.q.last().unwrap();
        let d_end = *result.d_hat.last().unwrap();
        assert!((q_end - 0.5).abs() < 1e-9, "q = {q_end}");
        assert!((d_end - 0.8).abs() < 1e-9, "d_hat = {d_end}");
        assert!((result.i_cmd.last().unwrap() + 0.8).abs() < 1e-9);
    }

    #[test]
    fn dob_alone_estimates_the_disturbance_and_cancels_it() {
        // Servo off, no feed-forward: only the DOB acts. Measured: d_hat
        // within 1 % of the 0.8 A disturbance after 31 ms; the velocity picked
        // up during that transient (1.26 rad/s at 2 s) then decays with the
        // nominal viscous time constant J/b = 2.5 s, i.e. the joint behaves as
        // the undisturbed nominal model with zero input.
        let design = default_design();
        let result = run(&design, 0.05, 3000, 0.0, 0.8, true, false);
        assert!((result.d_hat.last().unwrap() - 0.8).abs() < 1e-9);
        // the net input d - d_hat = i_cmd + d has vanished
        assert!((result.i_cmd.last().unwrap() + 0.8).abs() < 1e-9);
        let velocity = |k: usize| (result.q[k] - result.q[k - 1]) / 1e-3;
        let decay = (-0.4f64 * 1e-3 * 999.0).exp();
        let ratio = velocity(2999) / velocity(2000);
        assert!((ratio - decay).abs() < 1e-6, "{ratio} vs {decay}");
        // without the DOB the same disturbance accelerates the joint away
        let open = run(&design, 0.05, 3000, 0.0, 0.8, false, false);
        assert!(open.q.last().unwrap().abs() > 10.0);
        // (the estimate itself is the same: it is always computed)
        assert!((open.d_hat.last().unwrap() - 0.8).abs() < 1e-6);
    }

    #[test]
    fn the_feed_forward_is_the_known_part_of_the_load() {
        // The outer controller feeds forward its model of the load: all of it
        // (i_ff = -d) or 5/8 of it. The observer estimates only what the model
        // misses, so d_hat -> d + i_ff, the command -> -d, the servo's share
        // -> 0, and the joint reaches the reference as without the load.
        let design = default_design();
        for (i_ff, unexplained) in [(-0.8, 0.0), (-0.5, 0.3)] {
            let mut plant = joint_simulation(0.05, 0.02, 1e-3);
            let mut channel = design.rest();
            let mut last = None;
            let mut q = 0.0;
            for _ in 0..10_000 {
                q = plant.output();
                let out = design.step(
                    &mut channel,
                    &ChannelInputs {
                        q_ref: 0.5,
                        q_meas: q,
                        i_ff,
                        enable_dob: true,
                        enable_servo: true,
                    },
                );
                plant.apply(out.i_cmd + 0.8);
                last = Some(out);
            }
            let out = last.unwrap();
            assert!((q - 0.5).abs() < 1e-9, "i_ff {i_ff}: q = {q}");
            assert!(
                (out.d_hat - unexplained).abs() < 1e-9,
                "i_ff {i_ff}: d_hat = {}",
                out.d_hat
            );
            assert!(
                (out.i_cmd + 0.8).abs() < 1e-9,
                "i_ff {i_ff}: i_cmd = {}",
                out.i_cmd
            );
            assert!(
                out.servo_u.abs() < 1e-9,
                "i_ff {i_ff}: servo_u = {}",
                out.servo_u
            );
        }
    }

    #[test]
    fn a_ramp_is_followed_with_the_reference_lag_and_met_when_advanced_by_it() {
        // The exact nominal joint, servo only, q_ref = c t. The servo's type-3 loop follows
        // a ramp with a constant lag, c reference_lag() to 1e-9 rad after 20 s (the lag is
        // within 5 ms of 2 zeta / omega_n = 71.6 ms at the default 4 Hz, damping 0.9); with
        // the reference advanced by it the error vanishes.
        let design = default_design();
        let lag = design.reference_lag();
        assert!(
            (lag - 2.0 * 0.9 / (std::f64::consts::TAU * 4.0)).abs() < 5e-3,
            "lag {lag}"
        );
        let rate = 0.2;
        for (advance, expected) in [(0.0, rate * lag), (lag, 0.0)] {
            let mut plant = joint_simulation(0.05, 0.02, 1e-3);
            let mut channel = design.rest();
            let mut error = f64::NAN;
            for k in 0..20_000 {
                let t = k as f64 * 1e-3;
                let q = plant.output();
                let out = design.step(
                    &mut channel,
                    &ChannelInputs {
                        q_ref: rate * (t + advance),
                        q_meas: q,
                        // the viscous torque of the ramp, as joint_dob feeds it forward
                        i_ff: 0.02 * rate / 10.0,
                        enable_dob: false,
                        enable_servo: true,
                    },
                );
                plant.apply(out.i_cmd);
                error = rate * t - q;
            }
            assert!(
                (error - expected).abs() < 1e-9,
                "advance {advance}: error {error}, expected {expected}"
            );
        }
    }

    #[test]
    fn inertia_thirty_percent_off_nominal_stays_stable() {
        // True inertia 0.7 and 1.3 times the nominal 0.05 kg m^2. Measured:
        // within 1 % of the reference after 190 ms (x0.7) and 198 ms (x1.3),
        // overshoot 0.09 % and 0.16 %; after 2 s |q - q_ref| < 1e-13 rad, and
        // at 10 s |d_hat - d| < 1e-12 A (the steady state does not depend
        // on J).
        let design = default_design();
        for factor in [0.7, 1.3] {
            let result = run(&design, 0.05 * factor, 10_000, 0.5, 0.8, true, true);
            let tail = &result.q[8000..];
            let worst = tail.iter().fold(0.0f64, |m, q| m.max((q - 0.5).abs()));
            assert!(worst < 1e-6, "inertia x{factor}: {worst}");
            assert!((result.d_hat.last().unwrap() - 0.8).abs() < 1e-6);
        }
    }

    #[test]
    fn closed_loop_poles_inside_the_unit_circle_for_mismatched_inertia() {
        // Characteristic polynomial of plant Bp/Ap with the DOB
        // (Q_d = Nq/Dq) and the RST servo, no saturation:
        //   (Dq - Nq B) R Ap + (Dq S + Nq A R) Bp.
        // For Bp/Ap = B/A it is Dq A_c A_o (separation). Measured largest
        // pole moduli: x0.7: 0.9755, x1.0: 0.9776 (the servo's 4 Hz pair,
        // exp(-0.9 * 2 pi 4 Hz * 1 ms)), x1.3: 0.9796.
        let design = default_design();
        let q_d = design.q_d();
        let (a, b, r, s) = (design.a(), design.b(), design.r(), design.s());
        for factor in [0.7, 1.0, 1.3] {
            let true_plant = zoh(
                &joint_module(0.05 * factor, 0.02, 0.1, 100.0).unwrap(),
                1e-3,
            )
            .unwrap();
            let (ap, bp) = (&true_plant.den, &true_plant.num);
            let inner = &q_d.den - &(&q_d.num * b);
            let characteristic =
                &(&(&inner * r) * ap) + &(&(&(&q_d.den * s) + &(&(&q_d.num * a) * r)) * bp);
            let radius = characteristic
                .roots()
                .unwrap()
                .iter()
                .fold(0.0f64, |m, z: &Complex<f64>| m.max(z.norm()));
            assert!(
                radius < 0.999,
                "inertia x{factor}: largest pole modulus {radius}"
            );
        }
    }

    #[test]
    fn both_flags_off_passes_the_feed_forward_through_saturated() {
        let design = default_design();
        let mut channel = design.rest();
        for (k, i_ff) in [0.3, -2.0, 7.5, -9.0, 0.0].into_iter().enumerate() {
            let out = design.step(
                &mut channel,
                &ChannelInputs {
                    q_ref: 1.0,
                    q_meas: 0.1 * k as f64,
                    i_ff,
                    enable_dob: false,
                    enable_servo: false,
                },
            );
            assert_eq!(out.i_cmd, i_ff.clamp(-5.0, 5.0));
            assert_eq!(out.servo_u, 0.0);
            assert_eq!(out.saturated, i_ff.abs() > 5.0);
        }
    }

    #[test]
    fn measurement_faults_keep_d_hat_bounded() {
        let design = default_design();
        let bound = design.d_hat_bound();
        assert_eq!(bound, 10.0);
        let mut channel = design.rest();
        let faults = [
            0.0,
            1e6,
            -1e6,
            f64::NAN,
            f64::INFINITY,
            1e300,
            -1e300,
            0.0,
            3.0,
        ];
        for step in 0..2000 {
            let q_meas = faults[step % faults.len()];
            let out = design.step(
                &mut channel,
                &ChannelInputs {
                    q_ref: f64::NAN,
                    q_meas,
                    i_ff: 0.0,
                    enable_dob: true,
                    enable_servo: true,
                },
            );
            assert!(out.d_hat.is_finite() && out.d_hat.abs() <= bound, "{out:?}");
            assert!(out.i_cmd.is_finite() && out.i_cmd.abs() <= 5.0, "{out:?}");
            assert!(out.input_fault);
        }
        // and it recovers: after the faults, a plain simulation settles
        channel.reset();
        let out = design.step(
            &mut channel,
            &ChannelInputs {
                q_ref: 0.0,
                q_meas: 0.0,
                i_ff: 0.0,
                enable_dob: true,
                enable_servo: true,
            },
        );
        assert_eq!(out.i_cmd, 0.0);
        assert!(!out.input_fault);
    }

    #[test]
    fn reset_at_a_nonzero_angle_starts_without_a_transient() {
        let design = default_design();
        let mut channel = design.rest();
        let inputs = ChannelInputs {
            q_ref: 1.3,
            q_meas: 1.3,
            i_ff: 0.0,
            enable_dob: true,
            enable_servo: true,
        };
        let kick = design.step(&mut channel, &inputs);
        assert!(
            kick.i_cmd.abs() > 0.1,
            "from rest at 0 there is a kick: {kick:?}"
        );
        design.reset_at(&mut channel, 1.3);
        for _ in 0..100 {
            let out = design.step(&mut channel, &inputs);
            assert!(out.i_cmd.abs() < 1e-9 && out.d_hat.abs() < 1e-9, "{out:?}");
        }
    }

    #[test]
    fn saturation_with_both_loops_recovers_without_windup() {
        // 1 A limit, a -0.3 A disturbance and a 2 rad step: the command sits
        // on the rail for 105 samples. Measured: overshoot 0.12 %, within 1 %
        // after 272 ms, |q - q_ref| = 4e-14 rad at 6 s.
        let params = ChannelParams {
            i_max: 1.0,
            ..ChannelParams::default()
        };
        let design = ChannelDesign::new(params).unwrap();
        let result = run(&design, 0.05, 6000, 2.0, -0.3, true, true);
        assert!(result.i_cmd.iter().any(|i| i.abs() == 1.0));
        let peak = result.q.iter().fold(f64::MIN, |m, &q| m.max(q));
        assert!(peak < 2.2, "peak {peak}");
        assert!((result.q.last().unwrap() - 2.0).abs() < 1e-6);
    }

    #[test]
    fn general_plant_and_errors_name_the_parameter() {
        let params = ChannelParams {
            plant: NominalPlant::Continuous {
                num: vec![200.0],
                den: vec![1.0, 0.4, 0.0],
            },
            ..ChannelParams::default()
        };
        let general = ChannelDesign::new(params).unwrap();
        let joint = default_design();
        for (x, y) in general.b().coeffs.iter().zip(&joint.b().coeffs) {
            assert!((x - y).abs() < 1e-15);
        }
        let name = |params: ChannelParams| ChannelDesign::new(params).unwrap_err().parameter();
        let base = ChannelParams::default();
        assert_eq!(
            name(ChannelParams {
                i_max: 0.0,
                ..base.clone()
            }),
            Some("i_max")
        );
        assert_eq!(
            name(ChannelParams {
                sample_time: -1.0,
                ..base.clone()
            }),
            Some("sample_time")
        );
        assert_eq!(
            name(ChannelParams {
                q_filter_cutoff_hz: 400.0,
                ..base.clone()
            }),
            Some("q_filter_cutoff_hz")
        );
        assert_eq!(
            name(ChannelParams {
                q_filter_order: 9,
                ..base.clone()
            }),
            Some("q_filter_order")
        );
        assert_eq!(
            name(ChannelParams {
                servo_damping: 0.0,
                ..base.clone()
            }),
            Some("servo_damping")
        );
        assert_eq!(
            name(ChannelParams {
                servo_bandwidth_hz: 300.0,
                ..base.clone()
            }),
            Some("servo_bandwidth_hz")
        );
        assert_eq!(
            name(ChannelParams {
                observer_pole_hz: -1.0,
                ..base.clone()
            }),
            Some("observer_pole_hz")
        );
        assert_eq!(
            name(ChannelParams {
                cancelation_radius: 2.0,
                ..base.clone()
            }),
            Some("cancelation_radius")
        );
        assert_eq!(
            name(ChannelParams {
                plant: NominalPlant::Joint {
                    inertia: -1.0,
                    viscous: 0.0,
                    torque_constant: 0.1,
                    gear_ratio: 100.0
                },
                ..base.clone()
            }),
            Some("inertia")
        );
        assert_eq!(
            name(ChannelParams {
                plant: NominalPlant::Continuous {
                    num: vec![1.0, 0.0],
                    den: vec![1.0, 1.0]
                },
                ..base
            }),
            Some("num")
        );
    }

    #[test]
    fn a_state_of_another_design_is_refused_naming_the_field() {
        let design = default_design();
        let mut state = design.rest();
        design.reset_at(&mut state, 0.4);
        assert_eq!(design.check_state(&state), Ok(()));
        // A Q-filter of order 4 makes F_u of three sections, the default order 3 of two.
        let other = ChannelDesign::new(ChannelParams {
            q_filter_order: 4,
            ..ChannelParams::default()
        })
        .unwrap();
        let mismatch = other.check_state(&state).unwrap_err();
        assert_eq!(
            mismatch.to_string(),
            "field 'f_u_advanced.sections': the states of 2 second-order sections, the filter \
             has 3"
        );
    }

    #[test]
    fn designed_coefficients_are_exposed() {
        let design = default_design();
        assert_eq!(design.a().coeffs.len(), 3);
        assert_eq!(design.b().coeffs[0], 0.0);
        assert!((design.f_u().dc_gain() - 1.0).abs() < 1e-12);
        assert_eq!(design.q_d().den.coeffs.len(), 4);
        assert_eq!(design.f_y().num.coeffs.len(), 6);
        assert!(design.r().dc_gain().abs() < 1e-12);
        assert_eq!(design.s().coeffs.len(), 3);
        assert_eq!(design.t().coeffs.len(), 3);
        assert_eq!(design.closed_loop().coeffs.len(), 5);
        assert_eq!(design.q_f().tf.num.coeffs.len(), 4);
    }
}
