//! The combined RBF-BP neural network of the paper's section III (equations
//! (27)-(33), Part A of Fig. 5; DESIGN.md section 6): input scaling, a
//! Gaussian RBF layer whose centres come from k-means and whose widths come
//! from the centre spacing, a sigmoid hidden layer, a sigmoid output layer and
//! the output scaling back to physical units; trained offline by
//! back-propagation through every layer, and stored as versioned JSON tied to
//! the arm description it was trained for. Plain Rust, no FMI.
//!
//! - [`samples`]: training and test pairs in physical units.
//! - [`scaling`]: min-max scaling of inputs to `[-1, 1]` and targets to `[0.1, 0.9]`.
//! - [`kmeans`]: deterministic k-means++ / Lloyd and widths from centre spacing.
//! - [`network`]: the forward pass (27)-(30), allocation-free through a
//!   [`Workspace`], and the exact gradient of the SSE (31).
//! - [`mod@train`]: Steps 1-8 with momentum (32)-(33), with a progress callback (the
//!   trainer, `tools/train`, draws its bars from it).
//! - [`weights`]: the JSON file, refused on any inconsistency.
//! - [`prng`], [`math`]: a seeded xoshiro256** and an fdlibm `exp`, so that
//!   training gives the same bits on every machine.
//!
//! ```
//! use rbf_bp::{train, Architecture, Network, Samples, TrainingConfig, Weights};
//!
//! let mut samples = Samples::new(1, 1)?;
//! for step in 0..21 {
//!     let x = f64::from(step) / 10.0 - 1.0;
//!     samples.push(&[x], &[x * x])?;
//! }
//! let architecture = Architecture { inputs: 1, rbf_units: 6, hidden_units: 4, outputs: 1 };
//! let config = TrainingConfig { max_epochs: 200, ..TrainingConfig::default() };
//! let trained = train(architecture, &samples, &config, |_epoch, _sse| {})?;
//!
//! let mut workspace = trained.network.workspace();
//! let mut output = [0.0];
//! trained.network.forward(&mut workspace, &[0.5], &mut output)?;
//! assert!((output[0] - 0.25).abs() < 0.1);
//!
//! let weights = Weights::from_network(&trained.network, &trained.report, rbf_bp::sha256_hex(b"arm"));
//! assert_eq!(weights.to_network()?, trained.network);
//! # Ok::<(), rbf_bp::Error>(())
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod error;
pub mod kmeans;
pub mod math;
pub mod network;
pub mod prng;
pub mod samples;
pub mod scaling;
pub mod train;
pub mod weights;

pub use error::{Error, Result, WeightsProblem};
pub use network::{Architecture, Evaluation, Network, ParameterGroup, Parameters, Workspace};
pub use prng::Xoshiro256StarStar;
pub use samples::Samples;
pub use scaling::LinearScaling;
pub use train::{train, Trained, TrainingConfig, TrainingReport};
pub use weights::{Weights, FORMAT_VERSION};

use sha2::{Digest, Sha256};

/// Lower-case hexadecimal SHA-256 of `bytes`: the suggested
/// [`Weights::arm_hash`] of an arm description's file contents, so that the
/// trainer and the FMU compute it alike.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|byte| format!("{byte:02x}"))
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn sha256_of_abc_is_the_fips_180_2_example() {
        assert_eq!(
            super::sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
