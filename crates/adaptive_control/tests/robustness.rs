//! The adaptive law in closed loop with an exact rigid arm (lab9, RK4 at 0.2 ms; the law
//! evaluated at every stage, or sampled at 1 ms and held as the FMU runs it): with the exact payload the tracking error goes to zero; with
//! an estimate 100 % off the estimate moves towards the true payload under the persistently
//! exciting multi-sine reference; the switching term (43)-(44) with its boundary layer keeps
//! the sliding variable within eta without chattering, while eta -> 0 chatters.

use adaptive_control::{AdaptiveController, AdaptiveGains, ArmModel, BasePose};
use rigid_arm::payload::PhysicalBounds;
use rigid_arm::{DynamicParameters, JointVector, PayloadParameters, RigidArm};

const STEP: f64 = 2e-4;

mod common;
use common::{arm, reference};

struct Setup {
    true_mass: f64,
    initial_mass: f64,
    adaptation: f64,
    robust_gain: f64,
    boundary_layer: f64,
    seconds: f64,
}

/// Per step: time, |q - q_d|_inf, |xi|_inf, the torque, and the estimated payload mass.
#[derive(Default)]
struct Trace {
    time: Vec<f64>,
    error: Vec<f64>,
    sliding: Vec<f64>,
    torque: Vec<JointVector>,
    mass: Vec<f64>,
}

/// The true arm, the controller's model without the payload, the controller and its
/// initial estimate.
fn parts(setup: &Setup) -> (RigidArm, RigidArm, AdaptiveController, DynamicParameters) {
    let description = arm();
    let truth = PayloadParameters::from_description(&description, setup.true_mass).unwrap();
    let plant = RigidArm::new(&description, &truth).unwrap();
    let model = RigidArm::new(&description, &PayloadParameters::none()).unwrap();
    let initial = PayloadParameters::from_description(&description, setup.initial_mass)
        .unwrap()
        .dynamic_parameters();
    let gains = AdaptiveGains {
        lambda: JointVector::repeat(5.0),
        damping: JointVector::repeat(20.0),
        adaptation: DynamicParameters::repeat(setup.adaptation),
        robust_gain: setup.robust_gain,
        boundary_layer: setup.boundary_layer,
    };
    let controller = AdaptiveController::new(gains, PhysicalBounds::default()).unwrap();
    (plant, model, controller, initial)
}

fn run(setup: &Setup) -> Trace {
    let (plant, model, controller, initial) = parts(setup);
    let mut ws = model.workspace();
    let mut pws = plant.workspace();
    let mut rate = |t: f64, q: &JointVector, dq: &JointVector, theta: &DynamicParameters| {
        let out = controller.evaluate(
            ArmModel::FixedBase(&model),
            &BasePose::default(),
            &mut ws,
            q,
            dq,
            &reference(t),
            theta,
        );
        let m = plant.crba(&mut pws, q);
        let bias = plant.rnea(&mut pws, q, dq, &JointVector::zeros());
        let ddq = m.cholesky().unwrap().solve(&(out.torque - bias));
        (*dq, ddq, out.parameter_rate, out)
    };
    let r0 = reference(0.0);
    let (mut q, mut dq, mut theta) = (r0.q + JointVector::repeat(0.05), r0.dq, initial);
    let mut trace = Trace::default();
    let steps = (setup.seconds / STEP).round() as usize;
    let h = STEP;
    for k in 0..steps {
        let t = k as f64 * h;
        let (a1, b1, c1, out) = rate(t, &q, &dq, &theta);
        trace.time.push(t);
        trace.error.push(out.error.amax());
        trace.sliding.push(out.sliding.amax());
        trace.torque.push(out.torque);
        trace.mass.push(theta[0]);
        let (a2, b2, c2, _) = rate(
            t + h / 2.0,
            &(q + a1 * h / 2.0),
            &(dq + b1 * h / 2.0),
            &(theta + c1 * h / 2.0),
        );
        let (a3, b3, c3, _) = rate(
            t + h / 2.0,
            &(q + a2 * h / 2.0),
            &(dq + b2 * h / 2.0),
            &(theta + c2 * h / 2.0),
        );
        let (a4, b4, c4, _) = rate(t + h, &(q + a3 * h), &(dq + b3 * h), &(theta + c3 * h));
        q += (a1 + 2.0 * a2 + 2.0 * a3 + a4) * (h / 6.0);
        dq += (b1 + 2.0 * b2 + 2.0 * b3 + b4) * (h / 6.0);
        theta += (c1 + 2.0 * c2 + 2.0 * c3 + c4) * (h / 6.0);
    }
    trace
}

/// The law as the FMU runs it: evaluated every `SAMPLE` s from the measurement and held
/// (the estimate updated by Euler over the sample), the arm integrated by RK4 at `STEP`.
const SAMPLE: f64 = 1e-3;

fn run_sampled(setup: &Setup) -> Trace {
    let (plant, model, controller, initial) = parts(setup);
    let mut ws = model.workspace();
    let mut pws = plant.workspace();
    let r0 = reference(0.0);
    let (mut q, mut dq, mut theta) = (r0.q + JointVector::repeat(0.05), r0.dq, initial);
    let mut trace = Trace::default();
    let substeps = (SAMPLE / STEP).round() as usize;
    let samples = (setup.seconds / SAMPLE).round() as usize;
    for k in 0..samples {
        let t = k as f64 * SAMPLE;
        let out = controller.evaluate(
            ArmModel::FixedBase(&model),
            &BasePose::default(),
            &mut ws,
            &q,
            &dq,
            &reference(t),
            &theta,
        );
        trace.time.push(t);
        trace.error.push(out.error.amax());
        trace.sliding.push(out.sliding.amax());
        trace.torque.push(out.torque);
        trace.mass.push(theta[0]);
        theta += out.parameter_rate * SAMPLE;
        let mut accel = |q: &JointVector, dq: &JointVector| {
            let m = plant.crba(&mut pws, q);
            let bias = plant.rnea(&mut pws, q, dq, &JointVector::zeros());
            m.cholesky().unwrap().solve(&(out.torque - bias))
        };
        for _ in 0..substeps {
            let h = STEP;
            let (a1, b1) = (dq, accel(&q, &dq));
            let (a2, b2) = (
                dq + b1 * h / 2.0,
                accel(&(q + a1 * h / 2.0), &(dq + b1 * h / 2.0)),
            );
            let (a3, b3) = (
                dq + b2 * h / 2.0,
                accel(&(q + a2 * h / 2.0), &(dq + b2 * h / 2.0)),
            );
            let (a4, b4) = (dq + b3 * h, accel(&(q + a3 * h), &(dq + b3 * h)));
            q += (a1 + 2.0 * a2 + 2.0 * a3 + a4) * (h / 6.0);
            dq += (b1 + 2.0 * b2 + 2.0 * b3 + b4) * (h / 6.0);
        }
    }
    trace
}

fn late_max(trace: &Trace, values: &[f64], after: f64) -> f64 {
    trace
        .time
        .iter()
        .zip(values)
        .filter(|(t, _)| **t >= after)
        .fold(0.0, |m, (_, v)| m.max(*v))
}

/// Total variation of the torque per second, summed over the joints, N m/s.
fn torque_variation(trace: &Trace, after: f64) -> f64 {
    let mut total = 0.0;
    let mut span = 0.0;
    for k in 1..trace.time.len() {
        if trace.time[k - 1] >= after {
            total += (trace.torque[k] - trace.torque[k - 1]).abs().sum();
            span += trace.time[k] - trace.time[k - 1];
        }
    }
    total / span
}

#[test]
fn with_the_exact_payload_the_tracking_error_goes_to_zero() {
    let trace = run(&Setup {
        true_mass: 0.5,
        initial_mass: 0.5,
        adaptation: 1e-12,
        robust_gain: 0.0,
        boundary_layer: 0.05,
        seconds: 4.0,
    });
    let first = trace.error[0];
    let middle = late_max(&trace, &trace.error, 2.0);
    let last = late_max(&trace, &trace.error, 3.5);
    eprintln!("exact payload: |q - q_d| from {first:.3e} to {middle:.3e} (after 2 s) and {last:.3e} rad (after 3.5 s)");
    assert!(last < 1e-4 * first, "{first} -> {last}");
    assert!(last < 0.1 * middle, "not decaying: {middle} -> {last}");
}

#[test]
fn an_estimate_100_percent_off_moves_towards_the_true_payload() {
    let trace = run(&Setup {
        true_mass: 1.0,
        initial_mass: 2.0,
        adaptation: 2.0,
        robust_gain: 0.0,
        boundary_layer: 0.05,
        seconds: 6.0,
    });
    let start = (trace.mass[0] - 1.0).abs();
    let end = (trace.mass.last().unwrap() - 1.0).abs();
    eprintln!(
        "payload mass estimate: {:.4} -> {:.4} kg (true 1.0)",
        trace.mass[0],
        trace.mass.last().unwrap()
    );
    assert!(end < 0.5 * start, "|m_hat - m| from {start} to {end}");
}

#[test]
fn the_boundary_layer_keeps_xi_within_eta_without_chattering() {
    // rho above what the wrong payload (0.5 kg more than modelled, about 6 N m at the
    // shoulder) costs in torque, so that (44) holds: |xi| reaches the boundary layer and stays
    // inside it. rho / eta = 50 N m s/rad keeps the 1 ms sampled loop stable on the light
    // wrist joints.
    let setup = |eta: f64| Setup {
        true_mass: 1.0,
        initial_mass: 0.5,
        adaptation: 1e-12,
        robust_gain: 10.0,
        boundary_layer: eta,
        seconds: 3.0,
    };
    let eta = 0.2;
    let smooth = run_sampled(&setup(eta));
    let sliding = late_max(&smooth, &smooth.sliding, 1.0);
    let variation = torque_variation(&smooth, 1.0);
    let chattering = run_sampled(&setup(1e-7));
    let chatter = torque_variation(&chattering, 1.0);
    // measured: |xi| <= 0.119 rad/s; 55 N m/s against 3.1e4 N m/s with eta = 1e-7
    eprintln!("eta {eta}: |xi| <= {sliding:.3e} rad/s after 1 s, torque variation {variation:.1} N m/s; eta 1e-7: {chatter:.1} N m/s");
    assert!(
        sliding <= eta,
        "|xi| = {sliding} outside the boundary layer"
    );
    assert!(variation < 100.0, "torque variation {variation} N m/s");
    assert!(
        chatter > 20.0 * variation,
        "eta -> 0 should chatter: {chatter} vs {variation}"
    );
}
