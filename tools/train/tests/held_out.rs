//! The shipped networks (fmus/nn_adaptive_ctrl/weights/<arm>.json, written by `train`)
//! against held-out samples: tasks with amplitudes, null-space amplitudes and periods
//! halfway between the training values, at phases halfway between the training phases,
//! generated afresh from the plant's model. The paper reports 0.2 % mean relative error;
//! the bounds below are the measured figures of the shipped weights (README) with a small
//! margin for the last digits of floating point across machines, not a target.

use arm::ArmDescription;
use nn_adaptive_ctrl::network::{weights_path, JointNetwork};
use train::{empty_samples, relative_error, task_family, SampleGenerator, TaskGrid};

fn check(name: &str, bound: f64) {
    let resources =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fmus/nn_adaptive_ctrl");
    let description =
        ArmDescription::load(name, arm::shipped_dir().parent()).expect("shipped description");
    let path = weights_path(&resources, name);
    // Loading checks the arm hash, the layout and the task family.
    let loaded = JointNetwork::load(&path, &description.content_hash()).expect("shipped weights");
    assert_eq!(
        loaded.task_family(),
        &task_family(name),
        "{name}: trained on another task family"
    );
    let network = rbf_bp::Network::load(&path, &description.content_hash()).expect("network");
    let generator = SampleGenerator::new(&description, task_family(name)).expect("generator");
    let grid = TaskGrid::held_out(&task_family(name));
    let mut held_out = empty_samples();
    generator
        .generate(&grid, &mut held_out, |_| {})
        .expect("held-out samples");
    let metadata = loaded.metadata();
    let error = relative_error(
        &network,
        &held_out,
        &metadata.physical_target_min,
        &metadata.physical_target_max,
    )
    .expect("evaluation");
    eprintln!(
        "{name}: held-out mean relative error {:.4} % (q_d {:.4} %, dq_d {:.4} %, ddq_d {:.4} %, tau {:.4} %), largest {:.3} %",
        100.0 * error.mean,
        100.0 * error.by_group[0],
        100.0 * error.by_group[1],
        100.0 * error.by_group[2],
        100.0 * error.by_group[3],
        100.0 * error.max
    );
    assert!(
        error.mean <= bound,
        "{name}: held-out mean relative error {:.4} % above {:.4} %",
        100.0 * error.mean,
        100.0 * bound
    );
}

#[test]
fn lab9_network_on_held_out_samples() {
    // Measured 0.1677 % (README).
    check("lab9", 0.0016);
}

#[test]
fn orbit9_network_on_held_out_samples() {
    // Measured 0.1215 % (README).
    check("orbit9", 0.0011);
}
