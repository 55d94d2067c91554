//! `train_correction`: generates the samples of mode nn_correction's network from the
//! plant's model over the arm's domain (seeded, on all cores), trains the RBF-BP network
//! with a fixed seed (a progress bar per arm shows the current SSE), reports the error on
//! held-out samples, and writes the weights with the arm description's hash as
//! `<arm>_correction.json`.
//!
//! Usage: `train_correction [--arm lab9|orbit9|all] [--seed N] [--sample-seed N]
//! [--samples N] [--held-out-samples N] [--epochs N] [--out DIR] [--rbf-units N]
//! [--hidden-units N] [--learning-rate X] [--final-learning-rate-fraction X] [--batch-size N]`
//! (default: both shipped arms, seed 1, into fmus/nn_adaptive_ctrl/weights/, which the
//! packager puts into the FMU's resources/weights/). The arms train in parallel threads.

use arm::ArmDescription;
use indicatif::ProgressBar;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use train::cli::{
    exit, number, save_weights, train_arms, train_with_progress, CommonOptions, COMMON_USAGE,
};
use train::correction::{
    domain, held_out_seed, relative_error, sample_threads, target_range, train_arm,
    CorrectionSampler, CorrectionSettings,
};

struct Options {
    arms: Vec<String>,
    settings: CorrectionSettings,
    out: PathBuf,
}

fn parse() -> Result<Option<Options>, String> {
    let mut settings = CorrectionSettings::default();
    let mut common = CommonOptions::new(
        settings.rbf_units,
        settings.hidden_units,
        settings.config.clone(),
    );
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if common.take(&arg, &mut args)? {
            continue;
        }
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        match arg.as_str() {
            "--sample-seed" => settings.sample_seed = number(&arg, value()?)?,
            "--samples" => settings.training_samples = number(&arg, value()?)?,
            "--held-out-samples" => settings.held_out_samples = number(&arg, value()?)?,
            "-h" | "--help" => {
                println!("usage: train_correction {COMMON_USAGE} [--sample-seed N] [--samples N] [--held-out-samples N]");
                return Ok(None);
            }
            other => return Err(format!("unknown argument '{other}' (try --help)")),
        }
    }
    (settings.rbf_units, settings.hidden_units, settings.config) =
        (common.rbf_units, common.hidden_units, common.config);
    Ok(Some(Options {
        arms: common.arms,
        settings,
        out: common.out,
    }))
}

fn run_arm(
    name: &str,
    options: &Options,
    bar: ProgressBar,
    threads: usize,
) -> Result<String, String> {
    let description =
        ArmDescription::load(name, arm::shipped_dir().parent()).map_err(|e| e.to_string())?;
    let domain = domain(name);
    let settings = &options.settings;
    let started = Instant::now();
    let generator = CorrectionSampler::new(&description, domain.clone())?;
    let (training_count, held_out_count) = (settings.training_samples, settings.held_out_samples);
    bar.set_length((training_count + held_out_count) as u64);
    bar.set_message(format!("{name}: samples"));
    let (samples, skipped) =
        generator.generate(training_count, settings.sample_seed, threads, |done| {
            bar.set_position(done as u64)
        })?;
    let (held_out, skipped_held_out) = generator.generate(
        held_out_count,
        held_out_seed(settings.sample_seed),
        threads,
        |done| bar.set_position((training_count + done) as u64),
    )?;
    let sampled = started.elapsed().as_secs_f64();
    let (weights, trained) = train_with_progress(name, &bar, &settings.config, |progress| {
        train_arm(&description, &domain, &samples, settings, progress)
    })?;
    let network = weights.to_network().map_err(|e| e.to_string())?;
    let (low, high) = target_range(&samples);
    let error = relative_error(&network, &held_out, &low, &high)?;
    let train_error = relative_error(&network, &samples, &low, &high)?;
    let path = save_weights(
        &weights,
        &options.out,
        &format!("{name}_correction.json"),
        name,
        &bar,
    )?;
    let (sample, output) = error.worst;
    Ok(format!(
        "{name}: {} training and {} held-out samples in {sampled:.1} s ({} states drawn again), training {trained:.1} s ({} epochs, SSE {:.4e}); mean relative error training {:.4} %, held-out {:.4} % (offsets {:.4} %, torques {:.4} %); largest {:.3} % (held-out sample {sample}, {}); wrote {}",
        samples.len(),
        held_out.len(),
        skipped + skipped_held_out,
        weights.training_epochs,
        weights.final_sse,
        100.0 * train_error.mean,
        100.0 * error.mean,
        100.0 * error.by_group[0],
        100.0 * error.by_group[1],
        100.0 * error.max,
        nn_adaptive_ctrl::correction::output_names()[output],
        path.display()
    ))
}

fn run() -> Result<(), String> {
    let Some(options) = parse()? else {
        return Ok(());
    };
    // The arms train side by side, each generating its samples on its share of the cores.
    let threads = (sample_threads() / options.arms.len().max(1)).max(1);
    train_arms("train_correction", &options.arms, |name, bar| {
        run_arm(name, &options, bar, threads)
    })
}

fn main() -> ExitCode {
    exit("train_correction", run())
}
