//! The shipped correction networks (fmus/nn_adaptive_ctrl/weights/<arm>_correction.json,
//! written by `train_correction`) on
//! held-out states of their domain, drawn afresh from the plant's model with a seed that
//! neither the training nor the trainer's own held-out set used. The paper reports 0.2 %
//! mean relative error; the bounds below are the measured figures of the shipped weights
//! (docs/controller.md) with a small margin for the last digits of floating point across
//! machines, not a target.
//!
//! And what the correction is for, checked on the plant's model rather than on the
//! targets: at each held-out state the deflected arm at q_r + Δq_network puts its end
//! effector where the rigid model puts it at q_r, to a small fraction of the sag that the
//! uncorrected reference leaves.

use arm::ArmDescription;
use nn_adaptive_ctrl::correction::{output_names, weights_path, CorrectionNetwork};
use nn_adaptive_ctrl::JOINTS;
use rigid_arm::JointVector;
use train::correction::{domain, relative_error, sample_threads, CorrectionSampler};

/// Neither `CorrectionSettings::default().sample_seed` nor its held-out seed.
const TEST_SEED: u64 = 2026;

fn check(name: &str, bound: f64, end_effector_fraction: f64) {
    let resources =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fmus/nn_adaptive_ctrl");
    let description =
        ArmDescription::load(name, arm::shipped_dir().parent()).expect("shipped description");
    let path = weights_path(&resources, name);
    // Loading checks the arm hash, the layout and the domain.
    let loaded =
        CorrectionNetwork::load(&path, &description.content_hash()).expect("shipped weights");
    assert_eq!(
        loaded.domain(),
        &domain(name),
        "{name}: trained on another domain"
    );
    let generator = CorrectionSampler::new(&description, domain(name)).expect("generator");
    let (held_out, _) = generator
        .generate(500, TEST_SEED, sample_threads(), |_| {})
        .expect("held-out samples");
    let metadata = loaded.metadata();
    let error = relative_error(
        &loaded,
        &held_out,
        &metadata.target_min,
        &metadata.target_max,
    )
    .expect("evaluation");
    let (sample, output) = error.worst;
    eprintln!(
        "{name}: held-out mean relative error {:.4} % (offsets {:.4} %, torques {:.4} %), largest {:.3} % ({} of sample {sample}: input {:?})",
        100.0 * error.mean,
        100.0 * error.by_group[0],
        100.0 * error.by_group[1],
        100.0 * error.max,
        output_names()[output],
        held_out.get(sample).map(|(x, _)| x.to_vec()),
    );
    assert!(
        error.mean <= bound,
        "{name}: held-out mean relative error {:.4} % above {:.4} %",
        100.0 * error.mean,
        100.0 * bound
    );

    let model = &generator.model;
    let mut ws = model.rigid.workspace();
    let mut network_ws = loaded.workspace();
    let (mut corrected_sum, mut sag_sum, mut corrected_max) = (0.0, 0.0, 0.0f64);
    for (input, _) in held_out.iter().take(100) {
        let q_r = JointVector::from_column_slice(&input[..JOINTS]);
        let dq = JointVector::from_column_slice(&input[JOINTS..2 * JOINTS]);
        let ddq = JointVector::from_column_slice(&input[2 * JOINTS..]);
        let wanted = model.rigid.end_effector_position(&mut ws, &q_r);
        let offset = loaded
            .evaluate(&mut network_ws, &q_r, &dq, &ddq)
            .expect("network")
            .q_offset;
        let deflected = |q: &JointVector| {
            model
                .quasi_static(q, &dq, &ddq, None, &mut None)
                .expect("quasi-static state")
                .end_effector
        };
        let corrected = (deflected(&(q_r + offset)) - wanted).norm();
        corrected_sum += corrected;
        corrected_max = corrected_max.max(corrected);
        sag_sum += (deflected(&q_r) - wanted).norm();
    }
    eprintln!(
        "{name}: end effector of the deflected arm from where the rigid model puts it, mean over 100 held-out states: {:.4} mm corrected (largest {:.4} mm), {:.3} mm uncorrected",
        1e3 * corrected_sum / 100.0,
        1e3 * corrected_max,
        1e3 * sag_sum / 100.0
    );
    assert!(
        corrected_sum <= end_effector_fraction * sag_sum,
        "{name}: the corrected end effector is {:.4} mm off on average, more than {} of the sag ({:.3} mm)",
        1e3 * corrected_sum / 100.0,
        end_effector_fraction,
        1e3 * sag_sum / 100.0
    );
}

#[test]
fn lab9_network_on_held_out_samples() {
    // Measured 0.1719 %, and 0.021 mm left of the 40.07 mm sag (docs/controller.md; the
    // RBF-BP network before it: 0.6165 % and 0.239 mm).
    check("lab9", 0.0018, 0.001);
}

#[test]
fn orbit9_network_on_held_out_samples() {
    // Measured 0.1746 %, and 0.0012 mm left of 0.69 mm (no gravity: the inertial loads of
    // the free-floating arm; the RBF-BP network before it: 0.8413 % and 0.024 mm).
    check("orbit9", 0.0018, 0.003);
}
