//! `train_correction`: generates the samples of mode nn_correction's network from the
//! plant's model over the arm's domain (seeded, on all cores), fits the functional-link
//! network's linear layer by least squares (a progress bar per arm), reports the error on
//! held-out samples, and writes the weights with the arm description's hash as
//! `<arm>_correction.json`.
//!
//! Usage: `train_correction [--arm lab9|orbit9|all] [--out DIR] [--sample-seed N]
//! [--samples N] [--held-out-samples N] [--degrees POSE,ACCELERATION,RATE_PAIRS,ACCELERATION_PAIRS]
//! [--ridge X]` (default: both shipped arms, each with its degrees, into
//! fmus/nn_adaptive_ctrl/weights/, which the packager puts into the FMU's
//! resources/weights/). The arms train in parallel threads.

use arm::ArmDescription;
use indicatif::ProgressBar;
use nn_adaptive_ctrl::correction::Degrees;
use std::process::ExitCode;
use std::time::Instant;
use train::cli::{exit, number, train_arms, weights_file, Destination, DESTINATION_USAGE};
use train::correction::{
    domain, held_out_seed, relative_error, sample_threads, target_range, train_arm,
    CorrectionSampler, CorrectionSettings,
};

struct Options {
    destination: Destination,
    settings: CorrectionSettings,
}

fn parse_degrees(option: &str, text: String) -> Result<Degrees, String> {
    let values: Vec<usize> = text
        .split(',')
        .map(|v| number(option, v.to_string()))
        .collect::<Result<_, _>>()?;
    match values[..] {
        [pose, acceleration, rate_pairs, acceleration_pairs] => Ok(Degrees {
            pose,
            acceleration,
            rate_pairs,
            acceleration_pairs,
        }),
        _ => Err(format!(
            "{option} {text}: four degrees (pose, acceleration, rate pairs, acceleration pairs)"
        )),
    }
}

fn parse() -> Result<Option<Options>, String> {
    let mut settings = CorrectionSettings::default();
    let mut destination = Destination::default();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if destination.take(&arg, &mut args)? {
            continue;
        }
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        match arg.as_str() {
            "--sample-seed" => settings.sample_seed = number(&arg, value()?)?,
            "--samples" => settings.training_samples = number(&arg, value()?)?,
            "--held-out-samples" => settings.held_out_samples = number(&arg, value()?)?,
            "--degrees" => settings.degrees = Some(parse_degrees(&arg, value()?)?),
            "--ridge" => settings.fit.ridge = number(&arg, value()?)?,
            "-h" | "--help" => {
                println!("usage: train_correction {DESTINATION_USAGE} [--sample-seed N] [--samples N] [--held-out-samples N] [--degrees P,A,V,AA] [--ridge X]");
                return Ok(None);
            }
            other => return Err(format!("unknown argument '{other}' (try --help)")),
        }
    }
    Ok(Some(Options {
        destination,
        settings,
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
    let mut settings = options.settings.clone();
    settings.fit.threads = threads;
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
    bar.set_length(training_count as u64);
    bar.set_position(0);
    bar.set_message(format!("{name}: least squares"));
    let fitting = Instant::now();
    let (file, network) = train_arm(&description, &domain, &samples, &settings, |done| {
        bar.set_position(done as u64)
    })?;
    let fitted = fitting.elapsed().as_secs_f64();
    let degrees = network.metadata().degrees;
    let (low, high) = target_range(&samples);
    let error = relative_error(&network, &held_out, &low, &high)?;
    let train_error = relative_error(&network, &samples, &low, &high)?;
    let path = weights_file(&options.destination.out, &format!("{name}_correction.json"))?;
    file.save(&path)?;
    bar.finish_with_message(format!("{name}: fitted"));
    let (sample, output) = error.worst;
    Ok(format!(
        "{name}: {} training and {} held-out samples in {sampled:.1} s ({} states drawn again), least squares {fitted:.1} s ({} features, degrees {degrees:?}); mean relative error training {:.4} %, held-out {:.4} % (offsets {:.4} %, torques {:.4} %); largest {:.3} % (held-out sample {sample}, {}); wrote {}",
        samples.len(),
        held_out.len(),
        skipped + skipped_held_out,
        network.model().feature_count(),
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
    let arms = &options.destination.arms;
    let threads = (sample_threads() / arms.len().max(1)).max(1);
    train_arms("train_correction", arms, |name, bar| {
        run_arm(name, &options, bar, threads)
    })
}

fn main() -> ExitCode {
    exit("train_correction", run())
}
