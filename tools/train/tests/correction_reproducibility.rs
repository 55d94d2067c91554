//! The correction network's trainer (`train::correction`): the same seed gives the same
//! samples whatever the number of threads, and bit-identical
//! weights files; another seed gives other samples and other weights (so that the checks
//! can fail). A tiny run: a few samples, a small network, 30 epochs.

use arm::ArmDescription;
use train::correction::{domain, train_arm, CorrectionSampler, CorrectionSettings};

fn weights_bytes(seed: u64, samples: &rbf_bp::Samples, description: &ArmDescription) -> Vec<u8> {
    let mut settings = CorrectionSettings {
        rbf_units: 6,
        hidden_units: 5,
        ..CorrectionSettings::default()
    };
    settings.config.seed = seed;
    settings.config.max_epochs = 30;
    settings.config.target_sse = 0.0;
    let weights =
        train_arm(description, &domain("lab9"), samples, &settings, |_, _| {}).expect("training");
    let path = std::env::temp_dir().join(format!(
        "train-correction-reproducibility-{}-{seed}-{}.json",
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
    let generator = CorrectionSampler::new(&description, domain("lab9")).expect("generator");
    // 150 samples: two chunks, so that two threads share the work.
    let (samples, _) = generator.generate(150, 3, 1, |_| {}).expect("samples");
    assert_eq!(samples.len(), 150);
    let (again, _) = generator.generate(150, 3, 2, |_| {}).expect("samples");
    assert_eq!(samples, again, "two threads gave other samples than one");
    let (other, _) = generator.generate(150, 4, 2, |_| {}).expect("samples");
    assert_ne!(samples, other, "seeds 3 and 4 gave the same samples");

    let first = weights_bytes(7, &samples, &description);
    let second = weights_bytes(7, &samples, &description);
    assert_eq!(first, second, "seed 7 gave different weights files");
    let other = weights_bytes(8, &samples, &description);
    assert_ne!(first, other, "seeds 7 and 8 gave the same weights");
}
