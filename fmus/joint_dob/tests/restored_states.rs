//! A restored FMU state is validated as data (issue 16): its channels must be the ones the
//! parameters design (only their signals are state), its vectors their lengths; crafted
//! states are refused naming the field, the instance keeping its state, and whatever passes
//! continues with finite outputs.

use fmi2::driver::crafted::{field_mut as at, strategy, Edit};
use fmi2::Driver;
use joint_dob::JointDob;
use proptest::prelude::*;
use serde_value::Value;
use std::cell::RefCell;

const STEP: f64 = 1e-3;

/// lab9's channels servoing towards a reference away from the measured angles, after
/// `steps` steps, and the serialized state.
fn servoing(steps: usize) -> (Driver<JointDob>, Vec<u8>) {
    let mut d = Driver::<JointDob>::new(arm::shipped_dir().join("..")).unwrap();
    d.set_string("arm", "lab9").unwrap();
    d.initialize().unwrap();
    d.set_reals(&[("q_ref[1]", 0.01), ("q_ref[5]", -0.02), ("tau_ff[2]", 3.0)])
        .unwrap();
    for n in 0..steps {
        d.set_reals(&[("q_meas[1]", 0.001 * n as f64)]).unwrap();
        d.step(n as f64 * STEP, STEP).unwrap();
    }
    let bytes = d.save().unwrap();
    (d, bytes)
}

#[test]
fn a_genuine_state_restores_bit_for_bit() {
    let (mut d, bytes) = servoing(10);
    d.step(10.0 * STEP, STEP).unwrap();
    d.load(&bytes).unwrap();
    assert_eq!(d.save().unwrap(), bytes);
}

#[test]
fn crafted_channel_states_are_refused_naming_the_field() {
    let (mut d, base) = servoing(10);
    let cases: [(&str, Edit); 5] = [
        (
            "field 'settings' has 8 channels",
            Box::new(|t| {
                if let Value::Seq(v) = at(t, &["model", "settings"]) {
                    v.pop();
                }
            }),
        ),
        (
            "field 'channels[2]': i_max",
            // The panic of issue 16's finding 7: a negative current limit reached clamp().
            Box::new(|t| *at(t, &["model", "channels", "2", "i_max"]) = Value::F64(-1.0)),
        ),
        (
            "field 'channels[0]': servo: observer: section 0",
            Box::new(|t| {
                *at(
                    t,
                    &[
                        "model", "channels", "0", "servo", "observer", "sections", "0", "a", "0",
                    ],
                ) = Value::F64(-2.5)
            }),
        ),
        (
            "field 'channels[4]': servo: measurement_path: a history",
            Box::new(|t| {
                if let Value::Seq(v) = at(
                    t,
                    &[
                        "model",
                        "channels",
                        "4",
                        "servo",
                        "measurement_path",
                        "history",
                    ],
                ) {
                    v.push(Value::F64(0.0));
                }
            }),
        ),
        (
            "field 'reference_lag[3]'",
            Box::new(|t| *at(t, &["model", "reference_lag", "3"]) = Value::F64(0.5)),
        ),
    ];
    for (expected, edit) in cases {
        let why = d.refusal_of(&base, edit);
        assert!(why.contains(expected), "'{why}' should say '{expected}'");
    }
}

thread_local! {
    static LAB9: RefCell<(Driver<JointDob>, Vec<u8>)> = RefCell::new(servoing(10));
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
