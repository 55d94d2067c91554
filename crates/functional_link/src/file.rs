//! The versioned JSON file of a model.

use crate::{Basis, Model};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

/// The file's `format` field.
pub const FORMAT: &str = "functional_link";
/// Version 2 stores the coefficients as bytes (version 1 as decimal numbers, twice the size).
pub const FORMAT_VERSION: u32 = 2;

/// A model as stored: the basis, the coefficients (one row per output), what it is for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    pub format: String,
    pub format_version: u32,
    /// Content hash of the arm description the model was fitted for.
    pub arm_hash: String,
    pub input_names: Vec<String>,
    pub output_names: Vec<String>,
    pub basis: Basis,
    /// outputs rows of feature-count values; in the file, each row is the base64 text of its
    /// values' little-endian IEEE 754 bytes (exact, and half the size of the shortest
    /// decimals that read back to the same values).
    #[serde(rename = "coefficients_f64le_base64", with = "rows_as_bytes")]
    pub coefficients: Vec<Vec<f64>>,
    /// Samples the coefficients were fitted to.
    pub samples: usize,
    /// The fit's ridge (relative).
    pub ridge: f64,
    /// The fitter's own record (for instance the domain of the samples).
    pub metadata: Value,
}

impl ModelFile {
    /// The file of `model`.
    pub fn of(
        model: &Model,
        arm_hash: String,
        names: (Vec<String>, Vec<String>),
        samples: usize,
        ridge: f64,
        metadata: Value,
    ) -> Self {
        Self {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            arm_hash,
            input_names: names.0,
            output_names: names.1,
            basis: model.basis().clone(),
            coefficients: model.coefficient_rows().map(<[f64]>::to_vec).collect(),
            samples,
            ridge,
            metadata,
        }
    }

    /// Reads `path` and checks it: a regular file, JSON of this format and version, for the
    /// arm description whose content hash is `arm_hash`, names and coefficients that fit the
    /// basis. Every refusal starts with the file's path and says what is wrong.
    pub fn load(path: &Path, arm_hash: &str) -> Result<(Self, Model), String> {
        let file = path.display();
        let text = regular_file::read_to_string(path)
            .map_err(|e| format!("{file}: cannot be accessed: {e}"))?;
        // The format and version first, so that another layout is reported as such and
        // not as a missing field.
        let value: Value =
            serde_json::from_str(&text).map_err(|e| format!("{file}: not JSON: {e}"))?;
        let format = value.get("format").and_then(Value::as_str);
        let version = value.get("format_version").and_then(Value::as_u64);
        if format != Some(FORMAT) || version != Some(FORMAT_VERSION as u64) {
            return Err(format!(
                "{file}: format {format:?} version {version:?}, this build reads {FORMAT:?} version {FORMAT_VERSION}"
            ));
        }
        let stored: Self = serde_json::from_value(value).map_err(|e| format!("{file}: {e}"))?;
        if stored.arm_hash != arm_hash {
            return Err(format!(
                "{file} was fitted for another arm description (hash {}, this one {arm_hash}); fit it again for this description",
                stored.arm_hash
            ));
        }
        let model = stored.model().map_err(|e| format!("{file}: {e}"))?;
        if stored.input_names.len() != model.inputs()
            || stored.output_names.len() != model.outputs()
        {
            return Err(format!(
                "{file}: {} input and {} output names for a model of {} inputs and {} outputs",
                stored.input_names.len(),
                stored.output_names.len(),
                model.inputs(),
                model.outputs()
            ));
        }
        Ok((stored, model))
    }

    /// The model the file holds.
    pub fn model(&self) -> Result<Model, String> {
        let features = self
            .basis
            .feature_count()
            .map_err(|e| format!("basis: {e}"))?;
        if let Some((m, row)) = self
            .coefficients
            .iter()
            .enumerate()
            .find(|(_, r)| r.len() != features)
        {
            return Err(format!(
                "coefficients[{m}] has {} values, the basis {features}",
                row.len()
            ));
        }
        let outputs = self.coefficients.len();
        let coefficients = DMatrix::from_fn(outputs, features, |m, f| self.coefficients[m][f]);
        Model::new(self.basis.clone(), coefficients)
    }

    /// Writes the file (pretty JSON is ten times the size: one line).
    pub fn save(&self, path: &Path) -> Result<(), String> {
        let text = serde_json::to_string(self).map_err(|e| e.to_string())?;
        std::fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// The coefficient rows as base64 of little-endian f64 bytes.
mod rows_as_bytes {
    use base64::engine::general_purpose::STANDARD;
    use base64::Engine;
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    const VALUE_BYTES: usize = std::mem::size_of::<f64>();

    pub fn serialize<S: Serializer>(rows: &[Vec<f64>], serializer: S) -> Result<S::Ok, S::Error> {
        rows.iter()
            .map(|row| {
                let bytes: Vec<u8> = row.iter().flat_map(|v| v.to_le_bytes()).collect();
                STANDARD.encode(bytes)
            })
            .collect::<Vec<_>>()
            .serialize(serializer)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<Vec<Vec<f64>>, D::Error> {
        let texts = Vec::<String>::deserialize(deserializer)?;
        texts
            .iter()
            .enumerate()
            .map(|(m, text)| {
                let bytes = STANDARD
                    .decode(text)
                    .map_err(|e| D::Error::custom(format!("coefficients[{m}]: not base64: {e}")))?;
                if bytes.len() % VALUE_BYTES != 0 {
                    return Err(D::Error::custom(format!(
                        "coefficients[{m}]: {} bytes, not a whole number of {VALUE_BYTES}-byte values",
                        bytes.len()
                    )));
                }
                Ok(bytes
                    .chunks_exact(VALUE_BYTES)
                    .map(|b| f64::from_le_bytes(b.try_into().expect("chunks of VALUE_BYTES")))
                    .collect())
            })
            .collect()
    }
}
