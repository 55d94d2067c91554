//! The crate's error type: every message names the parameter, the data or the
//! file at fault.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong in this crate.
#[derive(Debug)]
pub enum Error {
    /// A configuration value or a dimension is unusable.
    InvalidParameter {
        /// The parameter's name as it appears in the API.
        parameter: &'static str,
        /// Why it was refused.
        reason: String,
    },
    /// The training or evaluation samples are unusable.
    InvalidSamples(String),
    /// A slice passed to inference has the wrong length. Carries no heap data,
    /// so reporting it from [`crate::Network::forward`] does not allocate.
    LengthMismatch {
        /// Which argument.
        argument: &'static str,
        /// The length the network needs.
        expected: usize,
        /// The length that was passed.
        actual: usize,
    },
    /// The [`crate::Workspace`] passed to inference belongs to a network of
    /// other dimensions (no heap data, like [`Self::LengthMismatch`]).
    WorkspaceMismatch,
    /// Gradient descent produced a non-finite SSE.
    Diverged {
        /// The epoch (iteration of Step 8) at which it happened.
        epoch: usize,
        /// The non-finite SSE.
        sse: f64,
    },
    /// A set of weights held in memory is inconsistent.
    InvalidWeights(WeightsProblem),
    /// A weights file could not be written, read, or was refused.
    WeightsFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: WeightsProblem,
    },
}

/// Why a set of weights (in memory or in a file) was refused.
#[derive(Debug)]
pub enum WeightsProblem {
    /// The file could not be read or written.
    Io(std::io::Error),
    /// The file is not JSON, or not JSON of the weights schema.
    MalformedJson(String),
    /// The file's `format_version` is not the one this build reads.
    UnsupportedVersion {
        /// The version in the file (`None` if the field is missing or not an integer).
        found: Option<u64>,
        /// The version this build reads and writes.
        supported: u32,
    },
    /// The array lengths do not match the declared dimensions, or a value is
    /// out of its domain (a width that is not positive, an empty range, ...).
    Inconsistent(String),
    /// A number is NaN or infinite (JSON writes those as `null`).
    NonFinite {
        /// Where, as a JSON path such as `output_weights[2][5]`.
        field: String,
    },
    /// The network was trained for another arm description.
    ArmHashMismatch {
        /// The hash in the file.
        found: String,
        /// The hash of the arm description the caller is using.
        expected: String,
    },
}

impl fmt::Display for WeightsProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(source) => write!(f, "cannot be accessed: {source}"),
            Self::MalformedJson(detail) => write!(f, "malformed JSON: {detail}"),
            Self::UnsupportedVersion { found, supported } => match found {
                Some(found) => write!(
                    f,
                    "format_version {found} is not supported (this build reads version {supported})"
                ),
                None => write!(
                    f,
                    "format_version is missing or not an integer (this build reads version {supported})"
                ),
            },
            Self::Inconsistent(detail) => write!(f, "inconsistent weights: {detail}"),
            Self::NonFinite { field } => write!(
                f,
                "non-finite number at {field} (NaN or infinity, written by JSON as null or out of range)"
            ),
            Self::ArmHashMismatch { found, expected } => write!(
                f,
                "the network was trained for arm description {found}, but the arm description in use hashes to {expected}; retrain the network for this arm"
            ),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParameter { parameter, reason } => {
                write!(f, "invalid parameter `{parameter}`: {reason}")
            }
            Self::InvalidSamples(detail) => write!(f, "invalid samples: {detail}"),
            Self::LengthMismatch {
                argument,
                expected,
                actual,
            } => write!(
                f,
                "`{argument}` has length {actual}, the network needs {expected}"
            ),
            Self::WorkspaceMismatch => write!(
                f,
                "the workspace was created for a network of other dimensions; use Network::workspace"
            ),
            Self::Diverged { epoch, sse } => write!(
                f,
                "training diverged at epoch {epoch} (SSE = {sse}); lower `learning_rate` or `momentum`"
            ),
            Self::InvalidWeights(problem) => write!(f, "invalid weights: {problem}"),
            Self::WeightsFile { path, problem } => {
                write!(f, "weights file {}: {problem}", path.display())
            }
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::WeightsFile {
                problem: WeightsProblem::Io(source),
                ..
            } => Some(source),
            _ => None,
        }
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, Error>;

/// Builds an [`Error::InvalidParameter`].
pub(crate) fn invalid_parameter(parameter: &'static str, reason: impl Into<String>) -> Error {
    Error::InvalidParameter {
        parameter,
        reason: reason.into(),
    }
}
