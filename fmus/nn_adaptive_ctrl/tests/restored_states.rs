//! A restored FMU state is validated as data (issue 16): the law, the velocity filter, the
//! reference and the drive limits must be what the parameters and the arm description make
//! (only the signals are state); crafted states are refused naming the field, the instance
//! keeping its state, and whatever passes continues with finite outputs.

use fmi2::driver::crafted::{field_mut as at, strategy, Edit};
use fmi2::Driver;
use nn_adaptive_ctrl::NnAdaptiveCtrl;
use proptest::prelude::*;
use serde_value::Value;
use std::cell::RefCell;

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
    for mode in ["pid", "adaptive", "nn_adaptive"] {
        let (mut d, bytes) = controlling(mode, 10);
        d.step(10.0 * STEP, STEP).unwrap();
        d.load(&bytes).unwrap();
        assert_eq!(d.save().unwrap(), bytes, "{mode}");
    }
}

#[test]
fn crafted_controller_states_are_refused_naming_the_field() {
    let (mut d, base) = controlling("adaptive", 10);
    let cases: [(&str, Edit); 5] = [
        (
            "field 'law.Adaptive.gains",
            Box::new(|t| {
                *at(t, &["model", "law", "Adaptive", "gains", "damping", "0"]) = Value::F64(-5.0)
            }),
        ),
        (
            "field 'law.Adaptive.estimate",
            // A payload of negative mass.
            Box::new(|t| *at(t, &["model", "law", "Adaptive", "estimate", "0"]) = Value::F64(-3.0)),
        ),
        (
            "field 'velocity_filter': sections[7]",
            Box::new(|t| {
                *at(t, &["model", "velocity_filter", "sections", "7", "a", "1"]) = Value::F64(1.5)
            }),
        ),
        (
            "field 'torque_limit'",
            Box::new(|t| *at(t, &["model", "torque_limit", "3"]) = Value::F64(1e6)),
        ),
        (
            "field 'reference' is not the hold reference",
            Box::new(|t| {
                *at(t, &["model", "reference", "parameters", "period"]) = Value::F64(1e-9)
            }),
        ),
    ];
    for (expected, edit) in cases {
        let why = d.refusal_of(&base, edit);
        assert!(why.contains(expected), "'{why}' should say '{expected}'");
    }
    let (mut d, base) = controlling("pid", 3);
    let why = d.refusal_of(&base, |t| {
        *at(t, &["model", "law"]) = Value::Option(None);
    });
    assert!(why.contains("field 'law' is missing"), "{why}");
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
