//! Robustness margins of a channel closed around the joint it really drives.
//!
//! The channel is designed on a rigid nominal model, `K_t N / (s (J_n s + b_n))`, but the
//! motor it positions sits behind a compliant gear: a rotor `J_r` on a spring `k`, `c` that
//! carries the link `J_l`, fed by a current amplifier with a first-order lag. Above the
//! joint's anti-resonance the motor feels only `J_r`, so the loop gain there is not the one
//! the design assumed; and a Jacobi master adds one sample of delay to the loop. The two
//! numbers of Landau's robust digital control (Landau and Zito, "Digital Control Systems",
//! 2006, ch. 2.6) say whether the channel survives both:
//!
//! - the **modulus margin** `min |1 + L(e^{jw})|`, the distance of the Nyquist curve from
//!   -1 (0.5 guarantees a gain margin of 2 and a phase margin of 29 degrees);
//! - the **delay margin**, here in whole samples: the smallest number of extra samples of
//!   loop delay for which the closed loop no longer settles (a Jacobi master adds one).
//!
//! Stability is decided from the eigenvalues of the closed loop in state-space form, each
//! piece realised from its own low-order factors (the two-inertia joint from its physical
//! states, the observer filters from their second-order sections); the characteristic
//! polynomial expanded in `z^-1` has roots clustered at `z = 1` that no root finder resolves.

use nalgebra::{Complex, DMatrix, DVector, Schur};

use crate::channel::ChannelDesign;
use crate::error::{require_positive, DesignError};
use crate::poly::{unit_circle_point, Poly, Zpk};
use crate::roots::MAX_SCHUR_ITERATIONS;
use crate::zoh::expm;

/// The robustness the joint layer asks of every channel (issue 10, after Landau): a
/// modulus margin of at least 0.5 ...
pub const REQUIRED_MODULUS_MARGIN: f64 = 0.5;
/// ... and at least this many samples of extra loop delay before the loop fails.
pub const REQUIRED_DELAY_MARGIN: usize = 3;
/// Delays are tried up to this many samples; a loop that survives them all reports it.
pub const MAX_DELAY_TRIED: usize = 20;

/// A closed-loop eigenvalue counts as growing beyond `1 +` this. The observer alone does
/// not feed the angle back (`F_y = Q_d A_n` vanishes at `z = 1`), so the joint's free
/// rotation stays an eigenvalue at `z = 1`, beside the rotor's slow viscous pole: a
/// near-double eigenvalue that the Schur iteration resolves to about 1e-8 (measured on
/// lab9's joint 6). The outer controller closes that loop. A mode that a delay
/// destabilises grows by 1e-3 to 1e-2 per sample at the margin; this bound is an e-fold in
/// a million samples (17 minutes at 1 ms).
const GROWTH_TOLERANCE: f64 = 1e-6;

/// Frequencies of the modulus-margin search: log-spaced from `w = 1e-5` rad/sample to
/// Nyquist, each local minimum then refined.
const FREQUENCY_POINTS: usize = 2000;
const LOWEST_FREQUENCY: f64 = 1e-5;

/// One joint as the motor's position loop sees it: a current amplifier, the rotor, the
/// compliant gear and the link, everything in link-side units (the motor angle divided by
/// `N`, the reflected inertias `N^2 J`).
#[derive(Debug, Clone, PartialEq)]
pub struct FlexibleJoint {
    /// `N^2 J_rotor`, kg m^2.
    pub rotor_inertia: f64,
    /// `N^2 b_rotor`, N m s/rad.
    pub rotor_viscous: f64,
    /// Gear stiffness, N m/rad.
    pub stiffness: f64,
    /// Gear damping, N m s/rad.
    pub damping: f64,
    /// Link-side inertia behind the gear, kg m^2.
    pub link_inertia: f64,
    /// `N K_t`, N m/A.
    pub torque_per_current: f64,
    /// Time constant of the current amplifier, s (0: an ideal amplifier).
    pub current_lag: f64,
}

/// A discrete single-input single-output system `x+ = A x + b u`, `y = c x + d u`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    a: DMatrix<f64>,
    b: DVector<f64>,
    c: DVector<f64>,
    d: f64,
}

impl FlexibleJoint {
    fn validate(&self) -> Result<(), DesignError> {
        require_positive("rotor_inertia", self.rotor_inertia)?;
        require_positive("link_inertia", self.link_inertia)?;
        require_positive("stiffness", self.stiffness)?;
        require_positive("torque_per_current", self.torque_per_current)?;
        for (name, value) in [
            ("rotor_viscous", self.rotor_viscous),
            ("damping", self.damping),
            ("current_lag", self.current_lag),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(DesignError::invalid(
                    name,
                    format!("must be finite and >= 0, got {value}"),
                ));
            }
        }
        Ok(())
    }

    /// The exact zero-order-hold discretisation from current command to motor angle.
    pub fn discretise(&self, sample_time: f64) -> Result<StateSpace, DesignError> {
        self.validate()?;
        require_positive("sample_time", sample_time)?;
        let (jr, jl, k, c) = (
            self.rotor_inertia,
            self.link_inertia,
            self.stiffness,
            self.damping,
        );
        // States [theta, theta', q, q'] and, with a lag, the amplifier current first.
        let lagged = self.current_lag > 0.0;
        let offset = usize::from(lagged);
        let n = 4 + offset;
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = DVector::<f64>::zeros(n);
        let (theta, theta_rate, q, q_rate) = (offset, offset + 1, offset + 2, offset + 3);
        a[(theta, theta_rate)] = 1.0;
        a[(theta_rate, theta)] = -k / jr;
        a[(theta_rate, theta_rate)] = -(self.rotor_viscous + c) / jr;
        a[(theta_rate, q)] = k / jr;
        a[(theta_rate, q_rate)] = c / jr;
        a[(q, q_rate)] = 1.0;
        a[(q_rate, theta)] = k / jl;
        a[(q_rate, theta_rate)] = c / jl;
        a[(q_rate, q)] = -k / jl;
        a[(q_rate, q_rate)] = -c / jl;
        if lagged {
            a[(0, 0)] = -1.0 / self.current_lag;
            a[(theta_rate, 0)] = self.torque_per_current / jr;
            b[0] = 1.0 / self.current_lag;
        } else {
            b[theta_rate] = self.torque_per_current / jr;
        }
        // exp([[A, b], [0, 0]] Ts) = [[Ad, bd], [0, 1]].
        let mut augmented = DMatrix::<f64>::zeros(n + 1, n + 1);
        augmented
            .view_mut((0, 0), (n, n))
            .copy_from(&(&a * sample_time));
        augmented
            .view_mut((0, n), (n, 1))
            .copy_from(&(&b * sample_time));
        let e = expm(&augmented)?;
        let mut c_out = DVector::<f64>::zeros(n);
        c_out[theta] = 1.0;
        Ok(StateSpace {
            a: e.view((0, 0), (n, n)).into_owned(),
            b: e.view((0, n), (n, 1)).column(0).into_owned(),
            c: c_out,
            d: 0.0,
        })
    }
}

impl StateSpace {
    fn gain(d: f64) -> Self {
        Self {
            a: DMatrix::zeros(0, 0),
            b: DVector::zeros(0),
            c: DVector::zeros(0),
            d,
        }
    }

    /// `num(z^-1) / den(z^-1)` with `den[0] = 1`, in controllable canonical form; only for
    /// the low-degree pieces (a section, the servo's `S / R`).
    fn from_ratio(num: &[f64], den: &[f64]) -> Self {
        let n = (num.len().max(den.len())).saturating_sub(1);
        let coefficient = |p: &[f64], k: usize| p.get(k).copied().unwrap_or(0.0);
        let d = coefficient(num, 0);
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = DVector::<f64>::zeros(n);
        let mut c = DVector::<f64>::zeros(n);
        if n > 0 {
            b[0] = 1.0;
            for k in 0..n {
                a[(0, k)] = -coefficient(den, k + 1);
                c[k] = coefficient(num, k + 1) - d * coefficient(den, k + 1);
            }
            for k in 1..n {
                a[(k, k - 1)] = 1.0;
            }
        }
        Self { a, b, c, d }
    }

    /// The factored filter as a series of its first- and second-order sections.
    fn from_zpk(zpk: &Zpk) -> Result<Self, DesignError> {
        let filter = crate::filter::Filter::from_zpk(zpk)?;
        let mut system = Self::gain(filter.gain());
        for section in filter.sections() {
            let den = [1.0, section.a[0], section.a[1]];
            system = system.series(&Self::from_ratio(&section.b, &den));
        }
        if filter.delay() > 0 {
            let mut delay = vec![0.0; filter.delay() + 1];
            delay[filter.delay()] = 1.0;
            system = system.series(&Self::from_ratio(&delay, &[1.0]));
        }
        Ok(system)
    }

    fn order(&self) -> usize {
        self.a.nrows()
    }

    /// `next` after `self`.
    fn series(&self, next: &Self) -> Self {
        let (n1, n2) = (self.order(), next.order());
        let mut a = DMatrix::<f64>::zeros(n1 + n2, n1 + n2);
        a.view_mut((0, 0), (n1, n1)).copy_from(&self.a);
        a.view_mut((n1, n1), (n2, n2)).copy_from(&next.a);
        a.view_mut((n1, 0), (n2, n1))
            .copy_from(&(&next.b * self.c.transpose()));
        let mut b = DVector::<f64>::zeros(n1 + n2);
        b.rows_mut(0, n1).copy_from(&self.b);
        b.rows_mut(n1, n2).copy_from(&(&next.b * self.d));
        let mut c = DVector::<f64>::zeros(n1 + n2);
        c.rows_mut(0, n1).copy_from(&(&self.c * next.d));
        c.rows_mut(n1, n2).copy_from(&next.c);
        Self {
            a,
            b,
            c,
            d: self.d * next.d,
        }
    }

    /// The value of the transfer function at `z`.
    pub fn eval(&self, z: Complex<f64>) -> Complex<f64> {
        let n = self.order();
        if n == 0 {
            return Complex::new(self.d, 0.0);
        }
        let resolvent = DMatrix::<Complex<f64>>::from_fn(n, n, |i, j| {
            let diagonal = if i == j { z } else { Complex::new(0.0, 0.0) };
            diagonal - self.a[(i, j)]
        });
        let rhs = self.b.map(|x| Complex::new(x, 0.0));
        match resolvent.lu().solve(&rhs) {
            Some(x) => {
                x.iter()
                    .zip(self.c.iter())
                    .map(|(xi, ci)| xi * *ci)
                    .sum::<Complex<f64>>()
                    + self.d
            }
            // z is a pole of the system: its response is unbounded there.
            None => Complex::new(f64::INFINITY, 0.0),
        }
    }
}

/// The margins of one loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopMargins {
    /// Whether no mode of the loop grows with no extra delay (the observer alone leaves
    /// the joint's free rotation to the outer controller).
    pub stable: bool,
    /// `min |1 + L|` over the unit circle (meaningful when `stable`).
    pub modulus_margin: f64,
    /// The smallest number of extra samples of loop delay for which a mode of the loop
    /// grows (0 when one grows without extra delay; [`MAX_DELAY_TRIED`] + 1 when it survives
    /// every delay tried).
    pub delay_margin: usize,
    /// The highest frequency at which `|L| = 1`, Hz (0 if `|L|` never reaches 1).
    pub crossover_hz: f64,
}

impl LoopMargins {
    /// Whether these margins meet [`REQUIRED_MODULUS_MARGIN`] and [`REQUIRED_DELAY_MARGIN`].
    pub fn are_sufficient(&self) -> bool {
        self.stable
            && self.modulus_margin >= REQUIRED_MODULUS_MARGIN
            && self.delay_margin >= REQUIRED_DELAY_MARGIN
    }
}

/// Which of the channel's two feedbacks are closed (its `enable_servo` and `enable_dob`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feedbacks {
    /// The servo alone.
    Servo,
    /// The servo and the disturbance observer.
    ServoAndObserver,
    /// The disturbance observer alone (the servo's command is not applied).
    Observer,
}

impl Feedbacks {
    /// Every combination that closes a loop.
    pub const ALL: [Self; 3] = [Self::Servo, Self::ServoAndObserver, Self::Observer];

    /// The combinations a channel with these feedbacks available can close.
    pub fn available(servo: bool, observer: bool) -> Vec<Self> {
        Self::ALL
            .into_iter()
            .filter(|f| (!f.servo() || servo) && (!f.observer() || observer))
            .collect()
    }

    fn servo(self) -> bool {
        self != Self::Observer
    }

    fn observer(self) -> bool {
        self != Self::Servo
    }
}

/// The channel's feedback from the measured angle to the current command, linearised (no
/// saturation, no clamp of the estimate): the servo's `-S / R`, and with the observer
/// `u = -S/R y - F_y y + F_u u`.
struct Feedback {
    servo: StateSpace,
    observer: Option<(StateSpace, StateSpace)>,
    s: Poly,
    r: Poly,
    f_y: Zpk,
    f_u: Zpk,
    with_servo: bool,
}

impl Feedback {
    fn new(design: &ChannelDesign, feedbacks: Feedbacks) -> Result<Self, DesignError> {
        let with_observer = feedbacks.observer();
        let s = design.s().clone();
        let r = design.r().clone();
        let servo = if feedbacks.servo() {
            let negative_s: Vec<f64> = s.coeffs.iter().map(|c| -c).collect();
            StateSpace::from_ratio(&negative_s, &r.coeffs)
        } else {
            StateSpace::gain(0.0)
        };
        let f_y = design.dob().f_y.zpk.clone();
        let f_u = design.dob().f_u.zpk.clone();
        let observer = if with_observer {
            Some((StateSpace::from_zpk(&f_y)?, StateSpace::from_zpk(&f_u)?))
        } else {
            None
        };
        Ok(Self {
            servo,
            observer,
            s,
            r,
            f_y,
            f_u,
            with_servo: feedbacks.servo(),
        })
    }

    /// `K(z)` with `u = -K y`.
    fn eval(&self, z: Complex<f64>) -> Complex<f64> {
        let servo = if self.with_servo {
            self.s.eval(z) / self.r.eval(z)
        } else {
            Complex::new(0.0, 0.0)
        };
        match self.observer {
            None => servo,
            Some(_) => (servo + self.f_y.eval(z)) / (1.0 - self.f_u.eval(z)),
        }
    }

    /// The closed loop's largest eigenvalue modulus with `delay` extra samples between
    /// the command and the plant.
    fn closed_loop_radius(&self, plant: &StateSpace, delay: usize) -> Result<f64, DesignError> {
        let empty = StateSpace::gain(0.0);
        let (f_y, f_u) = match &self.observer {
            Some((f_y, f_u)) => (f_y, f_u),
            None => (&empty, &empty),
        };
        let sign = if self.observer.is_some() { 1.0 } else { 0.0 };
        let sizes = [
            plant.order(),
            self.servo.order(),
            f_y.order(),
            f_u.order(),
            delay,
        ];
        let mut offsets = [0; 6];
        for (k, size) in sizes.iter().enumerate() {
            offsets[k + 1] = offsets[k] + size;
        }
        let total = offsets[5];
        // y = c_p x_p; u = v - f_y + f_u with v = c_s x_s + d_s y, f_y = c_f x_f + d_f y,
        // f_u = c_g x_g (F_u is strictly proper).
        let mut y = DVector::<f64>::zeros(total);
        y.rows_mut(offsets[0], sizes[0]).copy_from(&plant.c);
        let mut u = &y * (self.servo.d - sign * f_y.d);
        u.rows_mut(offsets[1], sizes[1])
            .axpy(1.0, &self.servo.c, 1.0);
        u.rows_mut(offsets[2], sizes[2]).axpy(-sign, &f_y.c, 1.0);
        u.rows_mut(offsets[3], sizes[3]).axpy(sign, &f_u.c, 1.0);
        let applied = if delay == 0 {
            u.clone()
        } else {
            let mut last = DVector::<f64>::zeros(total);
            last[offsets[4] + delay - 1] = 1.0;
            last
        };
        let mut m = DMatrix::<f64>::zeros(total, total);
        let mut block = |k: usize, system: &StateSpace, input: &DVector<f64>| {
            let (o, n) = (offsets[k], sizes[k]);
            if n == 0 {
                return;
            }
            m.view_mut((o, o), (n, n)).copy_from(&system.a);
            let coupling = &system.b * input.transpose();
            let mut rows = m.rows_mut(o, n);
            rows += coupling;
        };
        block(0, plant, &applied);
        block(1, &self.servo, &y);
        block(2, f_y, &y);
        block(3, f_u, &u);
        if delay > 0 {
            let o = offsets[4];
            m.row_mut(o).copy_from(&u.transpose());
            for j in 1..delay {
                m[(o + j, o + j - 1)] = 1.0;
            }
        }
        // nalgebra's complex_eigenvalues() iterates without a bound; the iteration limit
        // makes a loop matrix that defeats the QR sweeps an error, not a hang.
        let size = m.nrows();
        let eigenvalues = Schur::try_new(m, f64::EPSILON, MAX_SCHUR_ITERATIONS)
            .map(|schur| schur.complex_eigenvalues())
            .ok_or_else(|| {
                DesignError::numerical(
                    "margins",
                    format!(
                        "the closed loop's eigenvalues ({size} x {size}) did not converge in {MAX_SCHUR_ITERATIONS} iterations"
                    ),
                )
            })?;
        if eigenvalues
            .iter()
            .any(|e| !e.re.is_finite() || !e.im.is_finite())
        {
            return Err(DesignError::numerical(
                "margins",
                "the closed loop's eigenvalues did not converge",
            ));
        }
        Ok(eigenvalues.iter().fold(0.0, |r, e| r.max(e.norm())))
    }
}

/// The margins of `design` closed around `joint` through `feedbacks`.
pub fn loop_margins(
    design: &ChannelDesign,
    joint: &FlexibleJoint,
    feedbacks: Feedbacks,
) -> Result<LoopMargins, DesignError> {
    let sample_time = design.params().sample_time;
    let plant = joint.discretise(sample_time)?;
    let feedback = Feedback::new(design, feedbacks)?;
    let open_loop = |w: f64| {
        let z = Complex::from_polar(1.0, w);
        plant.eval(z) * feedback.eval(z)
    };
    let distance = |w: f64| (1.0 + open_loop(w)).norm();

    let ratio = (std::f64::consts::PI / LOWEST_FREQUENCY).powf(1.0 / (FREQUENCY_POINTS - 1) as f64);
    let grid: Vec<f64> = (0..FREQUENCY_POINTS)
        .map(|k| (LOWEST_FREQUENCY * ratio.powi(k as i32)).min(std::f64::consts::PI))
        .collect();
    let responses: Vec<Complex<f64>> = grid.iter().map(|&w| open_loop(w)).collect();
    let values: Vec<f64> = responses.iter().map(|l| (1.0 + l).norm()).collect();
    let mut modulus_margin = f64::INFINITY;
    for k in 0..grid.len() {
        let left = if k == 0 { f64::INFINITY } else { values[k - 1] };
        let right = values.get(k + 1).copied().unwrap_or(f64::INFINITY);
        if values[k] <= left && values[k] <= right {
            let low = grid[k.saturating_sub(1)];
            let high = grid[(k + 1).min(grid.len() - 1)];
            modulus_margin = modulus_margin.min(golden_minimum(&distance, low, high));
        }
    }
    let crossover_hz = (1..grid.len())
        .rev()
        .find(|&k| (responses[k - 1].norm() - 1.0) * (responses[k].norm() - 1.0) <= 0.0)
        .map_or(0.0, |k| {
            grid[k] / (2.0 * std::f64::consts::PI * sample_time)
        });

    let mut delay_margin = MAX_DELAY_TRIED + 1;
    for delay in 0..=MAX_DELAY_TRIED {
        if feedback.closed_loop_radius(&plant, delay)? > 1.0 + GROWTH_TOLERANCE {
            delay_margin = delay;
            break;
        }
    }
    Ok(LoopMargins {
        stable: delay_margin > 0,
        modulus_margin,
        delay_margin,
        crossover_hz,
    })
}

/// The worst margins of a channel over several joints (a range of link inertias) and
/// every combination of its feedbacks, and where each was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorstMargins {
    /// The smallest modulus margin (0 where a loop does not settle).
    pub modulus_margin: f64,
    /// The smallest delay margin, samples.
    pub delay_margin: usize,
    /// The link inertia and feedbacks of the smallest modulus margin.
    pub modulus_margin_at: (f64, Feedbacks),
    /// The link inertia and feedbacks of the smallest delay margin.
    pub delay_margin_at: (f64, Feedbacks),
}

impl WorstMargins {
    /// Whether both meet [`REQUIRED_MODULUS_MARGIN`] and [`REQUIRED_DELAY_MARGIN`].
    pub fn are_sufficient(&self) -> bool {
        self.modulus_margin >= REQUIRED_MODULUS_MARGIN && self.delay_margin >= REQUIRED_DELAY_MARGIN
    }
}

/// The worst of [`loop_margins`] over `joints`, each with every combination of
/// `feedbacks`. Without any feedback nothing can lose stability: the margins are those of
/// the open loop, `|1 + 0| = 1` and every delay tried.
pub fn worst_margins(
    design: &ChannelDesign,
    joints: &[FlexibleJoint],
    feedbacks: &[Feedbacks],
) -> Result<WorstMargins, DesignError> {
    if feedbacks.is_empty() {
        return Ok(WorstMargins {
            modulus_margin: 1.0,
            delay_margin: MAX_DELAY_TRIED + 1,
            modulus_margin_at: (f64::NAN, Feedbacks::Servo),
            delay_margin_at: (f64::NAN, Feedbacks::Servo),
        });
    }
    let mut worst = WorstMargins {
        modulus_margin: f64::INFINITY,
        delay_margin: usize::MAX,
        modulus_margin_at: (f64::NAN, Feedbacks::Servo),
        delay_margin_at: (f64::NAN, Feedbacks::Servo),
    };
    for joint in joints {
        for &feedbacks in feedbacks {
            let m = loop_margins(design, joint, feedbacks)?;
            let modulus = if m.stable { m.modulus_margin } else { 0.0 };
            let at = (joint.link_inertia, feedbacks);
            if modulus < worst.modulus_margin {
                worst.modulus_margin = modulus;
                worst.modulus_margin_at = at;
            }
            if m.delay_margin < worst.delay_margin {
                worst.delay_margin = m.delay_margin;
                worst.delay_margin_at = at;
            }
        }
    }
    Ok(worst)
}

/// The minimum of `f` on `[low, high]` by golden-section search (`f` is smooth and
/// unimodal on the bracket a grid minimum gives).
fn golden_minimum(f: &dyn Fn(f64) -> f64, mut low: f64, mut high: f64) -> f64 {
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let mut best = f(low).min(f(high));
    for _ in 0..60 {
        let x1 = high - ratio * (high - low);
        let x2 = low + ratio * (high - low);
        let (f1, f2) = (f(x1), f(x2));
        best = best.min(f1).min(f2);
        if f1 < f2 {
            high = x2;
        } else {
            low = x1;
        }
        if high - low < 1e-12 * high {
            break;
        }
    }
    best
}

/// `L(e^{jw})` at `frequency_hz`: the open loop of `design` around `joint`, for tests and
/// plots.
pub fn open_loop_response(
    design: &ChannelDesign,
    joint: &FlexibleJoint,
    feedbacks: Feedbacks,
    frequency_hz: f64,
) -> Result<Complex<f64>, DesignError> {
    let sample_time = design.params().sample_time;
    let plant = joint.discretise(sample_time)?;
    let feedback = Feedback::new(design, feedbacks)?;
    let z = unit_circle_point(frequency_hz, sample_time);
    Ok(plant.eval(z) * feedback.eval(z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::{ChannelInputs, ChannelParams, NominalPlant};

    const ROTOR: f64 = 160.0 * 160.0 * 3.3e-5;
    const ROTOR_VISCOUS: f64 = 160.0 * 160.0 * 1e-5;

    /// lab9's shoulder joint: the 25 000 N m/rad harmonic drive between a 0.845 kg m^2 rotor
    /// and the arm.
    fn shoulder(link_inertia: f64) -> FlexibleJoint {
        FlexibleJoint {
            rotor_inertia: ROTOR,
            rotor_viscous: ROTOR_VISCOUS,
            stiffness: 25_000.0,
            damping: 14.5327,
            link_inertia,
            torque_per_current: 16.0,
            current_lag: 2e-4,
        }
    }

    fn design(inertia: f64, bandwidth: f64, observer: f64) -> ChannelDesign {
        design_damped(inertia, bandwidth, observer, 1.0)
    }

    fn design_damped(inertia: f64, bandwidth: f64, observer: f64, damping: f64) -> ChannelDesign {
        ChannelDesign::new(ChannelParams {
            plant: NominalPlant::Joint {
                inertia,
                viscous: ROTOR_VISCOUS,
                torque_constant: 0.1,
                gear_ratio: 160.0,
            },
            q_filter_cutoff_hz: 2.0,
            servo_bandwidth_hz: bandwidth,
            servo_damping: damping,
            observer_pole_hz: observer,
            i_max: 1e9,
            ..ChannelParams::default()
        })
        .unwrap()
    }

    /// The runtime channel (the FMU's own code) closed around the discretised joint with
    /// `delay` extra samples between its command and the joint: the largest |angle| over
    /// the last tenth of `steps`, after a 1 mrad offset at the start.
    fn simulate(
        design: &ChannelDesign,
        joint: &FlexibleJoint,
        feedbacks: Feedbacks,
        delay: usize,
        steps: usize,
    ) -> f64 {
        let plant = joint.discretise(design.params().sample_time).unwrap();
        let mut x = DVector::<f64>::zeros(plant.order());
        let mut channel = design.rest();
        let mut pending = vec![0.0; delay + 1];
        let mut late = 0.0_f64;
        for k in 0..steps {
            let angle = plant.c.dot(&x);
            let out = design.step(
                &mut channel,
                &ChannelInputs {
                    q_ref: 1e-3,
                    q_meas: angle,
                    i_ff: 0.0,
                    enable_dob: feedbacks.observer(),
                    enable_servo: feedbacks.servo(),
                },
            );
            pending.rotate_right(1);
            pending[0] = out.i_cmd;
            x = &plant.a * &x + &plant.b * pending[delay];
            if k >= steps - steps / 10 {
                late = late.max((angle - 1e-3).abs());
            }
        }
        late
    }

    #[test]
    fn the_delay_margin_is_where_the_runtime_loop_stops_settling() {
        // The servo tuned on the whole joint inertia M_ii (the design before the margins)
        // and the one tuned on the rotor; each at a link inertia of lab9's range.
        for (nominal, bandwidth, observer) in [(5.67, 4.0, 20.0), (ROTOR, 3.0, 80.0)] {
            let design = design(nominal, bandwidth, observer);
            for link_inertia in [1.07, 5.5] {
                let joint = shoulder(link_inertia);
                for feedbacks in [Feedbacks::Servo, Feedbacks::ServoAndObserver] {
                    let margins = loop_margins(&design, &joint, feedbacks).unwrap();
                    let dm = margins.delay_margin;
                    assert!((1..=8).contains(&dm), "{margins:?}");
                    // one sample short of the margin the loop settles to its reference...
                    let settled = simulate(&design, &joint, feedbacks, dm - 1, 20_000);
                    assert!(
                        settled < 1e-6,
                        "{nominal} {link_inertia} {feedbacks:?} {dm}: {settled}"
                    );
                    // ... and at the margin it diverges
                    let grown = simulate(&design, &joint, feedbacks, dm, 20_000);
                    assert!(
                        grown > 1e-2,
                        "{nominal} {link_inertia} {feedbacks:?} {dm}: {grown}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_servo_on_the_whole_joint_inertia_lacks_the_margins_the_rotor_servo_has() {
        // The measurement: lab9's shoulder servo designed on M_ii = 5.67 kg m^2
        // crosses over at 68 Hz with a modulus margin of 0.27 and one sample of delay margin;
        // designed on the rotor it keeps both.
        let joint = shoulder(5.67 - ROTOR);
        let old = design_damped(5.67, 4.0, 20.0, 0.9);
        let before = loop_margins(&old, &joint, Feedbacks::Servo).unwrap();
        assert!(before.stable);
        assert_eq!(before.delay_margin, 1);
        assert!((before.modulus_margin - 0.266).abs() < 0.005, "{before:?}");
        assert!((before.crossover_hz - 68.0).abs() < 1.0, "{before:?}");
        let after = loop_margins(&design(ROTOR, 3.0, 80.0), &joint, Feedbacks::Servo).unwrap();
        assert!(after.are_sufficient(), "{after:?}");
    }

    #[test]
    fn the_modulus_margin_is_the_minimum_of_a_dense_sweep() {
        // A sweep 50 times finer than the search's grid, and linear in frequency, finds no
        // point nearer to -1 than the search reports (to the sweep's own resolution).
        let design = design(ROTOR, 3.0, 80.0);
        for link_inertia in [0.5, 2.0, 5.5] {
            let joint = shoulder(link_inertia);
            for feedbacks in Feedbacks::ALL {
                let m = loop_margins(&design, &joint, feedbacks).unwrap();
                let ts = design.params().sample_time;
                let points = 100_000;
                let mut sweep = f64::INFINITY;
                for k in 1..=points {
                    let f = 0.5 / ts * k as f64 / points as f64;
                    let l = open_loop_response(&design, &joint, feedbacks, f).unwrap();
                    sweep = sweep.min((1.0 + l).norm());
                }
                assert!(m.modulus_margin <= sweep + 1e-12, "{m:?} vs {sweep}");
                assert!(m.modulus_margin >= sweep - 1e-3, "{m:?} vs {sweep}");
            }
        }
    }

    #[test]
    fn without_feedback_the_open_loop_margins_are_reported() {
        let design = design(ROTOR, 3.0, 80.0);
        let worst = worst_margins(&design, &[shoulder(2.0)], &[]).unwrap();
        assert_eq!(worst.modulus_margin, 1.0);
        assert_eq!(worst.delay_margin, MAX_DELAY_TRIED + 1);
        assert_eq!(Feedbacks::available(false, true), vec![Feedbacks::Observer]);
        assert_eq!(Feedbacks::available(true, true), Feedbacks::ALL.to_vec());
    }

    #[test]
    fn a_joint_that_is_not_physical_is_refused_by_name() {
        let design = design(ROTOR, 3.0, 80.0);
        for (joint, name) in [
            (
                FlexibleJoint {
                    link_inertia: 0.0,
                    ..shoulder(1.0)
                },
                "link_inertia",
            ),
            (
                FlexibleJoint {
                    stiffness: -1.0,
                    ..shoulder(1.0)
                },
                "stiffness",
            ),
            (
                FlexibleJoint {
                    damping: f64::NAN,
                    ..shoulder(1.0)
                },
                "damping",
            ),
            (
                FlexibleJoint {
                    current_lag: -1e-3,
                    ..shoulder(1.0)
                },
                "current_lag",
            ),
        ] {
            let err = loop_margins(&design, &joint, Feedbacks::Servo).unwrap_err();
            assert_eq!(err.parameter(), Some(name), "{err}");
        }
    }
}
