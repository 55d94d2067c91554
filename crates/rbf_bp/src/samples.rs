//! Input/target pairs in physical units, stored row-major in two flat buffers.

use crate::error::{invalid_parameter, Error, Result};

/// A training or test set: `len()` pairs of an input vector (`input_dim`
/// values) and a target vector (`output_dim` values), in physical units.
#[derive(Debug, Clone, PartialEq)]
pub struct Samples {
    input_dim: usize,
    output_dim: usize,
    inputs: Vec<f64>,
    targets: Vec<f64>,
}

impl Samples {
    /// An empty set for vectors of the given sizes (both at least 1).
    pub fn new(input_dim: usize, output_dim: usize) -> Result<Self> {
        if input_dim == 0 {
            return Err(invalid_parameter("input_dim", "must be at least 1"));
        }
        if output_dim == 0 {
            return Err(invalid_parameter("output_dim", "must be at least 1"));
        }
        Ok(Self {
            input_dim,
            output_dim,
            inputs: Vec::new(),
            targets: Vec::new(),
        })
    }

    /// Appends one pair; refuses wrong lengths and non-finite values.
    pub fn push(&mut self, input: &[f64], target: &[f64]) -> Result<()> {
        let index = self.len();
        if input.len() != self.input_dim {
            return Err(Error::InvalidSamples(format!(
                "sample {index}: input has {} values, expected input_dim = {}",
                input.len(),
                self.input_dim
            )));
        }
        if target.len() != self.output_dim {
            return Err(Error::InvalidSamples(format!(
                "sample {index}: target has {} values, expected output_dim = {}",
                target.len(),
                self.output_dim
            )));
        }
        if let Some(position) = input.iter().position(|value| !value.is_finite()) {
            return Err(Error::InvalidSamples(format!(
                "sample {index}: input[{position}] = {} is not finite",
                input[position]
            )));
        }
        if let Some(position) = target.iter().position(|value| !value.is_finite()) {
            return Err(Error::InvalidSamples(format!(
                "sample {index}: target[{position}] = {} is not finite",
                target[position]
            )));
        }
        self.inputs.extend_from_slice(input);
        self.targets.extend_from_slice(target);
        Ok(())
    }

    /// Size of each input vector.
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    /// Size of each target vector.
    pub fn output_dim(&self) -> usize {
        self.output_dim
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.inputs.len() / self.input_dim
    }

    /// Whether there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }

    /// The pair `index`, or `None` past the end.
    pub fn get(&self, index: usize) -> Option<(&[f64], &[f64])> {
        let input_start = index.checked_mul(self.input_dim)?;
        let target_start = index.checked_mul(self.output_dim)?;
        let input = self
            .inputs
            .get(input_start..input_start.checked_add(self.input_dim)?)?;
        let target = self
            .targets
            .get(target_start..target_start.checked_add(self.output_dim)?)?;
        Some((input, target))
    }

    /// The pairs in order.
    pub fn iter(&self) -> impl Iterator<Item = (&[f64], &[f64])> + '_ {
        self.inputs
            .chunks_exact(self.input_dim)
            .zip(self.targets.chunks_exact(self.output_dim))
    }

    /// All inputs, row-major (`len() × input_dim`).
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }

    /// All targets, row-major (`len() × output_dim`).
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }
}
