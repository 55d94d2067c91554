//! The versioned JSON file of a trained network.
//!
//! A weights file belongs to one arm description: the caller stores the hash
//! of that description in [`Weights::arm_hash`] (see [`crate::sha256_hex`])
//! and [`Weights::load`] refuses a file trained for another. Matrices are
//! written as arrays of rows so that a file can be read and checked by eye.
//! Numbers are written by serde_json's shortest round-trip formatting and read
//! back with its exact parser, so a loaded network is bit-identical to the
//! saved one.

use std::fs;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{Error, Result, WeightsProblem};
use crate::network::{Architecture, Network, Parameters};
use crate::scaling::LinearScaling;
use crate::train::TrainingReport;

/// The `format_version` this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// Everything needed to rebuild a [`Network`], plus where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Layout version of this file ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Hash of the arm description the network was trained for, set by the caller.
    pub arm_hash: String,
    /// Optional names of the inputs (empty, or one per input).
    #[serde(default)]
    pub input_names: Vec<String>,
    /// Optional names of the outputs (empty, or one per output).
    #[serde(default)]
    pub output_names: Vec<String>,
    /// The seed training used.
    pub training_seed: u64,
    /// Epochs training ran.
    pub training_epochs: usize,
    /// `E` (31) of the network on its training set.
    pub final_sse: f64,
    /// Layer sizes.
    pub dimensions: Architecture,
    /// Physical inputs to `[-1, 1]`.
    pub input_scaling: LinearScaling,
    /// Physical targets to the sigmoid range and back (30).
    pub output_scaling: LinearScaling,
    /// Kernel centres, `rbf_units` rows of `inputs` values, in scaled input units.
    pub centres: Vec<Vec<f64>>,
    /// Kernel widths σ_j, in scaled input units.
    pub widths: Vec<f64>,
    /// `hidden_units` rows of `rbf_units` weights.
    pub hidden_weights: Vec<Vec<f64>>,
    /// `hidden_units` biases.
    pub hidden_biases: Vec<f64>,
    /// `outputs` rows of `hidden_units` weights.
    pub output_weights: Vec<Vec<f64>>,
    /// `outputs` biases.
    pub output_biases: Vec<f64>,
    /// What the network was trained on, in the caller's own schema (for example the task
    /// family a controller may use it for); not interpreted here, absent if the caller
    /// stored none. Optional, so files without it keep `format_version` 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metadata: Option<Value>,
}

/// Splits a row-major buffer into rows.
fn to_rows(values: &[f64], row_length: usize) -> Vec<Vec<f64>> {
    values
        .chunks_exact(row_length)
        .map(<[f64]>::to_vec)
        .collect()
}

/// Checks that `rows` has `row_count` rows of `row_length` values.
fn check_matrix(
    name: &str,
    rows: &[Vec<f64>],
    row_count: usize,
    row_length: usize,
) -> std::result::Result<(), WeightsProblem> {
    if rows.len() != row_count {
        return Err(WeightsProblem::Inconsistent(format!(
            "{name} has {} rows, expected {row_count}",
            rows.len()
        )));
    }
    if let Some((index, row)) = rows
        .iter()
        .enumerate()
        .find(|(_, row)| row.len() != row_length)
    {
        return Err(WeightsProblem::Inconsistent(format!(
            "{name}[{index}] has {} values, expected {row_length}",
            row.len()
        )));
    }
    Ok(())
}

/// Checks that `values` has `length` entries.
fn check_vector(
    name: &str,
    values: &[f64],
    length: usize,
) -> std::result::Result<(), WeightsProblem> {
    if values.len() == length {
        Ok(())
    } else {
        Err(WeightsProblem::Inconsistent(format!(
            "{name} has {} values, expected {length}",
            values.len()
        )))
    }
}

/// The first non-finite entry of `values`, as `name[index]`.
fn first_non_finite(name: &str, values: &[f64]) -> Option<String> {
    values
        .iter()
        .position(|value| !value.is_finite())
        .map(|index| format!("{name}[{index}]"))
}

/// The first `null` below `value` as a JSON path, ignoring the text fields and the
/// caller's `metadata`
/// (serde_json writes NaN and infinities as `null`, so in a number field it
/// means a non-finite value was saved).
fn first_null(value: &Value, path: &mut String) -> bool {
    match value {
        Value::Null => true,
        Value::Array(items) => {
            for (index, item) in items.iter().enumerate() {
                let length = path.len();
                path.push_str(&format!("[{index}]"));
                if first_null(item, path) {
                    return true;
                }
                path.truncate(length);
            }
            false
        }
        Value::Object(fields) => {
            for (key, item) in fields {
                if path.is_empty()
                    && matches!(
                        key.as_str(),
                        "arm_hash" | "input_names" | "output_names" | "metadata"
                    )
                {
                    continue;
                }
                let length = path.len();
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(key);
                if first_null(item, path) {
                    return true;
                }
                path.truncate(length);
            }
            false
        }
        Value::Bool(_) | Value::Number(_) | Value::String(_) => false,
    }
}

impl Weights {
    /// The weights of `network` as trained in `report`, for the arm
    /// description whose hash is `arm_hash`.
    pub fn from_network(
        network: &Network,
        report: &TrainingReport,
        arm_hash: impl Into<String>,
    ) -> Self {
        let dimensions = network.architecture();
        let parameters = network.parameters();
        Self {
            format_version: FORMAT_VERSION,
            arm_hash: arm_hash.into(),
            input_names: Vec::new(),
            output_names: Vec::new(),
            training_seed: report.seed,
            training_epochs: report.epochs,
            final_sse: report.final_sse,
            dimensions,
            input_scaling: network.input_scaling().clone(),
            output_scaling: network.output_scaling().clone(),
            centres: to_rows(&parameters.centres, dimensions.inputs),
            widths: parameters.widths.clone(),
            hidden_weights: to_rows(&parameters.hidden_weights, dimensions.rbf_units),
            hidden_biases: parameters.hidden_biases.clone(),
            output_weights: to_rows(&parameters.output_weights, dimensions.hidden_units),
            output_biases: parameters.output_biases.clone(),
            metadata: None,
        }
    }

    /// Checks the version, finiteness, dimensions and domains.
    pub fn validate(&self) -> std::result::Result<(), WeightsProblem> {
        if self.format_version != FORMAT_VERSION {
            return Err(WeightsProblem::UnsupportedVersion {
                found: Some(u64::from(self.format_version)),
                supported: FORMAT_VERSION,
            });
        }
        let vectors: [(&str, &[f64]); 7] = [
            (
                "input_scaling.physical_min",
                &self.input_scaling.physical_min,
            ),
            (
                "input_scaling.physical_max",
                &self.input_scaling.physical_max,
            ),
            (
                "output_scaling.physical_min",
                &self.output_scaling.physical_min,
            ),
            (
                "output_scaling.physical_max",
                &self.output_scaling.physical_max,
            ),
            ("widths", &self.widths),
            ("hidden_biases", &self.hidden_biases),
            ("output_biases", &self.output_biases),
        ];
        let scalars = [
            ("final_sse", self.final_sse),
            ("input_scaling.scaled_min", self.input_scaling.scaled_min),
            ("input_scaling.scaled_max", self.input_scaling.scaled_max),
            ("output_scaling.scaled_min", self.output_scaling.scaled_min),
            ("output_scaling.scaled_max", self.output_scaling.scaled_max),
        ];
        if let Some((name, _)) = scalars.iter().find(|(_, value)| !value.is_finite()) {
            return Err(WeightsProblem::NonFinite {
                field: (*name).to_owned(),
            });
        }
        if let Some(field) = vectors
            .iter()
            .find_map(|(name, values)| first_non_finite(name, values))
        {
            return Err(WeightsProblem::NonFinite { field });
        }
        for (name, rows) in [
            ("centres", &self.centres),
            ("hidden_weights", &self.hidden_weights),
            ("output_weights", &self.output_weights),
        ] {
            if let Some(field) = rows
                .iter()
                .enumerate()
                .find_map(|(index, row)| first_non_finite(&format!("{name}[{index}]"), row))
            {
                return Err(WeightsProblem::NonFinite { field });
            }
        }

        let Architecture {
            inputs,
            rbf_units,
            hidden_units,
            outputs,
        } = self.dimensions;
        self.dimensions
            .validate()
            .map_err(|error| WeightsProblem::Inconsistent(format!("dimensions: {error}")))?;
        self.input_scaling
            .check("input_scaling", inputs)
            .map_err(WeightsProblem::Inconsistent)?;
        self.output_scaling
            .check("output_scaling", outputs)
            .map_err(WeightsProblem::Inconsistent)?;
        check_matrix("centres", &self.centres, rbf_units, inputs)?;
        check_vector("widths", &self.widths, rbf_units)?;
        check_matrix(
            "hidden_weights",
            &self.hidden_weights,
            hidden_units,
            rbf_units,
        )?;
        check_vector("hidden_biases", &self.hidden_biases, hidden_units)?;
        check_matrix(
            "output_weights",
            &self.output_weights,
            outputs,
            hidden_units,
        )?;
        check_vector("output_biases", &self.output_biases, outputs)?;
        if let Some((index, width)) = self
            .widths
            .iter()
            .enumerate()
            .find(|(_, width)| **width <= 0.0)
        {
            return Err(WeightsProblem::Inconsistent(format!(
                "widths[{index}] = {width} is not positive"
            )));
        }
        for (name, names, expected) in [
            ("input_names", &self.input_names, inputs),
            ("output_names", &self.output_names, outputs),
        ] {
            if !names.is_empty() && names.len() != expected {
                return Err(WeightsProblem::Inconsistent(format!(
                    "{name} has {} entries, expected 0 or {expected}",
                    names.len()
                )));
            }
        }
        Ok(())
    }

    /// The network these weights describe (after [`Self::validate`]).
    pub fn to_network(&self) -> Result<Network> {
        self.validate().map_err(Error::InvalidWeights)?;
        let parameters = Parameters {
            centres: self.centres.concat(),
            widths: self.widths.clone(),
            hidden_weights: self.hidden_weights.concat(),
            hidden_biases: self.hidden_biases.clone(),
            output_weights: self.output_weights.concat(),
            output_biases: self.output_biases.clone(),
        };
        Ok(Network::from_parts(
            self.dimensions,
            self.input_scaling.clone(),
            self.output_scaling.clone(),
            parameters,
        ))
    }

    /// Writes the weights as pretty JSON to `path`, through a temporary file
    /// and a rename so that a reader never sees half a file. Refuses weights
    /// that [`Self::validate`] refuses (JSON would turn NaN into `null`).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let file_error = |problem| Error::WeightsFile {
            path: path.to_path_buf(),
            problem,
        };
        self.validate().map_err(file_error)?;
        let text = serde_json::to_string_pretty(self)
            .map_err(|error| file_error(WeightsProblem::MalformedJson(error.to_string())))?;
        let mut temporary_name = path.as_os_str().to_owned();
        temporary_name.push(".tmp");
        let temporary_path = Path::new(&temporary_name);
        fs::write(temporary_path, text + "\n")
            .map_err(|error| file_error(WeightsProblem::Io(error)))?;
        fs::rename(temporary_path, path).map_err(|error| {
            // Best effort: the rename failed, so the temporary file is litter.
            let _ = fs::remove_file(temporary_path);
            file_error(WeightsProblem::Io(error))
        })
    }

    /// Reads weights from `path` and refuses a missing or unreadable file, one that is not
    /// a regular file or is too large (`regular_file`),
    /// malformed JSON, another `format_version`, non-finite numbers,
    /// inconsistent dimensions, and an `arm_hash` other than
    /// `expected_arm_hash`; every error names the file and the problem.
    pub fn load(path: impl AsRef<Path>, expected_arm_hash: &str) -> Result<Self> {
        let path = path.as_ref();
        let file_error = |problem| Error::WeightsFile {
            path: path.to_path_buf(),
            problem,
        };
        let text = regular_file::read_to_string(path)
            .map_err(|error| file_error(WeightsProblem::Io(error)))?;

        // A generic parse first, so that the version is checked before the
        // schema (a future layout should be reported as a version mismatch,
        // not as a missing field) and a `null` can be named by its path.
        let value: Value = serde_json::from_str(&text).map_err(|error| {
            let message = error.to_string();
            if message.starts_with("number out of range") {
                file_error(WeightsProblem::NonFinite {
                    field: format!("line {}, column {}", error.line(), error.column()),
                })
            } else {
                file_error(WeightsProblem::MalformedJson(message))
            }
        })?;
        let version = value.get("format_version").and_then(Value::as_u64);
        if version != Some(u64::from(FORMAT_VERSION)) {
            return Err(file_error(WeightsProblem::UnsupportedVersion {
                found: version,
                supported: FORMAT_VERSION,
            }));
        }
        let mut null_path = String::new();
        if first_null(&value, &mut null_path) {
            return Err(file_error(WeightsProblem::NonFinite { field: null_path }));
        }

        let weights: Self = serde_json::from_str(&text)
            .map_err(|error| file_error(WeightsProblem::MalformedJson(error.to_string())))?;
        weights.validate().map_err(file_error)?;
        if weights.arm_hash != expected_arm_hash {
            return Err(file_error(WeightsProblem::ArmHashMismatch {
                found: weights.arm_hash,
                expected: expected_arm_hash.to_owned(),
            }));
        }
        Ok(weights)
    }
}

impl Network {
    /// [`Weights::load`] followed by [`Weights::to_network`].
    pub fn load(path: impl AsRef<Path>, expected_arm_hash: &str) -> Result<Self> {
        let path = path.as_ref();
        Weights::load(path, expected_arm_hash)?
            .to_network()
            .map_err(|error| match error {
                Error::InvalidWeights(problem) => Error::WeightsFile {
                    path: path.to_path_buf(),
                    problem,
                },
                other => other,
            })
    }
}
