//! Per-component min-max scaling between physical units and the network's
//! internal range.
//!
//! Inputs are mapped from the training data's `[min, max]` to `[-1, 1]`: the
//! k-means distances and the Gaussian widths of (27) then weigh every input
//! alike whatever its unit, and the range is bounded, unlike z-scores, so a
//! width has the same meaning along every axis. Targets are mapped to
//! `[0.1, 0.9]`, inside the sigmoid's open range `(0, 1)` of the output layer
//! (29), so the extremes of the training data do not need saturated units and
//! the network can still represent values 12.5 % of the range beyond them.
//! The inverse map is the output scaling (30) back to physical units.
//!
//! A component that is constant in the training data has no range; it maps to
//! the middle of the scaled range, and back to its constant value.

use serde::{Deserialize, Serialize};

/// Scaled range of every network input.
pub const INPUT_SCALED_RANGE: (f64, f64) = (-1.0, 1.0);
/// Scaled range of every network output, inside the sigmoid's `(0, 1)`.
pub const OUTPUT_SCALED_RANGE: (f64, f64) = (0.1, 0.9);

/// An affine map per component from `[physical_min[i], physical_max[i]]` onto
/// `[scaled_min, scaled_max]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearScaling {
    /// Smallest value of each component in the training data (physical units).
    pub physical_min: Vec<f64>,
    /// Largest value of each component in the training data (physical units).
    pub physical_max: Vec<f64>,
    /// Image of `physical_min`.
    pub scaled_min: f64,
    /// Image of `physical_max`.
    pub scaled_max: f64,
}

impl LinearScaling {
    /// Fits the map to the component-wise range of `rows` (row-major,
    /// `dim` values per row). Callers guarantee `dim >= 1`, at least one row,
    /// and finite values.
    pub(crate) fn fit(rows: &[f64], dim: usize, scaled_range: (f64, f64)) -> Self {
        let mut physical_min = vec![f64::INFINITY; dim];
        let mut physical_max = vec![f64::NEG_INFINITY; dim];
        for row in rows.chunks_exact(dim) {
            for ((low, high), &value) in physical_min.iter_mut().zip(&mut physical_max).zip(row) {
                *low = low.min(value);
                *high = high.max(value);
            }
        }
        Self {
            physical_min,
            physical_max,
            scaled_min: scaled_range.0,
            scaled_max: scaled_range.1,
        }
    }

    /// Number of components.
    pub fn dim(&self) -> usize {
        self.physical_min.len()
    }

    /// Physical value of component `index` to the scaled range. `index` must be
    /// below [`Self::dim`] (checked by the callers once per vector).
    pub(crate) fn to_scaled(&self, index: usize, physical: f64) -> f64 {
        let physical_span = self.physical_max[index] - self.physical_min[index];
        if physical_span > 0.0 {
            self.scaled_min
                + (physical - self.physical_min[index]) * (self.scaled_max - self.scaled_min)
                    / physical_span
        } else {
            0.5 * (self.scaled_min + self.scaled_max)
        }
    }

    /// Scaled value of component `index` back to physical units (30).
    pub(crate) fn to_physical(&self, index: usize, scaled: f64) -> f64 {
        let physical_span = self.physical_max[index] - self.physical_min[index];
        if physical_span > 0.0 {
            self.physical_min[index]
                + (scaled - self.scaled_min) * physical_span / (self.scaled_max - self.scaled_min)
        } else {
            self.physical_min[index]
        }
    }

    /// Reasons the map is unusable, for validation of loaded weights.
    pub(crate) fn check(&self, name: &str, expected_dim: usize) -> Result<(), String> {
        if self.physical_min.len() != expected_dim || self.physical_max.len() != expected_dim {
            return Err(format!(
                "{name}.physical_min has {} and {name}.physical_max has {} entries, expected {expected_dim}",
                self.physical_min.len(),
                self.physical_max.len()
            ));
        }
        // NaN has been refused before this check, so `<=` is the complement of `>`.
        if self.scaled_max <= self.scaled_min {
            return Err(format!(
                "{name}: scaled_max ({}) must exceed scaled_min ({})",
                self.scaled_max, self.scaled_min
            ));
        }
        for (index, (low, high)) in self.physical_min.iter().zip(&self.physical_max).enumerate() {
            if high < low {
                return Err(format!(
                    "{name}: physical_max[{index}] ({high}) is below physical_min[{index}] ({low})"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_the_training_range_onto_the_scaled_range_and_back() {
        let rows = [2.0, -1.0, 5.0, 4.0, -3.0, 5.0];
        let scaling = LinearScaling::fit(&rows, 3, (-1.0, 1.0));
        assert_eq!(scaling.physical_min, vec![2.0, -3.0, 5.0]);
        assert_eq!(scaling.physical_max, vec![4.0, -1.0, 5.0]);
        assert_eq!(scaling.to_scaled(0, 2.0), -1.0);
        assert_eq!(scaling.to_scaled(0, 4.0), 1.0);
        assert_eq!(scaling.to_scaled(0, 3.0), 0.0);
        assert_eq!(scaling.to_scaled(1, -3.0), -1.0);
        // The constant component maps to the middle and back to its value.
        assert_eq!(scaling.to_scaled(2, 5.0), 0.0);
        assert_eq!(scaling.to_physical(2, 0.7), 5.0);
        assert!((scaling.to_physical(1, scaling.to_scaled(1, -1.7)) + 1.7).abs() < 1e-15);
    }
}
