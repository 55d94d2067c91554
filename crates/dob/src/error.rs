//! The errors of the crate: a design that cannot be made, and a state that its design
//! cannot run.

use std::fmt;

/// Why a design (or a runtime realisation of a design) could not be built.
///
/// Every message names the parameter (or design stage) that caused it, so that
/// an FMU wrapper can pass it on to the user unchanged.
#[derive(Debug, Clone, PartialEq)]
pub enum DesignError {
    /// A parameter is outside its valid range.
    InvalidParameter {
        /// The parameter's name as it appears in this crate's API.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The parameters are individually valid but a numerical step failed
    /// (an eigenvalue iteration did not converge, a matrix is singular, ...).
    Numerical {
        /// The design stage that failed.
        stage: &'static str,
        /// What went wrong.
        reason: String,
    },
}

impl DesignError {
    pub(crate) fn invalid(name: &'static str, reason: impl Into<String>) -> Self {
        Self::InvalidParameter {
            name,
            reason: reason.into(),
        }
    }

    pub(crate) fn numerical(stage: &'static str, reason: impl Into<String>) -> Self {
        Self::Numerical {
            stage,
            reason: reason.into(),
        }
    }

    /// The offending parameter, if the error is about one parameter.
    pub fn parameter(&self) -> Option<&'static str> {
        match self {
            Self::InvalidParameter { name, .. } => Some(name),
            Self::Numerical { .. } => None,
        }
    }
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParameter { name, reason } => {
                write!(f, "invalid parameter `{name}`: {reason}")
            }
            Self::Numerical { stage, reason } => write!(f, "{stage}: {reason}"),
        }
    }
}

impl std::error::Error for DesignError {}

/// Why a state given from outside (a restored FMU state) cannot be run by its design: a
/// memory of another length than the design's filters need, which would make a step panic
/// or compute with the wrong values. Whether its numbers are finite is the caller's to check.
#[derive(Debug, Clone, PartialEq)]
pub struct StateMismatch {
    /// The field that does not fit, as a path of field names and indices from the state
    /// checked (`servo.observer.delay_line`).
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl StateMismatch {
    pub(crate) fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The same mismatch, its field seen from the state that holds the one checked as its
    /// field `parent`.
    pub fn within(self, parent: &str) -> Self {
        Self {
            field: format!("{parent}.{}", self.field),
            reason: self.reason,
        }
    }
}

impl fmt::Display for StateMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "field '{}': {}", self.field, self.reason)
    }
}

impl std::error::Error for StateMismatch {}

/// `value` must be a finite number.
pub(crate) fn require_finite(name: &'static str, value: f64) -> Result<f64, DesignError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(DesignError::invalid(
            name,
            format!("must be a finite number, got {value}"),
        ))
    }
}

/// `value` must be finite and strictly positive.
pub(crate) fn require_positive(name: &'static str, value: f64) -> Result<f64, DesignError> {
    require_finite(name, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(DesignError::invalid(
            name,
            format!("must be > 0, got {value}"),
        ))
    }
}

/// Every entry of `values` must be finite.
pub(crate) fn require_all_finite(name: &'static str, values: &[f64]) -> Result<(), DesignError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(DesignError::invalid(
            name,
            format!(
                "coefficient {index} must be a finite number, got {}",
                values[index]
            ),
        )),
    }
}
