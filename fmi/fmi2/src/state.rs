//! The Co-Simulation state machines: which function may be called in which state, as one
//! table per standard. The instance engine is written once over the states both standards
//! share; a [`Standard`] says which calls each allows, what they are called in C and what
//! the states are called in its text. This module holds FMI 2.0's (section 4.2.4); the
//! `fmi3` crate holds FMI 3.0's.

use serde::{Deserialize, Serialize};

/// The states an instance can be in. `stepInProgress` and `stepCanceled` are never entered:
/// the FMUs do not run asynchronously (`canRunAsynchronuously = false`). FMI 3.0 names
/// `StepComplete` Step Mode, has no `StepFailed` (a discarded step leaves Step Mode as it
/// was) and no separate error state (an `fmi3Error` leads to Terminated, where the same
/// calls as in FMI 2.0's error state are allowed).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    Terminated,
    Error,
    Fatal,
}

impl State {
    pub const fn bit(self) -> u8 {
        1 << self as u8
    }

    /// The state's name in the FMI 2.0 text.
    pub fn name(self) -> &'static str {
        match self {
            State::Instantiated => "instantiated",
            State::InitializationMode => "initializationMode",
            State::StepComplete => "stepComplete",
            State::StepFailed => "stepFailed",
            State::Terminated => "terminated",
            State::Error => "error",
            State::Fatal => "fatal",
        }
    }
}

/// A set of states as a bit mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct States(u8);

/// What differs between the standards around the same engine.
pub trait Standard: 'static {
    /// The states in which `function` may be called.
    fn allowed_states(function: Function) -> States;
    /// The function's name in this standard's C API.
    fn c_name(function: Function) -> &'static str;
    /// The state's name in this standard's text.
    fn state_name(state: State) -> &'static str;
    /// The state a discarded step leaves: FMI 2.0's stepFailed, FMI 3.0's Step Mode as
    /// before the call.
    const DISCARDED_STEP: State;
    /// Whether an instance of this standard can be in `state` (a restored state is refused
    /// otherwise).
    fn reachable(state: State) -> bool;
    /// Whether a call refused for the state it came in (or a missing capability) still
    /// moves the instance to the error state: FMI 3.0 says every `fmi3Error` does
    /// (section 2.3.1); FMI 2.0's error state is for errors of the model and its arguments.
    const REFUSAL_ENTERS_ERROR: bool;
    /// The function that sets the experiment's start and stop time.
    const EXPERIMENT: Function;
    /// What the standard calls the string that identifies an FMU's interface.
    const TOKEN: &'static str;
}

/// FMI 2.0.
pub struct Fmi2;

impl Standard for Fmi2 {
    fn allowed_states(function: Function) -> States {
        function.allowed_states()
    }

    fn c_name(function: Function) -> &'static str {
        function.c_name()
    }

    fn state_name(state: State) -> &'static str {
        state.name()
    }

    const DISCARDED_STEP: State = State::StepFailed;
    const REFUSAL_ENTERS_ERROR: bool = false;
    const EXPERIMENT: Function = Function::SetupExperiment;
    const TOKEN: &'static str = "GUID";

    fn reachable(_: State) -> bool {
        true
    }
}

impl States {
    pub const fn contains(self, s: State) -> bool {
        self.0 & s.bit() != 0
    }
}

/// The set of `states`, for tables.
pub const fn set(states: &[State]) -> States {
    let mut bits = 0;
    let mut i = 0;
    while i < states.len() {
        bits |= states[i].bit();
        i += 1;
    }
    States(bits)
}

use State::{
    Error as Err_, Fatal as Fat, InitializationMode as Ini, Instantiated as Ins,
    StepComplete as Cmp, StepFailed as Fld, Terminated as Ter,
};

/// Every function that takes an instance, named as in the FMI 2.0 C API; those FMI 3.0 adds
/// follow. The typed get and set functions of FMI 3.0 map to the FMI 2.0 ones of the same
/// type (`fmi3GetFloat64` is `GetReal`, `fmi3GetInt32` is `GetInteger`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Function {
    SetDebugLogging,
    FreeInstance,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFmuState,
    SetFmuState,
    FreeFmuState,
    SerializedFmuStateSize,
    SerializeFmuState,
    DeSerializeFmuState,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
    /// FMI 3.0 only.
    EnterConfigurationMode,
    ExitConfigurationMode,
    EnterEventMode,
    EnterStepMode,
    GetAdjointDerivative,
    GetNumberOfVariableDependencies,
    GetVariableDependencies,
    /// An FMI 3.0 get or set of a type no variable of these FMUs has (Float32, the integer
    /// types other than Int32, Binary, Clock), by its C name; allowed where gets or sets are.
    GetOther(&'static str),
    SetOther(&'static str),
    /// An FMI 3.0 function of an interface these FMUs do not implement (Model Exchange,
    /// Scheduled Execution, clocks, event mode), by its C name: allowed in no state.
    Unsupported(&'static str),
}

impl Function {
    /// The standard's table of allowed calls, one line per function. Conditions on single
    /// variables (notes 1, 2, 3 and 6 of the table) are checked per variable by the caller.
    /// The one deliberate difference: `fmi2FreeInstance` is also accepted in the fatal state,
    /// so that a master can still release the memory.
    pub const fn allowed_states(self) -> States {
        use Function::*;
        match self {
            SetDebugLogging => set(&[Ins, Ini, Cmp, Fld, Ter, Err_]),
            FreeInstance => set(&[Ins, Ini, Cmp, Fld, Ter, Err_, Fat]),
            SetupExperiment => set(&[Ins]),
            EnterInitializationMode => set(&[Ins]),
            ExitInitializationMode => set(&[Ini]),
            Terminate => set(&[Cmp, Fld]),
            Reset => set(&[Ins, Ini, Cmp, Fld, Ter, Err_]),
            GetReal | GetInteger | GetBoolean | GetString => set(&[Ini, Cmp, Fld, Ter, Err_]),
            SetReal | SetInteger | SetBoolean | SetString => set(&[Ins, Ini, Cmp]),
            GetFmuState => set(&[Ins, Ini, Cmp, Fld, Ter, Err_]),
            SetFmuState
            | FreeFmuState
            | SerializedFmuStateSize
            | SerializeFmuState
            | DeSerializeFmuState => set(&[Ins, Ini, Cmp, Fld, Ter, Err_]),
            GetDirectionalDerivative => set(&[Ini, Cmp, Fld, Ter, Err_]),
            SetRealInputDerivatives => set(&[Ins, Ini, Cmp]),
            GetRealOutputDerivatives => set(&[Cmp, Fld, Ter, Err_]),
            DoStep => set(&[Cmp]),
            // Only allowed in stepInProgress, which is never entered.
            CancelStep => set(&[]),
            GetStatus | GetRealStatus | GetIntegerStatus | GetBooleanStatus | GetStringStatus => {
                set(&[Cmp, Fld, Ter])
            }
            // Not part of FMI 2.0.
            EnterConfigurationMode
            | ExitConfigurationMode
            | EnterEventMode
            | EnterStepMode
            | GetAdjointDerivative
            | GetNumberOfVariableDependencies
            | GetVariableDependencies
            | GetOther(_)
            | SetOther(_)
            | Unsupported(_) => set(&[]),
        }
    }

    pub fn c_name(self) -> &'static str {
        use Function::*;
        match self {
            SetDebugLogging => "fmi2SetDebugLogging",
            FreeInstance => "fmi2FreeInstance",
            SetupExperiment => "fmi2SetupExperiment",
            EnterInitializationMode => "fmi2EnterInitializationMode",
            ExitInitializationMode => "fmi2ExitInitializationMode",
            Terminate => "fmi2Terminate",
            Reset => "fmi2Reset",
            GetReal => "fmi2GetReal",
            GetInteger => "fmi2GetInteger",
            GetBoolean => "fmi2GetBoolean",
            GetString => "fmi2GetString",
            SetReal => "fmi2SetReal",
            SetInteger => "fmi2SetInteger",
            SetBoolean => "fmi2SetBoolean",
            SetString => "fmi2SetString",
            GetFmuState => "fmi2GetFMUstate",
            SetFmuState => "fmi2SetFMUstate",
            FreeFmuState => "fmi2FreeFMUstate",
            SerializedFmuStateSize => "fmi2SerializedFMUstateSize",
            SerializeFmuState => "fmi2SerializeFMUstate",
            DeSerializeFmuState => "fmi2DeSerializeFMUstate",
            GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            DoStep => "fmi2DoStep",
            CancelStep => "fmi2CancelStep",
            GetStatus => "fmi2GetStatus",
            GetRealStatus => "fmi2GetRealStatus",
            GetIntegerStatus => "fmi2GetIntegerStatus",
            GetBooleanStatus => "fmi2GetBooleanStatus",
            GetStringStatus => "fmi2GetStringStatus",
            EnterConfigurationMode => "fmi3EnterConfigurationMode",
            ExitConfigurationMode => "fmi3ExitConfigurationMode",
            EnterEventMode => "fmi3EnterEventMode",
            EnterStepMode => "fmi3EnterStepMode",
            GetAdjointDerivative => "fmi3GetAdjointDerivative",
            GetNumberOfVariableDependencies => "fmi3GetNumberOfVariableDependencies",
            GetVariableDependencies => "fmi3GetVariableDependencies",
            GetOther(name) | SetOther(name) | Unsupported(name) => name,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_matches_the_standard_on_key_entries() {
        assert!(Function::DoStep
            .allowed_states()
            .contains(State::StepComplete));
        assert!(!Function::DoStep
            .allowed_states()
            .contains(State::StepFailed));
        assert!(!Function::GetReal
            .allowed_states()
            .contains(State::Instantiated));
        assert!(Function::GetReal.allowed_states().contains(State::Error));
        assert!(Function::SetFmuState
            .allowed_states()
            .contains(State::Error));
        assert!(!Function::SetReal
            .allowed_states()
            .contains(State::Terminated));
        assert!(Function::Terminate
            .allowed_states()
            .contains(State::StepFailed));
        assert!(!Function::Reset.allowed_states().contains(State::Fatal));
        assert!(!Function::SetupExperiment
            .allowed_states()
            .contains(State::InitializationMode));
        for s in [
            State::Instantiated,
            State::InitializationMode,
            State::StepComplete,
            State::StepFailed,
            State::Terminated,
            State::Error,
            State::Fatal,
        ] {
            assert!(!Function::CancelStep.allowed_states().contains(s));
        }
    }
}
