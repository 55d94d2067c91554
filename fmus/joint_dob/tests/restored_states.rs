//! A restored FMU state is validated as data (issue 16): its channels' signals must be
//! ones that the channels the parameters design can run (every filter memory of its
//! filter's length), its numbers finite, its vectors their lengths; crafted states are
//! refused naming the field, the instance keeping its state, and whatever passes continues
//! with finite outputs.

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
    let cases: [(&str, Edit); 7] = [
        (
            "field 'parameters.settings' has 8 channels",
            Box::new(|t| {
                if let Value::Seq(v) = at(t, &["data", "parameters", "settings"]) {
                    v.pop();
                }
            }),
        ),
        (
            // The panic of issue 16's finding 7 was a negative current limit reaching
            // clamp(); the limit is now the design's, made from parameters in range.
            "'i_max[3]' in the state",
            Box::new(|t| {
                *at(t, &["data", "parameters", "settings", "2", "i_max"]) = Value::F64(-1.0)
            }),
        ),
        (
            "field 'state.channels' has 8 channels",
            Box::new(|t| {
                if let Value::Seq(v) = at(t, &["data", "state", "channels"]) {
                    v.pop();
                }
            }),
        ),
        (
            "field 'state.channels[0].servo.observer.sections': the states of 2 second-order \
             sections, the filter has 1",
            Box::new(|t| {
                if let Value::Seq(v) = at(
                    t,
                    &[
                        "data", "state", "channels", "0", "servo", "observer", "sections",
                    ],
                ) {
                    v.push(Value::Seq(vec![Value::F64(0.0), Value::F64(0.0)]));
                }
            }),
        ),
        (
            "field 'state.channels[4].servo.measurement_path.history': 4 values for 3 taps",
            Box::new(|t| {
                if let Value::Seq(v) = at(
                    t,
                    &[
                        "data",
                        "state",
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
            "field 'state.channels[6].f_u_advanced.delay_position'",
            Box::new(|t| {
                *at(
                    t,
                    &[
                        "data",
                        "state",
                        "channels",
                        "6",
                        "f_u_advanced",
                        "delay_position",
                    ],
                ) = Value::U64(7)
            }),
        ),
        (
            "field 'state.channels[3].f_y.sections[1][0]' is NaN",
            Box::new(|t| {
                *at(
                    t,
                    &[
                        "data", "state", "channels", "3", "f_y", "sections", "1", "0",
                    ],
                ) = Value::F64(f64::NAN)
            }),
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
