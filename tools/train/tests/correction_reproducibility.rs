//! The correction network's trainer (`train::correction`): the same seed gives the same
//! samples whatever the number of threads, and bit-identical weights files whatever the
//! number of threads of the fit; another seed gives other samples and other weights (so
//! that the checks can fail). A tiny run: a few hundred samples, a basis of low degree.

use arm::ArmDescription;
use nn_adaptive_ctrl::correction::Degrees;
use train::correction::{domain, train_arm, CorrectionSampler, CorrectionSettings};

/// 10 + 9 + 45 + 45 features.
const SMALL: Degrees = Degrees {
    pose: 1,
    acceleration: 0,
    rate_pairs: 0,
    acceleration_pairs: 0,
};

fn weights_bytes(
    samples: &rbf_bp::Samples,
    description: &ArmDescription,
    threads: usize,
) -> Vec<u8> {
    let mut settings = CorrectionSettings::default();
    settings.fit.threads = threads;
    settings.degrees = Some(SMALL);
    let (file, _) =
        train_arm(description, &domain("lab9"), samples, &settings, |_| {}).expect("fit");
    serde_json::to_vec(&file).expect("serialise")
}

#[test]
fn the_same_seed_gives_the_same_weights_file_bytes() {
    let description =
        ArmDescription::load("lab9", arm::shipped_dir().parent()).expect("lab9 description");
    let generator = CorrectionSampler::new(&description, domain("lab9")).expect("generator");
    // 350 samples: four chunks, so that two threads share the work.
    let (samples, _) = generator.generate(350, 3, 1, |_| {}).expect("samples");
    assert_eq!(samples.len(), 350);
    let (again, _) = generator.generate(350, 3, 2, |_| {}).expect("samples");
    assert_eq!(samples, again, "two threads gave other samples than one");
    let (other, _) = generator.generate(350, 4, 2, |_| {}).expect("samples");
    assert_ne!(samples, other, "seeds 3 and 4 gave the same samples");

    let first = weights_bytes(&samples, &description, 1);
    let second = weights_bytes(&samples, &description, 2);
    assert_eq!(
        first, second,
        "the fit on two threads gave another weights file"
    );
    let other = weights_bytes(&other, &description, 1);
    assert_ne!(first, other, "sample seeds 3 and 4 gave the same weights");
}
