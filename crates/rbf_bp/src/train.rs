//! Training of the RBF-BP network, Steps 1-8 of the paper's section III.
//!
//! - Step 1: inputs and targets are scaled ([`crate::scaling`]); the centres
//!   are placed by k-means on the scaled inputs and the widths are set from the
//!   centre spacing ([`crate::kmeans`]); the weights of both sigmoid layers are
//!   drawn uniformly from `±sqrt(6 / (fan_in + fan_out))` (Glorot and Bengio
//!   2010) and the biases (thresholds Ω) start at zero. The paper draws them
//!   from `[0, 1]`; weights that are all positive push every sigmoid into the
//!   same half of its range, where the units learn the same thing, slowly.
//! - Steps 2-4: forward pass (27)-(30) of each sample.
//! - Step 5: `E = ½ Σ‖t − y‖²` (31) over the whole training set.
//! - Steps 6-7: back-propagation through every layer (see [`crate::network`])
//!   and gradient descent with momentum, the generalisation of (32)-(33):
//!   `Δw(t) = μ Δw(t−1) − α ∂E_batch/∂w / batch_len`, `w += Δw`. The mean over
//!   the batch keeps `α` meaningful for any batch size; `α` may fall linearly over the
//!   epochs (`final_learning_rate_fraction`). Centres and widths use
//!   `α × rbf_learning_rate_scale` (0 keeps the k-means placement, as a classic
//!   RBF network would), and widths are kept at or above [`MIN_WIDTH`].
//! - Step 8: stop when `E` of the whole set after an epoch is at most
//!   `target_sse` (converged) or after `max_epochs` epochs.
//!
//! One "iteration" `t` of Step 8 is one epoch: a pass over every sample, in
//! mini-batches whose order the PRNG shuffles each epoch (or one full batch).
//! The seed is expanded into three independent streams, for k-means, the
//! initial weights and the batch order, so that changing, say, the batch size
//! does not change the initial network.

use crate::error::{invalid_parameter, Error, Result};
use crate::kmeans::{k_means, widths_from_spacing};
use crate::network::{Architecture, BackpropBuffers, Network, ParameterGroup, Parameters};
use crate::prng::{splitmix64, Xoshiro256StarStar};
use crate::samples::Samples;
use crate::scaling::{LinearScaling, INPUT_SCALED_RANGE, OUTPUT_SCALED_RANGE};

/// Smallest kernel width σ_j, in scaled input units (the inputs span `[-1, 1]`).
pub const MIN_WIDTH: f64 = 1e-3;

/// Hyper-parameters of [`train`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingConfig {
    /// Seed of every random choice; the same seed gives bit-identical weights.
    pub seed: u64,
    /// Iteration limit N of Steps 1 and 8, in epochs.
    pub max_epochs: usize,
    /// Target error E of Steps 1 and 8, on `½ Σ‖t − y‖²` of the scaled
    /// targets (each in `[0.1, 0.9]`) over the whole training set.
    pub target_sse: f64,
    /// Learning rate α of (33), positive.
    pub learning_rate: f64,
    /// The learning rate falls linearly from `learning_rate` in the first epoch to
    /// `learning_rate × final_learning_rate_fraction` in epoch `max_epochs`, in (0, 1];
    /// 1 keeps it constant. A smaller step late in training lets the weights settle below
    /// the noise floor that a constant stochastic step leaves. Linear so that only
    /// IEEE-exact operations are involved and training stays reproducible bit for bit.
    pub final_learning_rate_fraction: f64,
    /// Momentum μ in `[0, 1)`.
    pub momentum: f64,
    /// Samples per update; `None` is one full batch per epoch.
    pub batch_size: Option<usize>,
    /// Factor on `learning_rate` for the centres and widths; `0` freezes them.
    pub rbf_learning_rate_scale: f64,
    /// Limit on Lloyd iterations of k-means (at least 1).
    pub kmeans_max_iterations: usize,
    /// σ_j = `width_factor` × mean distance to the `width_neighbours` nearest
    /// other centres.
    pub width_factor: f64,
    /// See `width_factor` (at least 1; capped at `rbf_units − 1`).
    pub width_neighbours: usize,
}

impl Default for TrainingConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            max_epochs: 10_000,
            target_sse: 1e-3,
            learning_rate: 0.5,
            final_learning_rate_fraction: 1.0,
            momentum: 0.9,
            batch_size: Some(8),
            rbf_learning_rate_scale: 1.0,
            kmeans_max_iterations: 300,
            width_factor: 1.0,
            width_neighbours: 2,
        }
    }
}

impl TrainingConfig {
    /// Refuses values outside their domains, naming the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.target_sse.is_finite() && self.target_sse >= 0.0) {
            return Err(invalid_parameter(
                "target_sse",
                format!("{} is not a finite non-negative number", self.target_sse),
            ));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(invalid_parameter(
                "learning_rate",
                format!("{} is not a finite positive number", self.learning_rate),
            ));
        }
        if !(self.final_learning_rate_fraction.is_finite()
            && self.final_learning_rate_fraction > 0.0
            && self.final_learning_rate_fraction <= 1.0)
        {
            return Err(invalid_parameter(
                "final_learning_rate_fraction",
                format!("{} is not in (0, 1]", self.final_learning_rate_fraction),
            ));
        }
        if !(self.momentum.is_finite() && (0.0..1.0).contains(&self.momentum)) {
            return Err(invalid_parameter(
                "momentum",
                format!("{} is not in [0, 1)", self.momentum),
            ));
        }
        if self.batch_size == Some(0) {
            return Err(invalid_parameter(
                "batch_size",
                "must be at least 1 (or None for full batches)",
            ));
        }
        if !(self.rbf_learning_rate_scale.is_finite() && self.rbf_learning_rate_scale >= 0.0) {
            return Err(invalid_parameter(
                "rbf_learning_rate_scale",
                format!(
                    "{} is not a finite non-negative number",
                    self.rbf_learning_rate_scale
                ),
            ));
        }
        if self.kmeans_max_iterations == 0 {
            return Err(invalid_parameter(
                "kmeans_max_iterations",
                "must be at least 1",
            ));
        }
        if !(self.width_factor.is_finite() && self.width_factor > 0.0) {
            return Err(invalid_parameter(
                "width_factor",
                format!("{} is not a finite positive number", self.width_factor),
            ));
        }
        if self.width_neighbours == 0 {
            return Err(invalid_parameter("width_neighbours", "must be at least 1"));
        }
        Ok(())
    }
}

/// What happened during [`train`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingReport {
    /// The seed used.
    pub seed: u64,
    /// Epochs run (0 if the initial network already met the target).
    pub epochs: usize,
    /// `E` (31) of the initial network.
    pub initial_sse: f64,
    /// `E` (31) of the returned network on the training set.
    pub final_sse: f64,
    /// Whether `final_sse <= target_sse` (Step 8, condition 1).
    pub converged: bool,
    /// Lloyd iterations of k-means.
    pub kmeans_iterations: usize,
    /// Whether k-means converged within its limit.
    pub kmeans_converged: bool,
}

/// A trained network and how it was obtained.
#[derive(Debug, Clone, PartialEq)]
pub struct Trained {
    /// The network.
    pub network: Network,
    /// The training record.
    pub report: TrainingReport,
}

/// Weights drawn uniformly from `±sqrt(6 / (fan_in + fan_out))`.
fn glorot_uniform(rng: &mut Xoshiro256StarStar, fan_in: usize, fan_out: usize) -> Vec<f64> {
    let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
    (0..fan_in * fan_out)
        .map(|_| rng.uniform(-limit, limit))
        .collect()
}

/// Scales every row of `rows` with `scaling`.
fn scale_rows(rows: &[f64], scaling: &LinearScaling) -> Vec<f64> {
    let dim = scaling.dim();
    let mut scaled = Vec::with_capacity(rows.len());
    for row in rows.chunks_exact(dim) {
        scaled.extend(
            row.iter()
                .enumerate()
                .map(|(index, &value)| scaling.to_scaled(index, value)),
        );
    }
    scaled
}

/// Builds and trains a network on `samples` (Steps 1-8, module documentation),
/// calling `on_progress(epoch, sse)` with epoch 0 for the initial network and
/// after every epoch.
pub fn train(
    architecture: Architecture,
    samples: &Samples,
    config: &TrainingConfig,
    mut on_progress: impl FnMut(usize, f64),
) -> Result<Trained> {
    architecture.validate()?;
    config.validate()?;
    if samples.input_dim() != architecture.inputs || samples.output_dim() != architecture.outputs {
        return Err(Error::InvalidSamples(format!(
            "samples have {} inputs and {} outputs, the architecture {} and {}",
            samples.input_dim(),
            samples.output_dim(),
            architecture.inputs,
            architecture.outputs
        )));
    }
    if samples.is_empty() {
        return Err(Error::InvalidSamples("no training samples".into()));
    }

    let mut seed_expander = config.seed;
    let mut clustering_rng = Xoshiro256StarStar::from_seed(splitmix64(&mut seed_expander));
    let mut initial_weights_rng = Xoshiro256StarStar::from_seed(splitmix64(&mut seed_expander));
    let mut batch_order_rng = Xoshiro256StarStar::from_seed(splitmix64(&mut seed_expander));

    // Step 1: scalings, centres, widths, initial weights.
    let input_scaling =
        LinearScaling::fit(samples.inputs(), architecture.inputs, INPUT_SCALED_RANGE);
    let output_scaling =
        LinearScaling::fit(samples.targets(), architecture.outputs, OUTPUT_SCALED_RANGE);
    let scaled_inputs = scale_rows(samples.inputs(), &input_scaling);
    let scaled_targets = scale_rows(samples.targets(), &output_scaling);
    let clustering = k_means(
        &scaled_inputs,
        architecture.inputs,
        architecture.rbf_units,
        config.kmeans_max_iterations,
        &mut clustering_rng,
    )?;
    let widths = widths_from_spacing(
        &clustering.centres,
        architecture.inputs,
        &scaled_inputs,
        config.width_neighbours,
        config.width_factor,
        MIN_WIDTH,
    )?;
    let parameters = Parameters {
        centres: clustering.centres,
        widths,
        hidden_weights: glorot_uniform(
            &mut initial_weights_rng,
            architecture.rbf_units,
            architecture.hidden_units,
        ),
        hidden_biases: vec![0.0; architecture.hidden_units],
        output_weights: glorot_uniform(
            &mut initial_weights_rng,
            architecture.hidden_units,
            architecture.outputs,
        ),
        output_biases: vec![0.0; architecture.outputs],
    };
    let mut network = Network::from_parts(architecture, input_scaling, output_scaling, parameters);

    let sample_count = samples.len();
    let batch_size = config.batch_size.unwrap_or(sample_count).min(sample_count);
    let mut order: Vec<usize> = (0..sample_count).collect();
    let mut gradient = Parameters::zeros(&architecture);
    let mut velocity = Parameters::zeros(&architecture);
    let mut buffers = BackpropBuffers::new(architecture);

    let initial_sse = network.scaled_sse(&scaled_inputs, &scaled_targets, &mut buffers.activations);
    on_progress(0, initial_sse);
    if !initial_sse.is_finite() {
        return Err(Error::Diverged {
            epoch: 0,
            sse: initial_sse,
        });
    }
    let mut sse = initial_sse;
    let mut epochs = 0;
    while sse > config.target_sse && epochs < config.max_epochs {
        epochs += 1;
        if batch_size < sample_count {
            batch_order_rng.shuffle(&mut order);
        }
        let progress = if config.max_epochs > 1 {
            (epochs - 1) as f64 / (config.max_epochs - 1) as f64
        } else {
            0.0
        };
        let learning_rate =
            config.learning_rate * (1.0 - (1.0 - config.final_learning_rate_fraction) * progress);
        for batch in order.chunks(batch_size) {
            gradient.fill_zero();
            for &sample in batch {
                network.backpropagate(
                    &scaled_inputs
                        [sample * architecture.inputs..(sample + 1) * architecture.inputs],
                    &scaled_targets
                        [sample * architecture.outputs..(sample + 1) * architecture.outputs],
                    &mut buffers,
                    &mut gradient,
                );
            }
            let step = learning_rate / batch.len() as f64;
            for group in ParameterGroup::ALL {
                let group_step = match group {
                    ParameterGroup::Centres | ParameterGroup::Widths => {
                        step * config.rbf_learning_rate_scale
                    }
                    _ => step,
                };
                for ((change, &slope), value) in velocity
                    .group_mut(group)
                    .iter_mut()
                    .zip(gradient.group(group))
                    .zip(network.parameters_mut(group).iter_mut())
                {
                    *change = config.momentum * *change - group_step * slope;
                    *value += *change;
                }
            }
            for width in network.parameters_mut(ParameterGroup::Widths) {
                *width = width.max(MIN_WIDTH);
            }
        }
        sse = network.scaled_sse(&scaled_inputs, &scaled_targets, &mut buffers.activations);
        on_progress(epochs, sse);
        if !sse.is_finite() {
            return Err(Error::Diverged { epoch: epochs, sse });
        }
    }

    Ok(Trained {
        network,
        report: TrainingReport {
            seed: config.seed,
            epochs,
            initial_sse,
            final_sse: sse,
            converged: sse <= config.target_sse,
            kmeans_iterations: clustering.iterations,
            kmeans_converged: clustering.converged,
        },
    })
}
