//! A restored FMU state is validated as data (issue 16): crafted states, well-formed and
//! with a valid checksum but saying what no run of the plant reached, are refused naming the
//! field, and the instance keeps its state; whatever passes continues with finite outputs.

use flex_arm_plant::driver::{self, Driver};
use fmi2::driver::crafted::{field_mut as at, strategy, Edit};
use proptest::prelude::*;
use serde_value::Value;
use std::cell::RefCell;

const STEP: f64 = 1e-3;

/// A plant of `arm` moving under currents, after `steps` steps, and its serialized state.
fn moving(arm: &str, steps: usize) -> (Driver, Vec<u8>) {
    let mut d = driver::with_shipped_arms().unwrap();
    d.set_string("arm", arm).unwrap();
    d.set_reals(&[("dq0[1]", 0.05), ("dq0[4]", -0.05)]).unwrap();
    d.initialize().unwrap();
    d.set_reals(&[("i_cmd[1]", 0.5), ("i_cmd[2]", -0.3), ("i_cmd[7]", 0.1)])
        .unwrap();
    for n in 0..steps {
        d.step(n as f64 * STEP, STEP).unwrap();
    }
    let bytes = d.save().unwrap();
    (d, bytes)
}

#[test]
fn a_genuine_state_restores_bit_for_bit() {
    for arm in ["lab9", "orbit9"] {
        let (mut d, bytes) = moving(arm, 10);
        d.step(10.0 * STEP, STEP).unwrap();
        d.load(&bytes).unwrap();
        assert_eq!(d.save().unwrap(), bytes, "{arm}");
    }
}

#[test]
fn crafted_plant_states_are_refused_naming_the_field() {
    let (mut d, base) = moving("lab9", 10);
    let cases: [(&str, Edit); 6] = [
        (
            "velocity has",
            Box::new(|t| {
                if let Value::Seq(v) = at(t, &["data", "state", "velocity"]) {
                    v.push(Value::F64(0.0));
                }
            }),
        ),
        (
            "field 'state.velocity[3]' is NaN",
            Box::new(|t| *at(t, &["data", "state", "velocity", "3"]) = Value::F64(f64::NAN)),
        ),
        (
            "quaternion of norm",
            Box::new(|t| *at(t, &["data", "state", "position", "3"]) = Value::F64(2.0)),
        ),
        (
            "max_current",
            Box::new(|t| *at(t, &["data", "state", "current", "0"]) = Value::F64(1e3)),
        ),
        (
            "violates the joints' constraints",
            // Body 1's origin moved by 1 mm: the joint at its root is torn open.
            Box::new(|t| {
                let x = at(t, &["data", "state", "position", "7"]);
                if let Value::F64(v) = x {
                    *v += 1e-3;
                }
            }),
        ),
        (
            "last successful time",
            Box::new(|t| *at(t, &["last_successful_time"]) = Value::F64(1.0)),
        ),
    ];
    for (expected, edit) in cases {
        let why = d.refusal_of(&base, edit);
        assert!(why.contains(expected), "'{why}' should say '{expected}'");
    }
}

#[test]
fn a_state_without_its_dynamic_state_is_refused_after_initialization() {
    let (mut d, base) = moving("orbit9", 2);
    let why = d.refusal_of(&base, |t| {
        *at(t, &["data", "state"]) = Value::Option(None);
    });
    assert!(why.contains("field 'state' is missing"), "{why}");
}

thread_local! {
    static LAB9: RefCell<(Driver, Vec<u8>)> = RefCell::new(moving("lab9", 10));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn a_crafted_state_is_refused_or_continues_with_finite_outputs(
        mutations in strategy::mutations(3)
    ) {
        LAB9.with(|cell| {
            let (d, base) = &mut *cell.borrow_mut();
            strategy::check(d, base, &mutations, 10, STEP)
        })?;
    }
}
