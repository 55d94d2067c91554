//! A step of joint_dob allocates nothing: `fmi2DoStep` through the layer's instance, all
//! nine channels servoing, counted by a counting global allocator, at one sample per step
//! and at several.

use fmi2::driver::counting::Counting;
use fmi2::Driver;
use joint_dob::JointDob;

#[global_allocator]
static COUNTING: Counting = Counting;

#[test]
fn a_step_allocates_nothing() {
    for arm in ["lab9", "orbit9"] {
        for samples_per_step in [1, 2] {
            let mut d = Driver::<JointDob>::new(arm::shipped_dir().join("..")).unwrap();
            d.set_string("arm", arm).unwrap();
            // orbit9's shipped system runs its joints without servos (the .ssp's parameter
            // set); with the defaults' servos its margins are refused, not its step.
            d.set_boolean("enforce_margins", arm == "lab9").unwrap();
            d.initialize().unwrap();
            let h = 1e-3 * samples_per_step as f64;
            // The warning of the first multi-sample step is a message, formatted once.
            d.step(0.0, h).unwrap();
            let counted = d
                .allocations_of_steps(20, h, |d, step| {
                    let value = 0.01 * step as f64;
                    d.set_reals(&[
                        ("q_ref[2]", value),
                        ("q_meas[2]", 0.5 * value),
                        ("tau_ff[5]", value),
                    ])
                })
                .unwrap();
            assert_eq!(
                counted, 0,
                "{arm}, {samples_per_step} samples a step: 20 steps allocated {counted} times"
            );
        }
    }
}
