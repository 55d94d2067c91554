//! A restored FMU state is validated as data (issue 16): the laws, the velocity filter, the
//! reference and the drive limits are made again from the restored parameters and the arm
//! description (the Built part), and the state (the signals, the reference's start) must be
//! one of them; crafted states are refused naming the field, the instance keeping its
//! state, and whatever passes continues with finite outputs.

use fmi2::driver::crafted::{field_mut as at, strategy, Edit};
use fmi2::Driver;
use nn_adaptive_ctrl::NnAdaptiveCtrl;
use proptest::prelude::*;
use serde_value::Value;
use std::cell::RefCell;
use std::collections::BTreeMap;

mod common;

const STEP: f64 = 1e-3;

/// lab9's controller in `mode` on the `hold` task at the trained pose, the measurement
/// drifting, after `steps` steps, and the serialized state.
fn controlling(mode: &str, steps: usize) -> (Driver<NnAdaptiveCtrl>, Vec<u8>) {
    let mut d = Driver::<NnAdaptiveCtrl>::new(common::resources(mode)).unwrap();
    d.set_string("arm", "lab9").unwrap();
    d.set_string("mode", mode).unwrap();
    d.set_string("scenario", "hold").unwrap();
    d.set_reals(&[("q[2]", 0.4)]).unwrap();
    d.initialize().unwrap();
    for n in 0..steps {
        d.set_reals(&[("dq[1]", 0.01), ("q[1]", 1e-5 * n as f64)])
            .unwrap();
        d.step(n as f64 * STEP, STEP).unwrap();
    }
    let bytes = d.save().unwrap();
    (d, bytes)
}

#[test]
fn a_genuine_state_restores_bit_for_bit() {
    for mode in ["pid", "adaptive", "nn_adaptive", "nn_correction"] {
        let (mut d, bytes) = controlling(mode, 10);
        d.step(10.0 * STEP, STEP).unwrap();
        d.load(&bytes).unwrap();
        assert_eq!(d.save().unwrap(), bytes, "{mode}");
    }
}

/// The reference's start as every scenario and anchor makes it (the measured end effector,
/// one too far from the rigid model's, or the rigid model's) restores too.
#[test]
fn every_start_of_the_reference_restores() {
    for scenario in ["hold", "track", "external"] {
        for (anchor, ee_x) in [(true, None), (true, Some(5.0)), (false, None)] {
            let what = format!("{scenario}, anchor {anchor}, ee_pos[1] {ee_x:?}");
            let mut d = Driver::<NnAdaptiveCtrl>::new(common::resources("starts")).unwrap();
            d.set_string("mode", "adaptive").unwrap();
            d.set_string("scenario", scenario).unwrap();
            d.set_boolean("anchor_at_measured", anchor).unwrap();
            d.set_reals(&[("ee_pos[2]", 0.01)]).unwrap();
            if let Some(x) = ee_x {
                d.set_reals(&[("ee_pos[1]", x)]).unwrap();
            }
            d.initialize().unwrap();
            for n in 0..3 {
                d.step(n as f64 * STEP, STEP).unwrap();
            }
            let bytes = d.save().unwrap();
            d.step(3.0 * STEP, STEP).unwrap();
            d.load(&bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(d.save().unwrap(), bytes, "{what}");
        }
    }
}

/// The law's signals of another variant than `mode`'s: a PID integral of nine zeros.
fn pid_signals() -> Value {
    let integral = Value::Seq(vec![Value::F64(0.0); 9]);
    let fields = BTreeMap::from([(Value::String("integral".into()), integral)]);
    Value::Map(BTreeMap::from([(
        Value::String("Pid".into()),
        Value::Map(fields),
    )]))
}

#[test]
fn crafted_controller_states_are_refused_naming_the_field() {
    // What the parameters make (gains, filter design, drive limits, reference parameters)
    // is not in the state: what is there must be a state of it.
    let (mut d, base) = controlling("adaptive", 10);
    let state =
        |path: &[&'static str]| -> Vec<&'static str> { [&["data", "state"], path].concat() };
    let cases: Vec<(&str, Edit)> = vec![
        (
            "field 'state.law.Adaptive.estimate'",
            // A payload of negative mass.
            Box::new(move |t| {
                *at(t, &state(&["law", "Adaptive", "estimate", "0"])) = Value::F64(-3.0)
            }),
        ),
        (
            "field 'state.law' holds the signals of law Pid, not those of the adaptive law",
            Box::new(move |t| *at(t, &state(&["law"])) = pid_signals()),
        ),
        (
            "field 'state.velocity_filter': step = 1 s, for which joint 6's cutoff",
            Box::new(move |t| *at(t, &state(&["velocity_filter", "step"])) = Value::F64(1.0)),
        ),
        (
            "field 'state.velocity_filter.memory[7][1]' is inf",
            Box::new(move |t| {
                *at(t, &state(&["velocity_filter", "memory", "7", "1"])) = Value::F64(f64::INFINITY)
            }),
        ),
        (
            "field 'state.reference.start_position[2]' is NaN",
            Box::new(move |t| {
                *at(t, &state(&["reference", "start_position", "2"])) = Value::F64(f64::NAN)
            }),
        ),
        (
            "field 'state.reference.start_position' = ",
            // Half a metre from where the task can start (lab9's tolerance: 0.16 m).
            Box::new(move |t| {
                let x = at(t, &state(&["reference", "start_position", "0"]));
                if let Value::F64(x) = x {
                    *x += 0.5;
                }
            }),
        ),
        (
            "field 'state.reference.start_joints[3]' = 20000 rad",
            Box::new(move |t| {
                *at(t, &state(&["reference", "start_joints", "3"])) = Value::F64(2e4)
            }),
        ),
        (
            "field 'state.limiting[4]' is true",
            Box::new(move |t| *at(t, &state(&["limiting", "4"])) = Value::Bool(true)),
        ),
        (
            "field 'outputs.tau_ff[3]' = 1000000 N m is beyond joint 4's drive limit",
            Box::new(|t| *at(t, &["data", "outputs", "tau_ff", "3"]) = Value::F64(1e6)),
        ),
    ];
    for (expected, edit) in cases {
        let why = d.refusal_of(&base, edit);
        assert!(why.contains(expected), "'{why}' should say '{expected}'");
    }
    // nn_adaptive: the reference's start is one the network was trained for.
    let (mut d, base) = controlling("nn_adaptive", 3);
    let why = d.refusal_of(&base, |t| {
        let q = at(t, &["data", "state", "reference", "start_joints", "3"]);
        if let Value::F64(q) = q {
            *q += 0.1;
        }
    });
    assert!(
        why.contains("field 'state.reference.start_joints': input 'q[4]'"),
        "{why}"
    );
    // nn_correction: the reference's start is inside the network's domain (+-0.3 rad).
    let (mut d, base) = controlling("nn_correction", 3);
    let why = d.refusal_of(&base, |t| {
        let q = at(t, &["data", "state", "reference", "start_joints", "3"]);
        if let Value::F64(q) = q {
            *q += 0.5;
        }
    });
    assert!(
        why.contains("field 'state.reference.start_joints[3]'")
            && why.contains("outside the domain the network"),
        "{why}"
    );
    let (mut d, base) = controlling("pid", 3);
    let why = d.refusal_of(&base, |t| {
        *at(t, &["data", "state"]) = Value::Option(None);
    });
    assert!(why.contains("field 'state' is missing"), "{why}");
    // The reference's base pose: at the origin on lab9's fixed base, a pose on orbit9's
    // free-floating one.
    let (mut d, base) = controlling("adaptive", 3);
    let why = d.refusal_of(&base, |t| {
        *at(t, &["data", "state", "reference", "base", "position", "0"]) = Value::F64(0.01)
    });
    assert!(
        why.contains("field 'state.reference.base' = [0.01, 0.0, 0.0] m")
            && why.contains("the base of arm 'lab9' is fixed"),
        "{why}"
    );
    let mut d = Driver::<NnAdaptiveCtrl>::new(common::resources("floating")).unwrap();
    d.set_string("arm", "orbit9").unwrap();
    d.set_string("mode", "adaptive").unwrap();
    d.set_reals(&[("q[2]", 0.4)]).unwrap();
    d.initialize().unwrap();
    for n in 0..3 {
        d.step(n as f64 * STEP, STEP).unwrap();
    }
    let base = d.save().unwrap();
    let why = d.refusal_of(&base, |t| {
        *at(
            t,
            &["data", "state", "reference", "base", "orientation", "3"],
        ) = Value::F64(2.0)
    });
    assert!(
        why.contains("field 'state.reference.base': the base attitude's quaternion has norm"),
        "{why}"
    );
}

thread_local! {
    static NN: RefCell<(Driver<NnAdaptiveCtrl>, Vec<u8>)> = RefCell::new(controlling("nn_adaptive", 10));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn a_crafted_state_is_refused_or_continues_with_finite_outputs(
        mutations in strategy::mutations(3)
    ) {
        NN.with(|cell| {
            let (d, base) = &mut *cell.borrow_mut();
            strategy::check(d, base, &mutations, 10, STEP)
        })?;
    }
}
