//! The adaptive law in closed loop with an exact rigid arm carrying an unknown payload:
//! the Lyapunov function (39), evaluated with the true mass matrix and the true payload
//! parameters, does not increase (41), and the tracking error decays.

use adaptive_control::{AdaptiveController, AdaptiveGains, ArmModel, BasePose};
use rigid_arm::payload::PhysicalBounds;
use rigid_arm::{DynamicParameters, JointVector, PayloadParameters, RigidArm};

mod common;
use common::{arm, reference};

/// (q, q̇, θ̂) as one state vector for RK4.
type State = (JointVector, JointVector, DynamicParameters);

struct Loop {
    plant: RigidArm,
    model: RigidArm,
    controller: AdaptiveController,
}

impl Loop {
    /// The law at time `t` in state `s`.
    fn law(&self, t: f64, s: &State) -> adaptive_control::AdaptiveOutput {
        let (q, dq, theta) = s;
        self.controller.evaluate(
            ArmModel::FixedBase(&self.model),
            &BasePose::default(),
            &mut self.model.workspace(),
            q,
            dq,
            &reference(t),
            theta,
        )
    }

    fn rate(&self, t: f64, s: &State) -> State {
        let (q, dq, _) = s;
        let out = self.law(t, s);
        let mut pws = self.plant.workspace();
        let m = self.plant.crba(&mut pws, q);
        let bias = self.plant.rnea(&mut pws, q, dq, &JointVector::zeros());
        let ddq = m.cholesky().unwrap().solve(&(out.torque - bias));
        (*dq, ddq, out.parameter_rate)
    }

    fn lyapunov(&self, t: f64, s: &State, truth: &DynamicParameters) -> f64 {
        let (q, _, theta) = s;
        let out = self.law(t, s);
        let m = self.plant.crba(&mut self.plant.workspace(), q);
        self.controller.tracking_energy(&m, &out) + self.controller.parameter_energy(theta, truth)
    }
}

fn add(s: &State, k: &State, h: f64) -> State {
    (s.0 + h * k.0, s.1 + h * k.1, s.2 + h * k.2)
}

fn run(robust_gain: f64, adaptation_rate: f64) -> (Vec<f64>, f64, f64) {
    let description = arm();
    let truth = PayloadParameters::from_description(&description, 2.0).unwrap();
    let plant = RigidArm::new(&description, &truth).unwrap();
    let model = RigidArm::new(&description, &PayloadParameters::none()).unwrap();
    let initial = PayloadParameters::from_description(&description, 0.5)
        .unwrap()
        .dynamic_parameters();
    let gains = AdaptiveGains {
        lambda: JointVector::repeat(5.0),
        damping: JointVector::repeat(20.0),
        adaptation: DynamicParameters::repeat(adaptation_rate),
        robust_gain,
        boundary_layer: 0.05,
    };
    let controller = AdaptiveController::new(gains, PhysicalBounds::default()).unwrap();
    let lp = Loop {
        plant,
        model,
        controller,
    };
    let theta_true = truth.dynamic_parameters();
    let r0 = reference(0.0);
    let mut s: State = (r0.q + JointVector::repeat(0.05), r0.dq, initial);
    let h = 2e-4;
    let mut t = 0.0;
    let mut v = vec![lp.lyapunov(t, &s, &theta_true)];
    let first_error = (s.0 - reference(0.0).q).amax();
    let mut late_error: f64 = 0.0;
    for step in 0..10_000 {
        let k1 = lp.rate(t, &s);
        let k2 = lp.rate(t + h / 2.0, &add(&s, &k1, h / 2.0));
        let k3 = lp.rate(t + h / 2.0, &add(&s, &k2, h / 2.0));
        let k4 = lp.rate(t + h, &add(&s, &k3, h));
        s = (
            s.0 + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
            s.1 + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
            s.2 + h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2),
        );
        t += h;
        if step % 50 == 49 {
            v.push(lp.lyapunov(t, &s, &theta_true));
        }
        if t > 1.5 {
            late_error = late_error.max((s.0 - reference(t).q).amax());
        }
    }
    (v, first_error, late_error)
}

fn assert_non_increasing(v: &[f64], what: &str) {
    for (i, w) in v.windows(2).enumerate() {
        assert!(
            w[1] <= w[0] * (1.0 + 1e-9) + 1e-12,
            "{what}: V rose from {} to {} at sample {i}",
            w[0],
            w[1]
        );
    }
    assert!(
        v.last().unwrap() < &(0.5 * v[0]),
        "{what}: V fell only from {} to {}",
        v[0],
        v.last().unwrap()
    );
}

#[test]
fn lyapunov_function_does_not_increase_and_adaptation_pays() {
    let (v, first, late) = run(0.0, 0.5);
    assert_non_increasing(&v, "without the switching term");
    assert!(late < 0.5 * first, "tracking error {first} -> {late}");
    // The same loop with the payload estimate frozen at its wrong start value tracks worse.
    let (_, _, frozen) = run(0.0, 1e-12);
    assert!(
        late < 0.8 * frozen,
        "adaptive {late} vs frozen estimate {frozen}"
    );
}

#[test]
fn the_switching_term_keeps_the_lyapunov_function_non_increasing() {
    let (v, first, late) = run(0.5, 0.5);
    assert_non_increasing(&v, "with the switching term");
    assert!(late < 0.5 * first, "tracking error {first} -> {late}");
}

/// Gains of a stable law without the switching term.
fn plain_gains() -> AdaptiveGains {
    AdaptiveGains {
        lambda: JointVector::repeat(5.0),
        damping: JointVector::repeat(20.0),
        adaptation: DynamicParameters::repeat(0.5),
        robust_gain: 0.0,
        boundary_layer: 0.05,
    }
}

#[test]
fn gains_that_make_the_law_unstable_are_refused_by_name() {
    let gains = plain_gains();
    let mut bad = gains.clone();
    bad.lambda[3] = 0.0;
    let err = AdaptiveController::new(bad, PhysicalBounds::default()).unwrap_err();
    assert!(err.contains("Lambda[4]"), "{err}");
    let mut bad = gains.clone();
    bad.damping[0] = -1.0;
    assert!(AdaptiveController::new(bad, PhysicalBounds::default())
        .unwrap_err()
        .contains("E[1]"));
    let mut bad = gains;
    bad.adaptation[9] = f64::NAN;
    assert!(AdaptiveController::new(bad, PhysicalBounds::default())
        .unwrap_err()
        .contains("Gamma_inv[10]"));
}

#[test]
fn only_an_estimate_the_projection_leaves_as_it_is_is_one_of_the_law() {
    let law = AdaptiveController::new(plain_gains(), PhysicalBounds::default()).unwrap();
    let theta = PayloadParameters::from_description(&arm(), 0.5)
        .unwrap()
        .dynamic_parameters();
    let start = law.start_estimate(&theta).unwrap();
    law.check_estimate(&start).unwrap();
    let mut negative_mass = start;
    negative_mass[0] = -3.0;
    let err = law.check_estimate(&negative_mass).unwrap_err();
    assert!(err.contains("not physically consistent"), "{err}");
    // The projection moves such an estimate onto one the law accepts.
    law.check_estimate(&law.start_estimate(&negative_mass).unwrap())
        .unwrap();
}
