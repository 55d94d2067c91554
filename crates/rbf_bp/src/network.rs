//! The combined RBF-BP network of the paper's section III and its exact
//! gradient.
//!
//! With `s` the scaled input (see [`crate::scaling`]):
//!
//! - RBF layer (27): `φ_j = exp(−‖s − c_j‖² / (2 σ_j²))`, `j = 1..rbf_units`;
//! - hidden sigmoid layer (28), (29): `h_k = F(Σ_j W1_kj φ_j + b1_k)`;
//! - output sigmoid layer (30): `y_m = F(Σ_k W2_mk h_k + b2_m)`, then mapped
//!   back to physical units by the output scaling;
//! - error (31) on the scaled targets `t`: `E = ½ Σ_samples Σ_m (t_m − y_m)²`.
//!
//! The paper's thresholds Ω are the biases `b1`, `b2`. Its update (32)-(33)
//! covers the output layer only; [`Network::sse_gradient`] back-propagates
//! through every trainable group:
//!
//! - `δ_m = (y_m − t_m) y_m (1 − y_m)` (that is `−ERR_m` of (32));
//!   `∂E/∂W2_mk = δ_m h_k`, `∂E/∂b2_m = δ_m`;
//! - `ε_k = h_k (1 − h_k) Σ_m W2_mk δ_m`; `∂E/∂W1_kj = ε_k φ_j`, `∂E/∂b1_k = ε_k`;
//! - `g_j = ∂E/∂φ_j = Σ_k W1_kj ε_k`; since `∂φ_j/∂c_ji = φ_j (s_i − c_ji) / σ_j²`
//!   and `∂φ_j/∂σ_j = φ_j ‖s − c_j‖² / σ_j³`:
//!   `∂E/∂c_ji = g_j φ_j (s_i − c_ji) / σ_j²`, `∂E/∂σ_j = g_j φ_j ‖s − c_j‖² / σ_j³`.

use serde::{Deserialize, Serialize};

use crate::error::{invalid_parameter, Error, Result};
use crate::kmeans::squared_distance;
use crate::math::{exp, sigmoid};
use crate::samples::Samples;
use crate::scaling::LinearScaling;

/// Sizes of the four layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Architecture {
    /// Network inputs (N_1 of (27) in the paper's notation for the input layer).
    pub inputs: usize,
    /// Gaussian kernels of the RBF layer (27).
    pub rbf_units: usize,
    /// Sigmoid units of the hidden BP layer (29), N_2.
    pub hidden_units: usize,
    /// Sigmoid units of the output layer (30), N_3.
    pub outputs: usize,
}

impl Architecture {
    /// Refuses a layer of size zero.
    pub fn validate(&self) -> Result<()> {
        for (parameter, size) in [
            ("inputs", self.inputs),
            ("rbf_units", self.rbf_units),
            ("hidden_units", self.hidden_units),
            ("outputs", self.outputs),
        ] {
            if size == 0 {
                return Err(invalid_parameter(
                    parameter,
                    "a layer needs at least one unit",
                ));
            }
        }
        Ok(())
    }
}

/// The six groups of trainable parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParameterGroup {
    /// Kernel centres `c_j` (the paper's `w_{1,j}`), `rbf_units × inputs`, in scaled input units.
    Centres,
    /// Kernel widths `σ_j`, `rbf_units`, in scaled input units.
    Widths,
    /// `W1`, `hidden_units × rbf_units` (the paper's `w_{2,k}`).
    HiddenWeights,
    /// `b1`, `hidden_units` (thresholds Ω of the hidden layer).
    HiddenBiases,
    /// `W2`, `outputs × hidden_units` (the paper's `w_{3,m}`).
    OutputWeights,
    /// `b2`, `outputs` (thresholds Ω_m of (33)).
    OutputBiases,
}

impl ParameterGroup {
    /// Every group, in storage order.
    pub const ALL: [Self; 6] = [
        Self::Centres,
        Self::Widths,
        Self::HiddenWeights,
        Self::HiddenBiases,
        Self::OutputWeights,
        Self::OutputBiases,
    ];

    /// The group's field name in the weights file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Centres => "centres",
            Self::Widths => "widths",
            Self::HiddenWeights => "hidden_weights",
            Self::HiddenBiases => "hidden_biases",
            Self::OutputWeights => "output_weights",
            Self::OutputBiases => "output_biases",
        }
    }
}

/// Values for every trainable parameter, in flat row-major buffers. The same
/// layout holds a gradient `∂E/∂(parameter)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameters {
    pub(crate) centres: Vec<f64>,
    pub(crate) widths: Vec<f64>,
    pub(crate) hidden_weights: Vec<f64>,
    pub(crate) hidden_biases: Vec<f64>,
    pub(crate) output_weights: Vec<f64>,
    pub(crate) output_biases: Vec<f64>,
}

impl Parameters {
    /// All zeros for `architecture`.
    pub(crate) fn zeros(architecture: &Architecture) -> Self {
        let Architecture {
            inputs,
            rbf_units,
            hidden_units,
            outputs,
        } = *architecture;
        Self {
            centres: vec![0.0; rbf_units * inputs],
            widths: vec![0.0; rbf_units],
            hidden_weights: vec![0.0; hidden_units * rbf_units],
            hidden_biases: vec![0.0; hidden_units],
            output_weights: vec![0.0; outputs * hidden_units],
            output_biases: vec![0.0; outputs],
        }
    }

    /// One group, row-major.
    pub fn group(&self, group: ParameterGroup) -> &[f64] {
        match group {
            ParameterGroup::Centres => &self.centres,
            ParameterGroup::Widths => &self.widths,
            ParameterGroup::HiddenWeights => &self.hidden_weights,
            ParameterGroup::HiddenBiases => &self.hidden_biases,
            ParameterGroup::OutputWeights => &self.output_weights,
            ParameterGroup::OutputBiases => &self.output_biases,
        }
    }

    /// One group, mutable; its length is fixed by the architecture.
    pub fn group_mut(&mut self, group: ParameterGroup) -> &mut [f64] {
        match group {
            ParameterGroup::Centres => &mut self.centres,
            ParameterGroup::Widths => &mut self.widths,
            ParameterGroup::HiddenWeights => &mut self.hidden_weights,
            ParameterGroup::HiddenBiases => &mut self.hidden_biases,
            ParameterGroup::OutputWeights => &mut self.output_weights,
            ParameterGroup::OutputBiases => &mut self.output_biases,
        }
    }

    /// Sets every value to zero (keeps the allocation).
    pub(crate) fn fill_zero(&mut self) {
        for group in ParameterGroup::ALL {
            self.group_mut(group).fill(0.0);
        }
    }
}

/// Preallocated buffers for [`Network::forward`], so inference does not touch
/// the heap. Create one per network (and per thread) with [`Network::workspace`].
#[derive(Debug, Clone)]
pub struct Workspace {
    architecture: Architecture,
    scaled_input: Vec<f64>,
    rbf: Vec<f64>,
    hidden: Vec<f64>,
    scaled_output: Vec<f64>,
}

impl Workspace {
    fn new(architecture: Architecture) -> Self {
        Self {
            architecture,
            scaled_input: vec![0.0; architecture.inputs],
            rbf: vec![0.0; architecture.rbf_units],
            hidden: vec![0.0; architecture.hidden_units],
            scaled_output: vec![0.0; architecture.outputs],
        }
    }

    /// The RBF layer's activations φ_j (27) of the last [`Network::forward`].
    pub fn rbf_activations(&self) -> &[f64] {
        &self.rbf
    }

    /// The hidden layer's activations (29) of the last [`Network::forward`].
    pub fn hidden_activations(&self) -> &[f64] {
        &self.hidden
    }

    /// The output layer's activations (30) of the last forward pass, in the
    /// scaled range, before the output scaling.
    pub fn scaled_outputs(&self) -> &[f64] {
        &self.scaled_output
    }
}

/// Extra buffers that back-propagation needs besides a [`Workspace`].
#[derive(Debug, Clone)]
pub(crate) struct BackpropBuffers {
    pub(crate) activations: Workspace,
    output_delta: Vec<f64>,
    hidden_delta: Vec<f64>,
}

impl BackpropBuffers {
    pub(crate) fn new(architecture: Architecture) -> Self {
        Self {
            activations: Workspace::new(architecture),
            output_delta: vec![0.0; architecture.outputs],
            hidden_delta: vec![0.0; architecture.hidden_units],
        }
    }
}

/// Errors of a network on a set of samples, see [`Network::evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// `E` of (31) with the factor ½, on the scaled targets.
    pub sse: f64,
    /// Largest absolute error of each output, in physical units.
    pub max_abs_error: Vec<f64>,
    /// Root-mean-square error of each output, in physical units.
    pub rms_error: Vec<f64>,
}

/// A trained (or loaded) RBF-BP network.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    architecture: Architecture,
    input_scaling: LinearScaling,
    output_scaling: LinearScaling,
    parameters: Parameters,
}

/// `bias + Σ weights_i values_i`, summed left to right so that every build
/// rounds identically.
fn affine(bias: f64, weights: &[f64], values: &[f64]) -> f64 {
    weights
        .iter()
        .zip(values)
        .fold(bias, |sum, (weight, value)| sum + weight * value)
}

impl Network {
    /// Assembles a network; the caller has checked every length.
    pub(crate) fn from_parts(
        architecture: Architecture,
        input_scaling: LinearScaling,
        output_scaling: LinearScaling,
        parameters: Parameters,
    ) -> Self {
        Self {
            architecture,
            input_scaling,
            output_scaling,
            parameters,
        }
    }

    /// Layer sizes.
    pub fn architecture(&self) -> Architecture {
        self.architecture
    }

    /// Map from physical inputs to the scaled inputs of the RBF layer.
    pub fn input_scaling(&self) -> &LinearScaling {
        &self.input_scaling
    }

    /// Map between physical targets and the sigmoid outputs (30).
    pub fn output_scaling(&self) -> &LinearScaling {
        &self.output_scaling
    }

    /// Every trainable parameter.
    pub fn parameters(&self) -> &Parameters {
        &self.parameters
    }

    /// One group of trainable parameters, mutable (for experiments such as a
    /// finite-difference check). Widths must stay positive for (27) to make sense.
    pub fn parameters_mut(&mut self, group: ParameterGroup) -> &mut [f64] {
        self.parameters.group_mut(group)
    }

    /// Buffers for [`Self::forward`].
    pub fn workspace(&self) -> Workspace {
        Workspace::new(self.architecture)
    }

    /// Evaluates the network on `input` (physical units) and writes the outputs
    /// in physical units to `output`. Does not allocate.
    pub fn forward(
        &self,
        workspace: &mut Workspace,
        input: &[f64],
        output: &mut [f64],
    ) -> Result<()> {
        if workspace.architecture != self.architecture {
            return Err(Error::WorkspaceMismatch);
        }
        if input.len() != self.architecture.inputs {
            return Err(Error::LengthMismatch {
                argument: "input",
                expected: self.architecture.inputs,
                actual: input.len(),
            });
        }
        if output.len() != self.architecture.outputs {
            return Err(Error::LengthMismatch {
                argument: "output",
                expected: self.architecture.outputs,
                actual: output.len(),
            });
        }
        for (index, (scaled, &physical)) in workspace.scaled_input.iter_mut().zip(input).enumerate()
        {
            *scaled = self.input_scaling.to_scaled(index, physical);
        }
        self.propagate_scaled(workspace);
        for (index, (physical, &scaled)) in
            output.iter_mut().zip(&workspace.scaled_output).enumerate()
        {
            *physical = self.output_scaling.to_physical(index, scaled);
        }
        Ok(())
    }

    /// (27)-(30) from `workspace.scaled_input` to `workspace.scaled_output`.
    /// Training and inference share this one code path, so the SSE reported by
    /// training is exactly that of the network that is saved.
    fn propagate_scaled(&self, workspace: &mut Workspace) {
        let Architecture {
            inputs,
            rbf_units,
            hidden_units,
            ..
        } = self.architecture;
        let parameters = &self.parameters;
        for ((centre, &width), activation) in parameters
            .centres
            .chunks_exact(inputs)
            .zip(&parameters.widths)
            .zip(workspace.rbf.iter_mut())
        {
            let distance_squared = squared_distance(&workspace.scaled_input, centre);
            *activation = exp(-distance_squared / (2.0 * width * width));
        }
        for ((weights, &bias), activation) in parameters
            .hidden_weights
            .chunks_exact(rbf_units)
            .zip(&parameters.hidden_biases)
            .zip(workspace.hidden.iter_mut())
        {
            *activation = sigmoid(affine(bias, weights, &workspace.rbf));
        }
        for ((weights, &bias), activation) in parameters
            .output_weights
            .chunks_exact(hidden_units)
            .zip(&parameters.output_biases)
            .zip(workspace.scaled_output.iter_mut())
        {
            *activation = sigmoid(affine(bias, weights, &workspace.hidden));
        }
    }

    /// `E` of (31) over pre-scaled samples (row-major), summed exactly as
    /// [`Self::evaluate`] sums it.
    pub(crate) fn scaled_sse(
        &self,
        scaled_inputs: &[f64],
        scaled_targets: &[f64],
        workspace: &mut Workspace,
    ) -> f64 {
        let mut sse = 0.0;
        for (scaled_input, scaled_target) in scaled_inputs
            .chunks_exact(self.architecture.inputs)
            .zip(scaled_targets.chunks_exact(self.architecture.outputs))
        {
            workspace.scaled_input.copy_from_slice(scaled_input);
            self.propagate_scaled(workspace);
            let mut squared_error_sum = 0.0;
            for (&output, &target) in workspace.scaled_output.iter().zip(scaled_target) {
                let error = output - target;
                squared_error_sum += error * error;
            }
            sse += 0.5 * squared_error_sum;
        }
        sse
    }

    /// Forward pass on one scaled sample, then adds its gradient to `gradient`.
    /// Returns the sample's `½ Σ_m (t_m − y_m)²`.
    pub(crate) fn backpropagate(
        &self,
        scaled_input: &[f64],
        scaled_target: &[f64],
        buffers: &mut BackpropBuffers,
        gradient: &mut Parameters,
    ) -> f64 {
        let Architecture {
            inputs,
            rbf_units,
            hidden_units,
            ..
        } = self.architecture;
        let parameters = &self.parameters;
        buffers
            .activations
            .scaled_input
            .copy_from_slice(scaled_input);
        self.propagate_scaled(&mut buffers.activations);
        let Workspace {
            scaled_input,
            rbf,
            hidden,
            scaled_output,
            ..
        } = &buffers.activations;

        let mut squared_error_sum = 0.0;
        for ((delta, &output), &target) in buffers
            .output_delta
            .iter_mut()
            .zip(scaled_output)
            .zip(scaled_target)
        {
            let error = output - target;
            squared_error_sum += error * error;
            *delta = error * output * (1.0 - output);
        }
        accumulate_layer_gradient(
            &mut gradient.output_weights,
            &mut gradient.output_biases,
            &buffers.output_delta,
            hidden,
        );

        for (hidden_index, (delta, &activation)) in
            buffers.hidden_delta.iter_mut().zip(hidden).enumerate()
        {
            let back = back_propagated(
                &parameters.output_weights,
                hidden_index,
                hidden_units,
                &buffers.output_delta,
            );
            *delta = activation * (1.0 - activation) * back;
        }
        accumulate_layer_gradient(
            &mut gradient.hidden_weights,
            &mut gradient.hidden_biases,
            &buffers.hidden_delta,
            rbf,
        );

        for (rbf_index, (((centre, &width), &activation), (gradient_centre, gradient_width))) in
            parameters
                .centres
                .chunks_exact(inputs)
                .zip(&parameters.widths)
                .zip(rbf.iter())
                .zip(
                    gradient
                        .centres
                        .chunks_exact_mut(inputs)
                        .zip(gradient.widths.iter_mut()),
                )
                .enumerate()
        {
            let error_per_activation = back_propagated(
                &parameters.hidden_weights,
                rbf_index,
                rbf_units,
                &buffers.hidden_delta,
            );
            let width_squared = width * width;
            let common = error_per_activation * activation / width_squared;
            for ((slot, &coordinate), &value) in
                gradient_centre.iter_mut().zip(centre).zip(scaled_input)
            {
                *slot += common * (value - coordinate);
            }
            *gradient_width += common * squared_distance(scaled_input, centre) / width;
        }
        0.5 * squared_error_sum
    }

    /// Scales one sample with the network's own maps (the same arithmetic as
    /// [`Self::forward`]).
    pub(crate) fn scale_sample(
        &self,
        input: &[f64],
        target: &[f64],
        scaled_input: &mut [f64],
        scaled_target: &mut [f64],
    ) {
        for (index, (scaled, &physical)) in scaled_input.iter_mut().zip(input).enumerate() {
            *scaled = self.input_scaling.to_scaled(index, physical);
        }
        for (index, (scaled, &physical)) in scaled_target.iter_mut().zip(target).enumerate() {
            *scaled = self.output_scaling.to_scaled(index, physical);
        }
    }

    fn check_samples(&self, samples: &Samples) -> Result<()> {
        if samples.input_dim() != self.architecture.inputs
            || samples.output_dim() != self.architecture.outputs
        {
            return Err(Error::InvalidSamples(format!(
                "samples have {} inputs and {} outputs, the network {} and {}",
                samples.input_dim(),
                samples.output_dim(),
                self.architecture.inputs,
                self.architecture.outputs
            )));
        }
        if samples.is_empty() {
            return Err(Error::InvalidSamples("no samples".into()));
        }
        Ok(())
    }

    /// `E = ½ Σ‖t − y‖²` (31) over `samples`, on the scaled targets, and its
    /// gradient with respect to every parameter group (module documentation).
    pub fn sse_gradient(&self, samples: &Samples) -> Result<(f64, Parameters)> {
        self.check_samples(samples)?;
        let mut gradient = Parameters::zeros(&self.architecture);
        let mut buffers = BackpropBuffers::new(self.architecture);
        let mut scaled_input = vec![0.0; self.architecture.inputs];
        let mut scaled_target = vec![0.0; self.architecture.outputs];
        let mut sse = 0.0;
        for (input, target) in samples.iter() {
            self.scale_sample(input, target, &mut scaled_input, &mut scaled_target);
            sse += self.backpropagate(&scaled_input, &scaled_target, &mut buffers, &mut gradient);
        }
        Ok((sse, gradient))
    }

    /// `E = ½ Σ‖t − y‖²` (31) over `samples`, on the scaled targets.
    pub fn sse(&self, samples: &Samples) -> Result<f64> {
        Ok(self.evaluate(samples)?.sse)
    }

    /// SSE (31) and per-output errors in physical units on `samples`.
    pub fn evaluate(&self, samples: &Samples) -> Result<Evaluation> {
        self.check_samples(samples)?;
        let outputs = self.architecture.outputs;
        let mut workspace = self.workspace();
        let mut output = vec![0.0; outputs];
        let mut sse = 0.0;
        let mut max_abs_error = vec![0.0_f64; outputs];
        let mut squared_error = vec![0.0; outputs];
        for (input, target) in samples.iter() {
            self.forward(&mut workspace, input, &mut output)?;
            // Summed in the same order as in training, so that this SSE of the
            // training set equals the one training reported, to the last bit.
            let mut squared_error_sum = 0.0;
            for (index, (&scaled, &physical_target)) in
                workspace.scaled_output.iter().zip(target).enumerate()
            {
                let scaled_error = scaled - self.output_scaling.to_scaled(index, physical_target);
                squared_error_sum += scaled_error * scaled_error;
                let physical_error = output[index] - physical_target;
                max_abs_error[index] = max_abs_error[index].max(physical_error.abs());
                squared_error[index] += physical_error * physical_error;
            }
            sse += 0.5 * squared_error_sum;
        }
        let count = samples.len() as f64;
        let rms_error = squared_error
            .iter()
            .map(|sum| (sum / count).sqrt())
            .collect();
        Ok(Evaluation {
            sse,
            max_abs_error,
            rms_error,
        })
    }
}

/// Adds the gradient of one sigmoid layer for one sample: `dW[j][i] += delta[j] x[i]` for
/// the row-major weights (one row per unit) and `db[j] += delta[j]`.
fn accumulate_layer_gradient(
    weights: &mut [f64],
    biases: &mut [f64],
    deltas: &[f64],
    inputs: &[f64],
) {
    for ((row, bias), &delta) in weights
        .chunks_exact_mut(inputs.len())
        .zip(biases.iter_mut())
        .zip(deltas)
    {
        for (slot, &x) in row.iter_mut().zip(inputs) {
            *slot += delta * x;
        }
        *bias += delta;
    }
}

/// The error reaching input `index` of a layer: `sum_j W[j][index] delta[j]` for row-major
/// weights with `width` inputs per row.
fn back_propagated(weights: &[f64], index: usize, width: usize, deltas: &[f64]) -> f64 {
    weights
        .iter()
        .skip(index)
        .step_by(width)
        .zip(deltas)
        .fold(0.0, |sum, (weight, delta)| sum + weight * delta)
}
