//! What the `train` and `train_correction` commands share: the options' numbers, and the
//! arms trained side by side, each on its thread with its progress bar.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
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

/// The options both commands take: which arms, where the weights go, and the network's
/// size and training schedule.
pub struct CommonOptions {
    pub arms: Vec<String>,
    pub out: std::path::PathBuf,
    pub rbf_units: usize,
    pub hidden_units: usize,
    pub config: rbf_bp::TrainingConfig,
}

impl CommonOptions {
    /// Both shipped arms into fmus/nn_adaptive_ctrl/weights/, with this network's size
    /// and schedule.
    pub fn new(rbf_units: usize, hidden_units: usize, config: rbf_bp::TrainingConfig) -> Self {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .ancestors()
            .nth(2)
            .expect("tools/train is two levels below the workspace root")
            .to_path_buf();
        Self {
            arms: arm::SHIPPED.iter().map(|s| s.to_string()).collect(),
            out: root.join("fmus/nn_adaptive_ctrl/weights"),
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
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        let config = &mut self.config;
        match arg {
            "--arm" => {
                let arm = value()?;
                if arm != "all" {
                    self.arms = vec![arm];
                }
            }
            "--seed" => config.seed = number(arg, value()?)?,
            "--epochs" => config.max_epochs = number(arg, value()?)?,
            "--rbf-units" => self.rbf_units = number(arg, value()?)?,
            "--hidden-units" => self.hidden_units = number(arg, value()?)?,
            "--learning-rate" => config.learning_rate = number(arg, value()?)?,
            "--final-learning-rate-fraction" => {
                config.final_learning_rate_fraction = number(arg, value()?)?
            }
            "--batch-size" => config.batch_size = Some(number(arg, value()?)?),
            "--out" => self.out = std::path::PathBuf::from(value()?),
            _ => return Ok(false),
        }
        Ok(true)
    }
}

/// The usage line of the common options.
pub const COMMON_USAGE: &str = "[--arm lab9|orbit9|all] [--seed N] [--epochs N] [--out DIR] [--rbf-units N] [--hidden-units N] [--learning-rate X] [--final-learning-rate-fraction X] [--batch-size N]";
