//! The FMI 3.0 instance around the layer's test model, against the model's exact solution
//! x_i(t) = x0_i e^(-k t) and the FMI 3.0 standard's rules on arrays, time and errors.

use dahlquist::Dahlquist;
use fmi2::{Environment, Function, Instance, Logger, Outcome, Refusal, Sink, State, Status};
use fmi3::arrays::Arrays;
use fmi3::{Fmi3, Fmi3Instance};
use std::path::PathBuf;

fn resources() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fmus/dahlquist/resources")
}

fn instance() -> Fmi3Instance<Dahlquist> {
    let env = Environment {
        instance_name: "test".into(),
        resource_dir: Some(resources()),
    };
    let logger = Logger::to_sink(Sink::Fmi3(None, std::ptr::null_mut()), "test", &[], false);
    let token = fmi2::guid::<Dahlquist>().unwrap();
    let inner =
        Instance::<Dahlquist, Fmi3>::new(logger, fmi2::types::CO_SIMULATION, &token, &env).unwrap();
    Fmi3Instance::new(inner).unwrap()
}

/// The same model behind the FMI 2.0 engine.
fn fmi2_twin() -> Instance<Dahlquist> {
    let env = Environment {
        instance_name: "fmi2".into(),
        resource_dir: Some(resources()),
    };
    let logger = Logger::new(None, std::ptr::null_mut(), "fmi2", &[], false);
    let token = fmi2::guid::<Dahlquist>().unwrap();
    Instance::<Dahlquist>::new(logger, fmi2::types::CO_SIMULATION, &token, &env).unwrap()
}

fn vr(name: &str) -> u32 {
    let arrays = Arrays::of(&fmi2::table::<Dahlquist>().unwrap()).unwrap();
    arrays
        .variables
        .iter()
        .position(|v| v.name == name)
        .unwrap_or_else(|| panic!("no variable {name}")) as u32
}

fn ok(outcome: Outcome<Status>) {
    if let Err(Refusal::Refused(e) | Refusal::Error(e) | Refusal::Discard(e)) = outcome {
        panic!("refused: {e}");
    }
}

fn error(outcome: Outcome<Status>) -> String {
    match outcome {
        Err(Refusal::Error(e) | Refusal::Refused(e)) => e,
        Err(Refusal::Discard(e)) => panic!("discarded, not refused: {e}"),
        Ok(_) => panic!("accepted"),
    }
}

fn initialized(start: f64) -> Fmi3Instance<Dahlquist> {
    let mut i = instance();
    ok(i.inner.enter_initialization_mode_at(None, start, None));
    ok(i.inner.exit_initialization_mode());
    i
}

#[test]
fn an_array_moves_whole_and_follows_the_exact_solution() {
    let mut i = instance();
    let x0: Vec<f64> = (1..=10).map(|j| 0.5 * j as f64).collect();
    ok(i.set(Function::SetReal, &[vr("x0")], &x0));
    ok(i.inner.enter_initialization_mode_at(None, 0.0, None));
    ok(i.inner.exit_initialization_mode());
    let mut k = [0.0];
    ok(i.get(Function::GetReal, &[vr("k")], &mut k));
    let (t, h) = (0.0, 0.25);
    let (outcome, flags) = i.do_step(t, h);
    ok(outcome);
    assert_eq!(flags.last_successful_time, 0.25);
    assert!(!flags.event_handling_needed && !flags.early_return && !flags.terminate_simulation);
    // time, then the array, then a scalar, in one call.
    let mut got = [0.0; 12];
    ok(i.get(Function::GetReal, &[vr("time"), vr("x"), vr("k")], &mut got));
    assert_eq!(got[0], 0.25);
    for j in 0..10 {
        let exact = x0[j] * (-k[0] * 0.25).exp();
        assert!(
            (got[1 + j] - exact).abs() <= 1e-15 * exact.abs(),
            "x[{}] = {} not {exact}",
            j + 1,
            got[1 + j]
        );
    }
    assert_eq!(got[11], k[0]);
}

#[test]
fn n_values_must_be_the_elements_of_the_references() {
    let mut i = initialized(0.0);
    let mut short = [0.0; 9];
    let e = error(i.get(Function::GetReal, &[vr("x")], &mut short));
    assert!(
        e.contains("nValues = 9") && e.contains("hold 10 values"),
        "{e}"
    );
}

#[test]
fn every_error_leads_to_the_error_state_and_a_reset_recovers() {
    // FMI 3.0, 2.3.1: "If any function ... returns fmi3Error, the FMU enters state
    // Terminated", an illegal call sequence included (FMI 2.0 leaves the state for those).
    let mut i = instance();
    let outcome = i.inner.do_step(0.0, 0.1);
    let status = i.inner.finish(Function::DoStep, outcome);
    assert_eq!(status, Status::Error);
    assert_eq!(i.inner.state(), State::Error);
    ok(i.inner.reset());
    assert_eq!(i.inner.state(), State::Instantiated);
    // The same call through the FMI 2.0 engine leaves the state as it was.
    let mut two = fmi2_twin();
    let outcome = two.do_step(0.0, 0.1);
    two.finish(Function::DoStep, outcome);
    assert_eq!(two.state(), State::Instantiated);
}

#[test]
fn a_discarded_step_stays_in_step_mode_with_nothing_changed() {
    let mut i = initialized(1.0);
    ok(i.set(Function::SetReal, &[vr("u")], &[1e7; 10]));
    let mut before = [0.0; 10];
    ok(i.get(Function::GetReal, &[vr("x")], &mut before));
    let (outcome, flags) = i.do_step(1.0, 0.5);
    assert!(matches!(outcome, Err(Refusal::Discard(_))));
    assert_eq!(flags.last_successful_time, 1.0);
    i.inner.finish(Function::DoStep, outcome);
    assert_eq!(i.inner.state(), State::StepComplete);
    let mut after = [0.0; 10];
    ok(i.get(Function::GetReal, &[vr("x")], &mut after));
    assert_eq!(before, after);
    assert_eq!(i.inner.time(), 1.0);
}

#[test]
fn time_is_read_not_set_and_other_types_are_refused_by_name() {
    let mut i = initialized(2.0);
    let e = error(i.set(Function::SetReal, &[vr("time")], &[3.0]));
    assert!(e.contains("'time'"), "{e}");
    let e = error(i.get(Function::GetInteger, &[vr("x")], &mut [0; 10]));
    assert!(e.contains("'x', a Float64 variable"), "{e}");
    let e = error(i.other_type(Function::GetOther("fmi3GetFloat32"), &[vr("k")]));
    assert!(e.contains("'k', a Float64 variable"), "{e}");
    ok(i.other_type(Function::GetOther("fmi3GetFloat32"), &[]));
    let e = error(i.get(Function::GetReal, &[999], &mut [0.0]));
    assert!(e.contains("unknown value reference 999"), "{e}");
}

#[test]
fn a_state_of_the_fmi2_twin_is_read_by_the_fmi3_instance() {
    use fmi2::ffi::Engine;
    // The same instantiation token: a state serialized by one API restores in the other.
    let mut i = initialized(0.0);
    let (outcome, _) = i.do_step(0.0, 0.5);
    ok(outcome);
    let engine = i.engine();
    let p = engine.get_fmu_state(std::ptr::null_mut()).ok().unwrap();
    let size = engine.serialized_size(p).ok().unwrap();
    let mut bytes = vec![0u8; size];
    ok(engine.serialize(p, &mut bytes));
    let mut two = fmi2_twin();
    let q = two.deserialize(&bytes, std::ptr::null_mut()).ok().unwrap();
    ok(two.set_fmu_state(q));
    assert_eq!(two.time(), 0.5);
    let mut x2 = [0.0; 10];
    let vrs2: Vec<u32> = (0..10)
        .map(|j| two.table().by_name(&format!("x[{}]", j + 1)).unwrap().0)
        .collect();
    ok(two.get(Function::GetReal, &vrs2, &mut x2));
    let mut x3 = [0.0; 10];
    ok(i.get(Function::GetReal, &[vr("x")], &mut x3));
    assert_eq!(x2, x3);
}
