//! The joint servo `K = S / R` with integral action (56), designed by pole
//! placement `A R + B S = A_c A_o` (57), and run in Åström's anti-windup
//! form.

use std::f64::consts::PI;

use clone_from::CloneFrom;
use nalgebra::{Complex, DMatrix, DVector, SVD};

use crate::error::{require_positive, DesignError, StateMismatch};
use crate::filter::{Filter, FilterState, Fir, FirState};
use crate::poly::{Poly, Zpk};
use crate::zoh::DiscretePlant;

/// The Sylvester matrix (after scaling its columns to unit length) must have
/// a reciprocal condition number above this; below it `A (1 - z^-1)` and
/// `B` are numerically not coprime (a near pole-zero cancellation, or a zero
/// of `B` at `z = 1`) and `R`, `S` would be meaningless.
pub const MIN_RECIPROCAL_CONDITION: f64 = 1e-12;

const SVD_MAX_ITERATIONS: usize = 10_000;

/// Closed-loop pole specification.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoSpec {
    /// Natural frequency of the dominant pole pair (`A_c`), Hz; in
    /// `(0, 1/(4 Ts))`.
    pub bandwidth_hz: f64,
    /// Damping ratio of the dominant pair, > 0 (>= 1 gives two real poles).
    pub damping: f64,
    /// Frequency of the real observer poles (`A_o`), Hz, > 0: each is
    /// `z = exp(-2 pi observer_pole_hz Ts)`, repeated as often as the degree
    /// of `A_o` requires (`deg A + deg B - 2`).
    pub observer_pole_hz: f64,
}

impl Default for ServoSpec {
    fn default() -> Self {
        Self {
            bandwidth_hz: 4.0,
            damping: 0.9,
            observer_pole_hz: 20.0,
        }
    }
}

/// The designed RST controller.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoDesign {
    /// Plant denominator `A` (monic).
    pub a: Poly,
    /// Plant numerator `B` (`B[0] = 0`).
    pub b: Poly,
    /// `R'`, with `R = (1 - z^-1) R'`; degree `deg B - 1`, monic.
    pub r_prime: Poly,
    /// `R = (1 - z^-1) R'` (56), monic with `R(1) = 0`.
    pub r: Poly,
    /// `S`, degree `deg A` (= `deg(A (1 - z^-1)) - 1`) (56).
    pub s: Poly,
    /// `T = A_o S(1) / A_o(1)`, which equals the classic
    /// `A_o A_c(1) / B(1)` (since `B(1) S(1) = A_c(1) A_o(1)` when
    /// `R(1) = 0`) but makes `T(1) = S(1)` hold to round-off, so that the
    /// steady-state error is zero however (57) was rounded. The reference
    /// enters through the observer polynomial, so `y/r = B T / (A_c A_o) =
    /// B A_c(1) / (B(1) A_c)`: unit DC gain, no observer dynamics.
    pub t: Poly,
    /// Controller polynomial `A_c` (57), degree 2.
    pub a_c: Poly,
    /// Observer polynomial `A_o` (57).
    pub a_o: Poly,
    /// `A_c A_o`, the requested closed-loop characteristic polynomial.
    pub closed_loop: Poly,
    /// Roots of `A_c`.
    pub controller_poles: Vec<Complex<f64>>,
    /// Roots of `A_o` (one real pole, repeated).
    pub observer_poles: Vec<Complex<f64>>,
    /// Reciprocal condition number of the column-scaled Sylvester matrix.
    pub reciprocal_condition: f64,
    /// Sample time in seconds.
    pub sample_time: f64,
}

fn pole_pair(bandwidth_hz: f64, damping: f64, sample_time: f64) -> [Complex<f64>; 2] {
    let omega = 2.0 * PI * bandwidth_hz;
    let continuous = if damping < 1.0 {
        let imaginary = omega * (1.0 - damping * damping).sqrt();
        [
            Complex::new(-damping * omega, imaginary),
            Complex::new(-damping * omega, -imaginary),
        ]
    } else {
        let spread = (damping * damping - 1.0).sqrt();
        [
            Complex::new(-omega * (damping - spread), 0.0),
            Complex::new(-omega * (damping + spread), 0.0),
        ]
    };
    continuous.map(|s| (s * sample_time).exp())
}

/// Designs `R`, `S`, `T` for `plant` (57): solves
/// `A (1 - z^-1) R' + B S = A_c A_o` through the Sylvester (resultant)
/// matrix of `(A (1 - z^-1), B)`, with the minimal degrees
/// `deg S = deg A`, `deg R' = deg B - 1`, `deg A_c A_o = deg A + deg B`.
pub fn design_servo(plant: &DiscretePlant, spec: &ServoSpec) -> Result<ServoDesign, DesignError> {
    let sample_time = require_positive("sample_time", plant.sample_time)?;
    require_positive("bandwidth_hz", spec.bandwidth_hz)?;
    let limit = 0.25 / sample_time;
    if spec.bandwidth_hz >= limit {
        return Err(DesignError::invalid(
            "bandwidth_hz",
            format!(
                "must be below half the Nyquist frequency, {limit} Hz; got {}",
                spec.bandwidth_hz
            ),
        ));
    }
    require_positive("damping", spec.damping)?;
    require_positive("observer_pole_hz", spec.observer_pole_hz)?;
    let a = plant.den.trimmed();
    let b = plant.num.trimmed();
    if a.coeffs[0] != 1.0 || !a.is_finite() {
        return Err(DesignError::invalid(
            "a",
            "the plant denominator must be monic",
        ));
    }
    if !b.is_finite() || b.is_zero() || b.coeffs[0] != 0.0 {
        return Err(DesignError::invalid(
            "b",
            "the plant numerator must be finite, non-zero and start with a delay (B[0] = 0)",
        ));
    }
    let b_dc = b.dc_gain();
    if b_dc.abs() <= 1e-12 * b.max_abs_coeff() {
        return Err(DesignError::invalid(
            "b",
            "the plant has a zero at z = 1 (no DC gain): integral action is impossible",
        ));
    }

    let a_integrating = &a * &Poly::difference();
    let degree_a = a_integrating.degree();
    let degree_b = b.degree();
    let size = degree_a + degree_b;
    if size < 3 {
        return Err(DesignError::invalid(
            "plant",
            "the plant order is too low for a second-order controller polynomial",
        ));
    }
    let observer_degree = size - 3;

    let controller_poles = pole_pair(spec.bandwidth_hz, spec.damping, sample_time).to_vec();
    let observer_radius = (-2.0 * PI * spec.observer_pole_hz * sample_time).exp();
    if !(0.0..1.0).contains(&observer_radius) {
        return Err(DesignError::invalid(
            "observer_pole_hz",
            format!("gives the pole z = {observer_radius}, not inside the unit circle"),
        ));
    }
    let observer_poles = vec![Complex::new(observer_radius, 0.0); observer_degree];
    let a_c = Poly::from_roots(&controller_poles)?;
    let a_o = Poly::from_roots(&observer_poles)?;
    let closed_loop = &a_c * &a_o;

    // Unknowns [r'_0 .. r'_(degB-1), s_0 .. s_(degA'-1)]; equation i is the
    // coefficient of z^-i, i = 0 .. size-1.
    let mut sylvester = DMatrix::<f64>::zeros(size, size);
    for j in 0..degree_b {
        for (i, &c) in a_integrating.coeffs.iter().enumerate() {
            sylvester[(i + j, j)] = c;
        }
    }
    for j in 0..degree_a {
        for (i, &c) in b.coeffs.iter().enumerate() {
            sylvester[(i + j, degree_b + j)] = c;
        }
    }
    // Unit columns: the condition number then measures how close the two
    // polynomials are to a common factor, not the units of B (B ~ 1e-4 at
    // 1 ms would otherwise dominate it).
    let column_norms: Vec<f64> = (0..size).map(|j| sylvester.column(j).norm()).collect();
    for (j, norm) in column_norms.iter().enumerate() {
        sylvester.column_mut(j).unscale_mut(*norm);
    }
    let singular_values = SVD::try_new(
        sylvester.clone(),
        false,
        false,
        f64::EPSILON,
        SVD_MAX_ITERATIONS,
    )
    .ok_or_else(|| DesignError::numerical("servo design", "the SVD did not converge"))?
    .singular_values;
    let largest = singular_values.max();
    let smallest = singular_values.min();
    let reciprocal_condition = if largest > 0.0 {
        smallest / largest
    } else {
        0.0
    };
    if reciprocal_condition.is_nan() || reciprocal_condition < MIN_RECIPROCAL_CONDITION {
        return Err(DesignError::numerical(
            "servo design",
            format!(
                "the Sylvester matrix of A(1 - z^-1) and B is near singular (reciprocal \
                 condition {reciprocal_condition:e} < {MIN_RECIPROCAL_CONDITION:e}): the \
                 plant has a near pole-zero cancellation"
            ),
        ));
    }
    let mut right_side = DVector::<f64>::zeros(size);
    for (i, &c) in closed_loop.coeffs.iter().enumerate().take(size) {
        right_side[i] = c;
    }
    let singular = || DesignError::numerical("servo design", "the Sylvester matrix is singular");
    let lu = sylvester.clone().lu();
    let mut scaled = lu.solve(&right_side).ok_or_else(singular)?;
    // Iterative refinement: with poles clustered near z = 1 the plain LU
    // solution satisfies (57) only to ~1e-13; two refinement steps bring the
    // residual down to round-off, which the pole-placement tests resolve.
    for _ in 0..2 {
        let residual = &right_side - &sylvester * &scaled;
        scaled += lu.solve(&residual).ok_or_else(singular)?;
    }
    let solution: Vec<f64> = scaled
        .iter()
        .zip(&column_norms)
        .map(|(x, norm)| x / norm)
        .collect();
    let r_prime = Poly::new(solution[..degree_b].to_vec());
    let s = Poly::new(solution[degree_b..].to_vec());
    let r = &r_prime * &Poly::difference();
    // T(1) = S(1) exactly (up to one rounding), rather than the
    // mathematically equal A_c(1) A_o(1) / B(1): with R(1) = 0 the steady
    // state is T(1) r = S(1) y, so this makes y = r independent of the
    // round-off in solving (57) (which left ~2e-11 relative with the
    // classic form, cancellation in A_c(1) and B(1) at 1 ms).
    let t = a_o.scale(s.dc_gain() / a_o.dc_gain());

    let achieved = &(&a * &r) + &(&b * &s);
    let residual = (&achieved - &closed_loop).max_abs_coeff();
    let scale = (&a * &r).max_abs_coeff().max((&b * &s).max_abs_coeff());
    if residual.is_nan() || residual > 1e-9 * scale {
        return Err(DesignError::numerical(
            "servo design",
            format!("the pole-placement equation is solved only to {residual:e}"),
        ));
    }
    Ok(ServoDesign {
        a,
        b,
        r_prime,
        r,
        s,
        t,
        a_c,
        a_o,
        closed_loop,
        controller_poles,
        observer_poles,
        reciprocal_condition,
        sample_time,
    })
}

impl ServoDesign {
    /// The low-frequency lag of the reference response, s: the group delay at DC of
    /// `y/r = B T / (A R + B S) = B S(1) / (A_c A_o(1))` (with `T = A_o S(1) / A_o(1)`,
    /// `A_o` cancels). A reference advanced by it, `r + lag dr/dt`, is followed without
    /// that lag to first order in the frequency.
    pub fn reference_lag(&self) -> f64 {
        // With w = z^-1 = exp(-s T): P(w) = P(1) - P'(1) s T + ..., P' = d/dw.
        let value = |p: &Poly| p.coeffs.iter().sum::<f64>();
        let slope = |p: &Poly| {
            p.coeffs
                .iter()
                .enumerate()
                .map(|(k, c)| k as f64 * c)
                .sum::<f64>()
        };
        self.sample_time * (slope(&self.b) / value(&self.b) - slope(&self.a_c) / value(&self.a_c))
    }
}

/// The runtime RST controller in Åström's anti-windup form
/// `A_o v = T r - S y + (A_o - R) u`, `u = sat(v)`:
/// without saturation (`u = v`) it is `R v = T r - S y`; with it, the
/// controller state is driven by the actually applied `u`, so the integrator
/// in `R` cannot wind up and the recovery from saturation is governed by the
/// stable `A_o`. It holds the filters; their memory is a [`ServoState`].
///
/// Use: `let v = servo.step(&mut state, reference, measurement);` compute
/// what is actually applied, then `state.applied(u)` before the next step.
/// Without the `applied` call the servo assumes `u = v` (no saturation).
#[derive(Debug, Clone, PartialEq)]
pub struct Servo {
    reference_path: Fir,
    measurement_path: Fir,
    applied_path: Fir,
    observer: Filter,
}

/// The signal memory of a [`Servo`].
#[derive(Debug, CloneFrom, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ServoState {
    reference_path: FirState,
    measurement_path: FirState,
    applied_path: FirState,
    observer: FilterState,
    pending_applied: f64,
}

impl Servo {
    /// The runtime controller for `design`.
    pub fn new(design: &ServoDesign) -> Result<Self, DesignError> {
        let mut feedback = &design.a_o - &design.r;
        // Both are monic, so the leading coefficient is zero by construction;
        // write it as exactly zero so that the u path is strictly causal.
        feedback.coeffs[0] = 0.0;
        let observer = Filter::from_zpk(&Zpk {
            zeros: Vec::new(),
            poles: design.observer_poles.clone(),
            gain: 1.0,
            delay: 0,
        })?;
        Ok(Self {
            reference_path: Fir::new(&design.t.coeffs),
            measurement_path: Fir::new(&design.s.coeffs),
            applied_path: Fir::new(&feedback.coeffs[1..]),
            observer,
        })
    }

    /// The memory of the controller at rest (allocates; `step` does not).
    pub fn rest(&self) -> ServoState {
        ServoState {
            reference_path: self.reference_path.rest(),
            measurement_path: self.measurement_path.rest(),
            applied_path: self.applied_path.rest(),
            observer: self.observer.rest(),
            pending_applied: 0.0,
        }
    }

    /// One sample: returns the unsaturated control `v(k)` for the reference
    /// `r(k)` and measurement `y(k)`.
    pub fn step(&self, state: &mut ServoState, reference: f64, measurement: f64) -> f64 {
        let applied_term = self
            .applied_path
            .step(&mut state.applied_path, state.pending_applied);
        let drive = self
            .reference_path
            .step(&mut state.reference_path, reference)
            - self
                .measurement_path
                .step(&mut state.measurement_path, measurement)
            + applied_term;
        let v = self.observer.step(&mut state.observer, drive);
        state.pending_applied = v;
        v
    }

    /// Whether `state`, given from outside, is a memory of this controller;
    /// the error names the path that does not fit.
    pub fn check_state(&self, state: &ServoState) -> Result<(), StateMismatch> {
        let paths = [
            (
                "reference_path",
                &self.reference_path,
                &state.reference_path,
            ),
            (
                "measurement_path",
                &self.measurement_path,
                &state.measurement_path,
            ),
            ("applied_path", &self.applied_path, &state.applied_path),
        ];
        for (name, path, memory) in paths {
            path.check_state(memory).map_err(|e| e.within(name))?;
        }
        self.observer
            .check_state(&state.observer)
            .map_err(|e| e.within("observer"))
    }
}

impl ServoState {
    /// Reports the value actually applied after the last `step` (e.g. the
    /// saturated `v`). Non-finite values are ignored, so that a fault
    /// elsewhere cannot poison the controller state.
    pub fn applied(&mut self, u_applied: f64) {
        if u_applied.is_finite() {
            self.pending_applied = u_applied;
        }
    }

    /// Zeroes all state.
    pub fn reset(&mut self) {
        self.reference_path.reset();
        self.measurement_path.reset();
        self.applied_path.reset();
        self.observer.reset();
        self.pending_applied = 0.0;
    }

    /// Sets the state to rest at the angle `position` (reference and
    /// measurement both `position` forever, nothing applied), so that a servo
    /// started away from zero commands `v = 0` rather than a start-up kick:
    /// `T(1) = S(1)` makes `T r - S y` vanish there, and the observer
    /// recursion then rests at zero.
    pub fn settle(&mut self, position: f64) {
        self.reset();
        self.reference_path.settle(position);
        self.measurement_path.settle(position);
    }

    /// Whether every state variable is finite.
    pub fn is_finite(&self) -> bool {
        self.reference_path.is_finite()
            && self.measurement_path.is_finite()
            && self.applied_path.is_finite()
            && self.observer.is_finite()
            && self.pending_applied.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::zoh::{joint_module, zoh, ContinuousTf};

    use crate::exact_plant::ExactPlant;

    const TS: f64 = 1e-3;

    fn default_joint() -> DiscretePlant {
        zoh(&joint_module(0.05, 0.02, 0.1, 100.0).unwrap(), TS).unwrap()
    }

    fn check_pole_placement(plant: &DiscretePlant, spec: &ServoSpec) -> ServoDesign {
        let design = design_servo(plant, spec).unwrap();
        let achieved = &(&design.a * &design.r) + &(&design.b * &design.s);
        // To 1e-12 of the largest coefficient, or to the round-off bound of
        // a backward-stable solve, eps (|A| |R| + |B| |S|), where that is
        // larger (when S is large and B small, e.g. a slow zero).
        let scale = design.closed_loop.max_abs_coeff();
        let abs = |p: &Poly| Poly::new(p.coeffs.iter().map(|c| c.abs()).collect());
        let bound = &(&abs(&design.a) * &abs(&design.r)) + &(&abs(&design.b) * &abs(&design.s));
        for (k, (x, y)) in achieved
            .coeffs
            .iter()
            .zip(&design.closed_loop.coeffs)
            .enumerate()
        {
            let tolerance = (1e-12 * scale).max(64.0 * f64::EPSILON * bound.coeffs[k]);
            assert!((x - y).abs() < tolerance, "coefficient {k}: {x} vs {y}");
        }
        // Each requested pole, grouped with its identical copies (the
        // repeated observer pole; the controller pair at damping 1): a root
        // of multiplicity m is only determined to ~eps^(1/m), the centroid of
        // its cluster to ~eps, so the centroid is checked to 1e-9 and the
        // members loosely. The tolerance grows as 1e-15 / rcond for
        // ill-conditioned designs (a slow plant zero near its poles).
        let tolerance = 1e-9_f64.max(1e-15 / design.reciprocal_condition);
        let roots = achieved.roots().unwrap();
        let requested: Vec<Complex<f64>> = design
            .controller_poles
            .iter()
            .chain(&design.observer_poles)
            .copied()
            .collect();
        for pole in &requested {
            let m = requested.iter().filter(|p| *p == pole).count();
            let mut by_distance = roots.clone();
            by_distance.sort_by(|x, y| (x - pole).norm().total_cmp(&(y - pole).norm()));
            let centroid: Complex<f64> = by_distance[..m].iter().sum::<Complex<f64>>() / m as f64;
            assert!(
                (centroid - pole).norm() < tolerance,
                "{pole} (x{m}): {roots:?}"
            );
            let spread = tolerance.powf(1.0 / m as f64).max(1e-3);
            for r in &by_distance[..m] {
                assert!((r - pole).norm() < spread, "{pole} (x{m}): {roots:?}");
            }
        }
        assert!(design.r.dc_gain().abs() <= 1e-15 * design.r.max_abs_coeff());
        assert!((design.r.coeffs[0] - 1.0).abs() < 1e-15);
        // Unit DC gain from r to y of the loop as built,
        // B(1) T(1) / (A(1) R(1) + B(1) S(1)) (= T(1) / S(1) as R(1) = 0).
        // Each value at z = 1 is a coefficient sum that cancels (S(1) ~ 0.04
        // from coefficients ~ 200 for the default joint), so the check is
        // to the round-off of those sums, ~1e-12.
        let at_one = |p: &Poly| p.dc_gain();
        let dc = at_one(&design.b) * at_one(&design.t)
            / (at_one(&design.a) * at_one(&design.r) + at_one(&design.b) * at_one(&design.s));
        let sum_abs: f64 = design.s.coeffs.iter().map(|c| c.abs()).sum();
        let tolerance = 1e-12_f64.max(16.0 * f64::EPSILON * sum_abs / at_one(&design.s).abs());
        assert!((dc - 1.0).abs() < tolerance, "reference DC gain {dc}");
        design
    }

    #[test]
    fn pole_placement_for_the_default_joint() {
        let design = check_pole_placement(&default_joint(), &ServoSpec::default());
        assert_eq!(design.s.coeffs.len(), 3);
        assert_eq!(design.r_prime.coeffs.len(), 2);
        assert_eq!(design.observer_poles.len(), 2);
        assert!(
            design.reciprocal_condition > 1e-8,
            "{}",
            design.reciprocal_condition
        );
    }

    #[test]
    fn pole_placement_for_other_plants_and_specs() {
        let tf = |num: &[f64], den: &[f64]| ContinuousTf::new(num.to_vec(), den.to_vec()).unwrap();
        let plants = [
            zoh(&tf(&[1.0], &[1.0, 0.0, 0.0, 0.0]), 1e-2).unwrap(),
            zoh(&tf(&[1.0, 2.0], &[1.0, 3.0, 4.0, 1.0]), 1e-2).unwrap(),
            zoh(&tf(&[3.0], &[1.0, 2.0]), 1e-2).unwrap(),
            zoh(&joint_module(0.5, 1.0, 0.2, 120.0).unwrap(), 1e-3).unwrap(),
        ];
        for plant in &plants {
            for (bandwidth, damping, observer) in
                [(2.0, 0.7, 10.0), (5.0, 1.0, 30.0), (1.0, 1.5, 8.0)]
            {
                check_pole_placement(
                    plant,
                    &ServoSpec {
                        bandwidth_hz: bandwidth,
                        damping,
                        observer_pole_hz: observer,
                    },
                );
            }
        }
    }

    /// Simulates the servo on the nominal plant with an input disturbance;
    /// returns (outputs, applied inputs).
    fn simulate(
        design: &ServoDesign,
        steps: usize,
        reference: f64,
        disturbance: f64,
        limit: f64,
        anti_windup: bool,
    ) -> (Vec<f64>, Vec<f64>) {
        let plant_model =
            DiscretePlant::from_polys(design.b.clone(), design.a.clone(), TS).unwrap();
        let mut plant = ExactPlant::new(&plant_model);
        let servo = Servo::new(design).unwrap();
        let mut state = servo.rest();
        let mut outputs = Vec::with_capacity(steps);
        let mut inputs = Vec::with_capacity(steps);
        for _ in 0..steps {
            let y = plant.output();
            let v = servo.step(&mut state, reference, y);
            let u = v.clamp(-limit, limit);
            if anti_windup {
                state.applied(u);
            }
            plant.apply(u + disturbance);
            outputs.push(y);
            inputs.push(u);
        }
        (outputs, inputs)
    }

    #[test]
    fn integral_action_removes_a_constant_disturbance() {
        let design = design_servo(&default_joint(), &ServoSpec::default()).unwrap();
        let (outputs, _) = simulate(&design, 5000, 0.5, 0.3, f64::INFINITY, true);
        let last = *outputs.last().unwrap();
        assert!((last - 0.5).abs() < 1e-9, "{last}");
    }

    #[test]
    fn anti_windup_limits_the_overshoot_under_saturation() {
        // A 1 rad step with the current limited to 0.5 A. Measured overshoot:
        // 0.13 % with the anti-windup form; with v fed back as if applied
        // (the integrator winds up) the joint overshoots by 85 rad.
        let design = design_servo(&default_joint(), &ServoSpec::default()).unwrap();
        let (with, inputs) = simulate(&design, 8000, 1.0, 0.0, 0.5, true);
        let (without, _) = simulate(&design, 8000, 1.0, 0.0, 0.5, false);
        assert!(
            inputs.iter().any(|u| u.abs() == 0.5),
            "the test must saturate"
        );
        let overshoot = |ys: &[f64]| ys.iter().fold(f64::MIN, |m, &y| m.max(y)) - 1.0;
        let (o_with, o_without) = (overshoot(&with), overshoot(&without));
        assert!(o_with < 0.05, "anti-windup overshoot {o_with}");
        assert!(
            o_without > 3.0 * o_with.max(0.01),
            "{o_without} vs {o_with}"
        );
        assert!((with.last().unwrap() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn invalid_specs_are_named() {
        let plant = default_joint();
        let err = |spec: ServoSpec| design_servo(&plant, &spec).unwrap_err().parameter();
        let base = ServoSpec::default();
        for bad in [0.0, -1.0, f64::NAN, 250.0, 1e9] {
            assert_eq!(
                err(ServoSpec {
                    bandwidth_hz: bad,
                    ..base.clone()
                }),
                Some("bandwidth_hz")
            );
        }
        for bad in [0.0, -0.5, f64::INFINITY] {
            assert_eq!(
                err(ServoSpec {
                    damping: bad,
                    ..base.clone()
                }),
                Some("damping")
            );
        }
        for bad in [0.0, -3.0, f64::NAN] {
            assert_eq!(
                err(ServoSpec {
                    observer_pole_hz: bad,
                    ..base.clone()
                }),
                Some("observer_pole_hz")
            );
        }
    }

    #[test]
    fn near_common_factor_is_rejected_by_the_conditioning_check() {
        // A = (1 - z^-1)(1 - 0.5 z^-1), B = z^-1 (1 - 0.5 (1 + 1e-15) z^-1)
        let a = Poly::new(vec![1.0, -1.5, 0.5]);
        let b = Poly::new(vec![0.0, 1.0, -0.5 * (1.0 + 1e-15)]);
        let plant = DiscretePlant::from_polys(b, a, TS).unwrap();
        let err = design_servo(&plant, &ServoSpec::default()).unwrap_err();
        assert!(
            matches!(
                err,
                DesignError::Numerical {
                    stage: "servo design",
                    ..
                }
            ),
            "{err}"
        );
        // and a zero at z = 1 is named
        let a = Poly::new(vec![1.0, -0.5]);
        let b = Poly::new(vec![0.0, 1.0, -1.0]);
        let plant = DiscretePlant::from_polys(b, a, TS).unwrap();
        assert_eq!(
            design_servo(&plant, &ServoSpec::default())
                .unwrap_err()
                .parameter(),
            Some("b")
        );
    }
}
