//! What a model provides to become an FMU. Nothing here knows about pointers, the state
//! machine or the logger callback: the layer handles those.

use crate::logger::Log;
use crate::restore::Phase;
use crate::variables::Variables;
use serde::{de::DeserializeOwned, Serialize};
use std::path::PathBuf;

/// Facts about a model that go into its modelDescription.
pub struct ModelInfo {
    /// `modelIdentifier`: the name of the shared library and of the `.fmu`.
    pub model_identifier: &'static str,
    pub description: &'static str,
    pub version: &'static str,
    pub default_experiment: DefaultExperiment,
    /// Model-specific log categories (name, description), in addition to the layer's own.
    pub log_categories: &'static [(&'static str, &'static str)],
}

pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub tolerance: Option<f64>,
}

impl DefaultExperiment {
    /// From t = 0 to `stop_time` at communication step `step_size`, no tolerance suggested.
    pub const fn fixed_step(stop_time: f64, step_size: f64) -> Self {
        Self {
            start_time: 0.0,
            stop_time,
            step_size,
            tolerance: None,
        }
    }
}

/// Where the instance lives.
#[derive(Clone, Debug, Default)]
pub struct Environment {
    pub instance_name: String,
    /// The FMU's `resources/` folder, decoded from `fmi2Instantiate`'s resource location.
    pub resource_dir: Option<PathBuf>,
}

/// Why a step could not be completed.
#[derive(Debug)]
pub enum StepError {
    /// The step cannot be completed as asked (for example, the integrator cannot meet its
    /// tolerance); the model is unchanged and the master may retry with a smaller step.
    Discard(String),
    /// The model cannot continue.
    Error(String),
}

/// A model that the `fmi2` layer exports as a Co-Simulation FMU.
///
/// The model is a plain struct holding its parameters, inputs, state and outputs. Every
/// method that returns an error must leave the model as it was before the call: that is what
/// makes a refused call change nothing.
pub trait Model: Clone + Serialize + DeserializeOwned + 'static {
    fn info() -> ModelInfo;

    /// Declares the variables, binding each to the model's fields.
    fn declare(variables: &mut Variables<Self>);

    /// A new model with its start values; called by `fmi2Instantiate`, and by the packager to
    /// read the start values it writes into the modelDescription.
    fn new(env: &Environment) -> Result<Self, String>;

    /// Called by `fmi2SetupExperiment`.
    fn setup_experiment(
        &mut self,
        _start_time: f64,
        _tolerance: Option<f64>,
    ) -> Result<(), String> {
        Ok(())
    }

    /// Computes the outputs from the parameters and inputs in initialization mode; called
    /// on entering it and before an `fmi2Get*` that follows an `fmi2Set*` there.
    fn calculate_initial_outputs(&mut self, _log: &Log) -> Result<(), String> {
        Ok(())
    }

    /// Called by `fmi2ExitInitializationMode`: validate the parameters together, build
    /// whatever derives from them.
    fn exit_initialization(&mut self, log: &Log) -> Result<(), String>;

    /// Advances from `time` to `time + step`.
    fn do_step(&mut self, time: f64, step: f64, log: &Log) -> Result<(), StepError>;

    /// Fields of the model (paths as [`crate::restore::check_finite`] names them) whose value
    /// may be +inf, such as a bound that means "none"; every other number of a restored
    /// state must be finite.
    const MAY_BE_INFINITE: &'static [&'static str] = &[];

    /// The first check of a state read from serialized bytes, after the layer's own: the
    /// lengths that the variable table's getters index into (a vector of per-channel
    /// settings), so that reading the parameters to check their ranges cannot fail.
    fn check_shape(&self) -> Result<(), String> {
        Ok(())
    }

    /// Called on a state read from serialized bytes, before anything of it is restored: the
    /// layer has checked its own fields, that every number is finite (but those in
    /// [`Self::MAY_BE_INFINITE`]) and that every parameter and input is in its range. The
    /// model checks the rest as data (lengths against the model the parameters build,
    /// ranges, invariants), naming the field that does not fit, and rebuilds what was not
    /// serialized (from the parameters, or taken over from `current`, the instance's model
    /// before the restore, such as its resource folder). `phase` says whether the bytes
    /// claim an initialised model.
    fn after_restore(&mut self, _current: &Self, _phase: Phase) -> Result<(), String> {
        Ok(())
    }
}
