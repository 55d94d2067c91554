//! The Co-Simulation state machine of FMI 2.0 (section 4.2.4): which function may be called
//! in which state, as one table.

use serde::{Deserialize, Serialize};

/// The states an instance can be in. `stepInProgress` and `stepCanceled` are never entered:
/// the FMUs do not run asynchronously (`canRunAsynchronuously = false`).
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

impl States {
    pub const fn contains(self, s: State) -> bool {
        self.0 & s.bit() != 0
    }
}

const fn set(states: &[State]) -> States {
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

/// Every function that takes an instance, named as in the C API.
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
