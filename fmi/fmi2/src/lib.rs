//! The FMI 2.0 Co-Simulation C API, written once for every model of this project.
//!
//! A model implements [`Model`] (its plain data, variable table, initialisation and step)
//! and exports the 34 `fmi2*` functions with [`export_fmu!`]. The layer owns everything the
//! standard asks of an FMU around the model: the state machine, argument checks, logging
//! through the host's callback, FMU states and their serialized form, panic containment.
//! There is no process-global mutable state: all of it lives in the instance.
//!
//! The engine ([`Instance`]) is generic over the [`Standard`] it is driven by: the `fmi3`
//! crate runs the same models through it behind the FMI 3.0 API, with its own state table.

pub mod checks;
pub mod choice;
mod describe;
pub mod driver;
pub mod ffi;
mod instance;
mod logger;
mod model;
pub mod restore;
mod snapshot;
mod state;
pub mod types;
mod uri;
mod variables;

pub use choice::{Choice, ChoiceSpec};
pub use describe::{
    default_experiment, dependency_references, describe, guid, log_categories,
    model_description_xml, table,
};
pub use driver::Driver;
pub use instance::{
    check_count, check_value_count, Instance, Outcome, Refusal, MAX_VALUES_PER_CALL,
    ROUNDING_STEP_FRACTION,
};
pub use logger::{
    layer_category_description, Category, Log, LogMessageCallback, Logger, Sink, LAYER_CATEGORIES,
};
pub use model::{
    Data, DefaultExperiment, Environment, Initialize, Model, ModelInfo, Start, Step, StepError,
};
pub use restore::Phase;
pub use state::{set as states, Fmi2, Function, Standard, State, States};
pub use types::Status;
pub use uri::resource_dir;
pub use variables::{
    Access, Binding, Causality, Initial, ScalarValue, Variability, Variable, VariableBuilder,
    Variables,
};

/// Binds a field (or element of an array field) of the model's [`Data`] to a variable:
/// `vars.real("k", get!(parameters.k))` or, for array element `i`,
/// `vars.real(name, get!(outputs.x[i]))`.
#[macro_export]
macro_rules! get {
    ($($path:tt)+) => {
        move |m: &$crate::Data<Self>| m.$($path)+.clone()
    };
}

/// The setter matching [`get!`]: `.parameter(set!(parameters.k))`.
#[macro_export]
macro_rules! set {
    ($($path:tt)+) => {
        move |m: &mut $crate::Data<Self>, v| m.$($path)+ = v
    };
}
