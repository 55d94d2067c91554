//! What the `train` and `train_correction` commands share: the arms and the destination, the options' numbers, and the
//! arms trained side by side, each on its thread with its progress bar.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// `text` as a number, or an error naming the option.
pub fn number<T: std::str::FromStr>(option: &str, text: String) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    text.parse().map_err(|e| format!("{option} {text}: {e}"))
}

/// Runs `train_arm` for every arm of `arms` on its own thread with its progress bar, prints
/// each arm's report line (or its error, as `command`'s) and the total time; fails if any
/// arm failed.
pub fn train_arms(
    command: &str,
    arms: &[String],
    train_arm: impl Fn(&str, ProgressBar) -> Result<String, String> + Sync,
) -> Result<(), String> {
    let bars = MultiProgress::new();
    let style = ProgressStyle::with_template("[{elapsed_precise}] {wide_bar} {pos}/{len} {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    let started = Instant::now();
    let reports: Vec<Result<String, String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = arms
            .iter()
            .map(|name| {
                let bar = bars.add(ProgressBar::new(1).with_style(style.clone()));
                let train_arm = &train_arm;
                scope.spawn(move || train_arm(name, bar))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a training thread panicked".into()))
            })
            .collect()
    });
    let mut failed = false;
    for report in reports {
        match report {
            Ok(line) => println!("{line}"),
            Err(e) => {
                eprintln!("{command}: {e}");
                failed = true;
            }
        }
    }
    println!("total {:.1} s", started.elapsed().as_secs_f64());
    if failed {
        Err("training failed".into())
    } else {
        Ok(())
    }
}

/// The process's exit: success, or `command`'s error on stderr.
pub fn exit(command: &str, result: Result<(), String>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{command}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Which arms are trained and where their weights go: what both commands take.
pub struct Destination {
    pub arms: Vec<String>,
    pub out: std::path::PathBuf,
}

impl Default for Destination {
    /// Both shipped arms into fmus/nn_adaptive_ctrl/weights/.
    fn default() -> Self {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .ancestors()
            .nth(2)
            .expect("tools/train is two levels below the workspace root")
            .to_path_buf();
        Self {
            arms: arm::SHIPPED.iter().map(|s| s.to_string()).collect(),
            out: root.join("fmus/nn_adaptive_ctrl/weights"),
        }
    }
}

impl Destination {
    /// Takes `--arm` or `--out` (with its value from `args`); returns whether `arg` was one.
    pub fn take(
        &mut self,
        arg: &str,
        args: &mut impl Iterator<Item = String>,
    ) -> Result<bool, String> {
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        match arg {
            "--arm" => {
                let arm = value()?;
                if arm != "all" {
                    self.arms = vec![arm];
                }
            }
            "--out" => self.out = std::path::PathBuf::from(value()?),
            _ => return Ok(false),
        }
        Ok(true)
    }
}

/// The usage of [`Destination`]'s options.
pub const DESTINATION_USAGE: &str = "[--arm lab9|orbit9|all] [--out DIR]";

/// The options of the RBF-BP trainer: the destination, the network's size and training
/// schedule.
pub struct CommonOptions {
    pub destination: Destination,
    pub rbf_units: usize,
    pub hidden_units: usize,
    pub config: rbf_bp::TrainingConfig,
}

impl CommonOptions {
    /// Both shipped arms into fmus/nn_adaptive_ctrl/weights/, with this network's size
    /// and schedule.
    pub fn new(rbf_units: usize, hidden_units: usize, config: rbf_bp::TrainingConfig) -> Self {
        Self {
            destination: Destination::default(),
            rbf_units,
            hidden_units,
            config,
        }
    }

    /// Takes `arg` (with its value from `args`) if it is one of the common options;
    /// returns whether it was.
    pub fn take(
        &mut self,
        arg: &str,
        args: &mut impl Iterator<Item = String>,
    ) -> Result<bool, String> {
        if self.destination.take(arg, args)? {
            return Ok(true);
        }
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        let config = &mut self.config;
        match arg {
            "--seed" => config.seed = number(arg, value()?)?,
            "--epochs" => config.max_epochs = number(arg, value()?)?,
            "--rbf-units" => self.rbf_units = number(arg, value()?)?,
            "--hidden-units" => self.hidden_units = number(arg, value()?)?,
            "--learning-rate" => config.learning_rate = number(arg, value()?)?,
            "--final-learning-rate-fraction" => {
                config.final_learning_rate_fraction = number(arg, value()?)?
            }
            "--batch-size" => config.batch_size = Some(number(arg, value()?)?),
            _ => return Ok(false),
        }
        Ok(true)
    }
}

/// The usage line of the common options.
pub const COMMON_USAGE: &str = "[--arm lab9|orbit9|all] [--seed N] [--epochs N] [--out DIR] [--rbf-units N] [--hidden-units N] [--learning-rate X] [--final-learning-rate-fraction X] [--batch-size N]";

/// Runs `train` (which reports each epoch and its SSE) with `bar` showing the epochs and,
/// every thousandth of them, the SSE against `config`'s target; returns what `train` gives
/// and the seconds it took.
pub fn train_with_progress<T>(
    name: &str,
    bar: &ProgressBar,
    config: &rbf_bp::TrainingConfig,
    train: impl FnOnce(&mut dyn FnMut(usize, f64)) -> Result<T, String>,
) -> Result<(T, f64), String> {
    bar.set_length(config.max_epochs as u64);
    bar.set_position(0);
    let (target, stride) = (config.target_sse, (config.max_epochs / 1000).max(1));
    let started = Instant::now();
    let trained = train(&mut |epoch, sse| {
        bar.set_position(epoch as u64);
        if epoch % stride == 0 {
            bar.set_message(format!("{name}: SSE {sse:.4e} (target {target:.1e})"));
        }
    })?;
    Ok((trained, started.elapsed().as_secs_f64()))
}

/// The path `out/file_name` of a weights file, with the folder `out` made if it is missing.
pub fn weights_file(out: &Path, file_name: &str) -> Result<PathBuf, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(out.join(file_name))
}

/// Writes `weights` as `out/file_name` and closes `bar` with the final SSE; returns the path.
pub fn save_weights(
    weights: &rbf_bp::Weights,
    out: &Path,
    file_name: &str,
    name: &str,
    bar: &ProgressBar,
) -> Result<PathBuf, String> {
    let path = weights_file(out, file_name)?;
    weights.save(&path).map_err(|e| e.to_string())?;
    bar.finish_with_message(format!(
        "{name}: SSE {:.4e} after {} epochs",
        weights.final_sse, weights.training_epochs
    ));
    Ok(path)
}
