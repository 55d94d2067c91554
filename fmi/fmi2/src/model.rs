//! What a model provides to become an FMU, in the shape of Pinocchio's Model/Data and the
//! Reference FMUs' ModelData: plain data the layer owns, and functions of it.
//!
//! A model declares
//! - its **Parameters**, **Inputs** and **Outputs**: plain structs the variable table binds
//!   to (through [`Data`]);
//! - its **State**: plain serializable data, the rest of what an FMU state holds (the
//!   integrator's coordinates, a filter's memory, an estimate);
//! - its **Built** part: what the parameters make (an arm model, a filter design, a trained
//!   network), made by the layer at initialisation and again on a restore whose parameters
//!   differ, shared by the FMU states, never serialized;
//! - its **Workspace**: buffers for the step, allocated by the layer once per
//!   initialisation, never cloned or serialized.
//!
//! The layer owns the lifecycle: it keeps a copy of the State and the Outputs for every call
//! that must be all or nothing (a failed step puts them back, so a model never has to undo),
//! it rebuilds the Built part and asks the model to check a restored state against it (a
//! state that does not fit is `fmi2Error`, naming what), and it owns the workspace, so that
//! "a step allocates nothing" is a property of the layer as long as the State's and the
//! Outputs' `clone_from` reuse their allocations (derive `clone_from::CloneFrom` where they
//! hold vectors).
//!
//! Nothing here knows about pointers, the state machine or the logger callback.

use crate::logger::Log;
use crate::variables::Variables;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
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

/// Why a step could not be completed. Either way the layer puts the State and the Outputs
/// back as they were before the step.
#[derive(Debug)]
pub enum StepError {
    /// The step cannot be completed as asked (for example, the integrator cannot meet its
    /// tolerance); the master may retry with a smaller step.
    Discard(String),
    /// The model cannot continue.
    Error(String),
}

/// What an FMU state holds of the model, and what the variable table binds to.
#[derive(Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Data<M: Model> {
    pub parameters: M::Parameters,
    pub inputs: M::Inputs,
    pub outputs: M::Outputs,
    /// `None` until `fmi2ExitInitializationMode`.
    pub state: Option<M::State>,
}

impl<M: Model> Clone for Data<M> {
    fn clone(&self) -> Self {
        Self {
            parameters: self.parameters.clone(),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            state: self.state.clone(),
        }
    }

    fn clone_from(&mut self, source: &Self) {
        self.parameters.clone_from(&source.parameters);
        self.inputs.clone_from(&source.inputs);
        self.outputs.clone_from(&source.outputs);
        self.state.clone_from(&source.state);
    }
}

impl<M: Model> Data<M> {
    /// The data of a new instance: the model's start values, no State yet.
    pub fn at_start(env: &Environment) -> Result<Self, String> {
        let start = M::start(env)?;
        Ok(Self {
            parameters: start.parameters,
            inputs: start.inputs,
            outputs: start.outputs,
            state: None,
        })
    }
}

/// The start values of a new instance.
pub struct Start<M: Model> {
    pub parameters: M::Parameters,
    pub inputs: M::Inputs,
    pub outputs: M::Outputs,
}

/// What [`Model::initialize`] works with.
pub struct Initialize<'a, M: Model> {
    /// The start time given to `fmi2SetupExperiment`.
    pub start_time: f64,
    pub parameters: &'a M::Parameters,
    pub inputs: &'a M::Inputs,
    /// To be written with the outputs at the start.
    pub outputs: &'a mut M::Outputs,
    pub built: &'a M::Built,
    pub workspace: &'a mut M::Workspace,
    pub log: &'a Log<'a>,
}

/// What [`Model::do_step`] works with: the parameters and inputs are read-only, the State
/// and the Outputs are what a step changes.
pub struct Step<'a, M: Model> {
    /// The communication point the step starts from.
    pub time: f64,
    /// The communication step size, s.
    pub step: f64,
    pub parameters: &'a M::Parameters,
    pub inputs: &'a M::Inputs,
    pub state: &'a mut M::State,
    pub outputs: &'a mut M::Outputs,
    pub built: &'a M::Built,
    pub workspace: &'a mut M::Workspace,
    pub log: &'a Log<'a>,
}

/// A model that the `fmi2` layer exports as a Co-Simulation FMU.
pub trait Model: Sized + 'static {
    type Parameters: Clone + PartialEq + Serialize + DeserializeOwned;
    type Inputs: Clone + Serialize + DeserializeOwned;
    type Outputs: Clone + Serialize + DeserializeOwned;
    type State: Clone + Serialize + DeserializeOwned;
    /// Made from the Parameters alone (and the resources), so that equal parameters make an
    /// equal Built part: a tunable parameter is read in the step, never built in.
    type Built: 'static;
    type Workspace;

    fn info() -> ModelInfo;

    /// Declares the variables, binding each to a field of the parameters, inputs or outputs.
    fn declare(variables: &mut Variables<Data<Self>>);

    /// The start values; called by `fmi2Instantiate`, and by the packager to read the start
    /// values it writes into the modelDescription.
    fn start(env: &Environment) -> Result<Start<Self>, String>;

    /// Fills in the parameters whose values follow others unless they were set (the
    /// controller's gains follow the arm): called by `fmi2ExitInitializationMode` before
    /// [`Self::build`], and on a copy for the outputs in initialization mode.
    fn resolve(_parameters: &mut Self::Parameters, _env: &Environment) -> Result<(), String> {
        Ok(())
    }

    /// The outputs in initialization mode, before there is a State, for a model whose
    /// outputs there are not those of [`Self::initialize`]; `None` (the default): they are,
    /// computed from the parameters (resolved on a copy) and the inputs.
    fn initial_outputs(
        _parameters: &Self::Parameters,
        _inputs: &Self::Inputs,
        _outputs: &mut Self::Outputs,
        _env: &Environment,
    ) -> Option<Result<(), String>> {
        None
    }

    /// The Built part of `parameters` (already resolved), or why they make none, naming the
    /// parameter.
    fn build(parameters: &Self::Parameters, env: &Environment) -> Result<Self::Built, String>;

    /// The step's buffers for `built`.
    fn workspace(built: &Self::Built) -> Self::Workspace;

    /// The State at the start and the outputs there (written into `init.outputs`); called by
    /// `fmi2ExitInitializationMode`, and in initialization mode for the outputs alone.
    fn initialize(init: Initialize<'_, Self>) -> Result<Self::State, String>;

    /// Advances from `step.time` to `step.time + step.step`.
    fn do_step(step: Step<'_, Self>) -> Result<(), StepError>;

    /// Fields of the data (paths as [`crate::restore::check_finite`] names them) whose value
    /// may be +inf, such as a bound that means "none"; every other number of a restored
    /// state must be finite.
    const MAY_BE_INFINITE: &'static [&'static str] = &[];

    /// The first check of data read from serialized bytes, after the layer's own: the
    /// lengths that the variable table's getters index into (a vector of per-channel
    /// settings), so that reading the parameters to check their ranges cannot fail.
    fn check_shape(_data: &Data<Self>) -> Result<(), String> {
        Ok(())
    }

    /// The last check of a restored state: the layer has checked its own fields, that every
    /// number is finite (but those in [`Self::MAY_BE_INFINITE`]), that every parameter and
    /// input is in its range, and has built `built` from the restored parameters. The model
    /// checks that `state` is one of that model (lengths, ranges, invariants), naming the
    /// field that does not fit.
    fn check_restored(
        _data: &Data<Self>,
        _state: &Self::State,
        _built: &Self::Built,
    ) -> Result<(), String> {
        Ok(())
    }
}
