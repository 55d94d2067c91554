//! A step of the controller allocates nothing: `fmi2DoStep` through the layer's instance in
//! every mode, counted by a counting global allocator.

use fmi2::driver::counting::Counting;
use fmi2::Driver;
use nn_adaptive_ctrl::NnAdaptiveCtrl;

mod common;

#[global_allocator]
static COUNTING: Counting = Counting;

/// Steps not counted: a step that logs a warning formats its message (the one allocation a
/// step may make), and without a plant behind it the controller's start asks for more
/// torque than lab9's drives give (`tau_ff[n]`'s one-time warning, at the second step of
/// `track`).
const WARM_UP: usize = 5;

#[test]
fn a_step_allocates_nothing() {
    let dir = common::resources("step_allocations");
    for mode in ["pid", "adaptive", "nn_adaptive", "nn_correction"] {
        for scenario in ["hold", "track"] {
            let mut d = Driver::<NnAdaptiveCtrl>::new(dir.clone()).unwrap();
            d.set_string("arm", "lab9").unwrap();
            d.set_string("mode", mode).unwrap();
            d.set_string("scenario", scenario).unwrap();
            d.initialize().unwrap();
            let moving = |d: &mut Driver<NnAdaptiveCtrl>, step: usize| {
                d.set_reals(&[("dq[1]", 0.01), ("q[1]", 1e-5 * step as f64)])
            };
            d.allocations_of_steps(WARM_UP, 1e-3, moving).unwrap();
            let counted = d.allocations_of_steps(20, 1e-3, moving).unwrap();
            assert_eq!(
                counted, 0,
                "{mode} {scenario}: 20 steps after the start allocated {counted} times"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
