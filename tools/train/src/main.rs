//! `train`: generates the samples of the nn_adaptive_ctrl network from the plant's model
//! along the task family, trains the RBF-BP network with a fixed seed (a progress bar per
//! arm shows the current SSE), reports the error on held-out samples, and writes the
//! weights with the arm description's hash.
//!
//! Usage: `train [--arm lab9|orbit9|all] [--seed N] [--epochs N] [--out DIR]
//! [--rbf-units N] [--hidden-units N] [--learning-rate X] [--final-learning-rate-fraction X] [--batch-size N]`
//! (default: both shipped arms, seed 1, into fmus/nn_adaptive_ctrl/weights/, which the
//! packager puts into the FMU's resources/weights/). The arms train in parallel threads.

use arm::ArmDescription;
use indicatif::ProgressBar;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use train::cli::{
    exit, save_weights, train_arms, train_with_progress, CommonOptions, COMMON_USAGE,
};
use train::{
    empty_samples, physical_target_range, relative_error, task_family, train_arm, TaskGrid,
    TrainingSettings,
};

struct Options {
    arms: Vec<String>,
    settings: TrainingSettings,
    out: PathBuf,
}

fn parse() -> Result<Option<Options>, String> {
    let defaults = TrainingSettings::default();
    let mut common = CommonOptions::new(defaults.rbf_units, defaults.hidden_units, defaults.config);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if common.take(&arg, &mut args)? {
            continue;
        }
        match arg.as_str() {
            "-h" | "--help" => {
                println!("usage: train {COMMON_USAGE}");
                return Ok(None);
            }
            other => return Err(format!("unknown argument '{other}' (try --help)")),
        }
    }
    Ok(Some(Options {
        arms: common.destination.arms,
        settings: TrainingSettings {
            rbf_units: common.rbf_units,
            hidden_units: common.hidden_units,
            config: common.config,
        },
        out: common.destination.out,
    }))
}

fn run_arm(name: &str, options: &Options, bar: ProgressBar) -> Result<String, String> {
    let description =
        ArmDescription::load(name, arm::shipped_dir().parent()).map_err(|e| e.to_string())?;
    let family = task_family(name);
    let started = Instant::now();
    let generator = train::SampleGenerator::new(&description, family.clone())?;
    let training_grid = TaskGrid::training(&family);
    let held_out_grid = TaskGrid::held_out(&family);
    let mut samples = empty_samples();
    bar.set_length((training_grid.len() + held_out_grid.len()) as u64);
    bar.set_message(format!("{name}: samples"));
    generator.generate(&training_grid, &mut samples, |done| {
        bar.set_position(done as u64)
    })?;
    let mut held_out = empty_samples();
    generator.generate(&held_out_grid, &mut held_out, |done| {
        bar.set_position((training_grid.len() + done) as u64)
    })?;
    let sampled = started.elapsed().as_secs_f64();
    let settings = &options.settings;
    let (weights, trained) = train_with_progress(name, &bar, &settings.config, |progress| {
        train_arm(&description, &family, &samples, settings, progress)
    })?;
    let network = weights.to_network().map_err(|e| e.to_string())?;
    let (low, high) = physical_target_range(&samples);
    let error = relative_error(&network, &held_out, &low, &high)?;
    let train_error = relative_error(&network, &samples, &low, &high)?;
    let path = save_weights(&weights, &options.out, &format!("{name}.json"), name, &bar)?;
    Ok(format!(
        "{name}: {} training and {} held-out samples in {sampled:.1} s, training {trained:.1} s ({} epochs, SSE {:.4e}); mean relative error training {:.4} %, held-out {:.4} % (q_d {:.4} %, dq_d {:.4} %, ddq_d {:.4} %, tau {:.4} %; largest {:.3} %); wrote {}",
        samples.len(),
        held_out.len(),
        weights.training_epochs,
        weights.final_sse,
        100.0 * train_error.mean,
        100.0 * error.mean,
        100.0 * error.by_group[0],
        100.0 * error.by_group[1],
        100.0 * error.by_group[2],
        100.0 * error.by_group[3],
        100.0 * error.max,
        path.display()
    ))
}

fn run() -> Result<(), String> {
    let Some(options) = parse()? else {
        return Ok(());
    };
    train_arms("train", &options.arms, |name, bar| {
        run_arm(name, &options, bar)
    })
}

fn main() -> ExitCode {
    exit("train", run())
}
