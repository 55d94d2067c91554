//! The same seed gives bit-identical weights files; another seed gives other weights (so
//! that the first check can fail). A tiny run: a few samples, a small network, 30 epochs.

use arm::ArmDescription;
use train::{empty_samples, task_family, train_arm, SampleGenerator, TaskGrid, TrainingSettings};

fn small_grid() -> TaskGrid {
    let family = task_family("lab9");
    TaskGrid {
        track_amplitudes: vec![family.track_amplitude[1]],
        hold_null_amplitudes: vec![family.hold_null_amplitude[1]],
        periods: vec![family.period[0]],
        phases: 8,
        phase_offset: 0.0,
    }
}

fn weights_bytes(seed: u64, samples: &rbf_bp::Samples, description: &ArmDescription) -> Vec<u8> {
    let mut settings = TrainingSettings {
        rbf_units: 6,
        hidden_units: 5,
        ..TrainingSettings::default()
    };
    settings.config.seed = seed;
    settings.config.max_epochs = 30;
    settings.config.target_sse = 0.0;
    let weights = train_arm(
        description,
        &task_family("lab9"),
        samples,
        &settings,
        |_, _| {},
    )
    .expect("training");
    let path = std::env::temp_dir().join(format!(
        "train-reproducibility-{}-{seed}-{}.json",
        std::process::id(),
        rand_suffix()
    ));
    weights.save(&path).expect("save");
    let bytes = std::fs::read(&path).expect("read back");
    let _ = std::fs::remove_file(&path);
    bytes
}

fn rand_suffix() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    COUNTER.fetch_add(1, Ordering::Relaxed)
}

#[test]
fn the_same_seed_gives_the_same_weights_file_bytes() {
    let description =
        ArmDescription::load("lab9", arm::shipped_dir().parent()).expect("lab9 description");
    let generator = SampleGenerator::new(&description, task_family("lab9")).expect("generator");
    let mut samples = empty_samples();
    generator
        .generate(&small_grid(), &mut samples, |_| {})
        .expect("samples");
    assert_eq!(samples.len(), 16);
    // The samples themselves are reproducible too.
    let mut again = empty_samples();
    generator
        .generate(&small_grid(), &mut again, |_| {})
        .expect("samples");
    assert_eq!(samples, again);

    let first = weights_bytes(7, &samples, &description);
    let second = weights_bytes(7, &samples, &description);
    assert_eq!(first, second, "seed 7 gave different weights files");
    let other = weights_bytes(8, &samples, &description);
    assert_ne!(first, other, "seeds 7 and 8 gave the same weights");
}
