//! The Co-Simulation state machine of FMI 3.0 (sections 2.3 and 4.2) over the engine's
//! states, as one table.
//!
//! The engine's `StepComplete` is Step Mode; its `Error` is the Terminated state an
//! `fmi3Error` leads to (section 2.3.1: "If any function called in super state FMU State
//! Settable returns fmi3Error, the FMU enters state Terminated"), which allows the same
//! calls as Terminated. Event Mode, Configuration Mode and the Model Exchange and Scheduled
//! Execution states are never entered: these FMUs declare `hasEventMode = false` and no
//! structural parameters.

use fmi2::{states, Function, Standard, State, States};

pub struct Fmi3;

use State::{
    Error as Err_, Fatal as Fat, InitializationMode as Ini, Instantiated as Ins,
    StepComplete as Stp, Terminated as Ter,
};

impl Standard for Fmi3 {
    fn allowed_states(function: Function) -> States {
        use Function::*;
        match function {
            SetDebugLogging | Reset => states(&[Ins, Ini, Stp, Ter, Err_]),
            FreeInstance => states(&[Ins, Ini, Stp, Ter, Err_, Fat]),
            EnterInitializationMode => states(&[Ins]),
            ExitInitializationMode => states(&[Ini]),
            Terminate => states(&[Stp]),
            // Instantiated included: there a get returns the start values (2.3.2).
            GetReal | GetInteger | GetBoolean | GetString | GetOther(_) => {
                states(&[Ins, Ini, Stp, Ter, Err_])
            }
            SetReal | SetInteger | SetBoolean | SetString | SetOther(_) => states(&[Ins, Ini, Stp]),
            GetFmuState
            | SetFmuState
            | FreeFmuState
            | SerializedFmuStateSize
            | SerializeFmuState
            | DeSerializeFmuState => states(&[Ins, Ini, Stp, Ter, Err_]),
            // Allowed where the standard allows them, then refused for the capability.
            GetDirectionalDerivative | GetAdjointDerivative => states(&[Ini, Stp, Ter, Err_]),
            GetNumberOfVariableDependencies | GetVariableDependencies => {
                states(&[Ins, Ini, Stp, Ter, Err_])
            }
            GetRealOutputDerivatives => states(&[Stp, Ter, Err_]),
            EnterEventMode => states(&[Stp]),
            EnterConfigurationMode => states(&[Ins, Stp]),
            DoStep => states(&[Stp]),
            // Only from Event Mode or Configuration Mode, never entered.
            EnterStepMode | ExitConfigurationMode => states(&[]),
            // Refused for the interface they belong to, with that said, rather than for
            // the state.
            Unsupported(_) => states(&[Ins, Ini, Stp, Ter, Err_]),
            // FMI 2.0 only.
            SetupExperiment
            | SetRealInputDerivatives
            | CancelStep
            | GetStatus
            | GetRealStatus
            | GetIntegerStatus
            | GetBooleanStatus
            | GetStringStatus => states(&[]),
        }
    }

    fn c_name(function: Function) -> &'static str {
        use Function::*;
        match function {
            SetDebugLogging => "fmi3SetDebugLogging",
            FreeInstance => "fmi3FreeInstance",
            EnterInitializationMode => "fmi3EnterInitializationMode",
            ExitInitializationMode => "fmi3ExitInitializationMode",
            Terminate => "fmi3Terminate",
            Reset => "fmi3Reset",
            GetReal => "fmi3GetFloat64",
            GetInteger => "fmi3GetInt32",
            GetBoolean => "fmi3GetBoolean",
            GetString => "fmi3GetString",
            SetReal => "fmi3SetFloat64",
            SetInteger => "fmi3SetInt32",
            SetBoolean => "fmi3SetBoolean",
            SetString => "fmi3SetString",
            GetFmuState => "fmi3GetFMUState",
            SetFmuState => "fmi3SetFMUState",
            FreeFmuState => "fmi3FreeFMUState",
            SerializedFmuStateSize => "fmi3SerializedFMUStateSize",
            SerializeFmuState => "fmi3SerializeFMUState",
            DeSerializeFmuState => "fmi3DeserializeFMUState",
            GetDirectionalDerivative => "fmi3GetDirectionalDerivative",
            GetRealOutputDerivatives => "fmi3GetOutputDerivatives",
            DoStep => "fmi3DoStep",
            EnterConfigurationMode => "fmi3EnterConfigurationMode",
            ExitConfigurationMode => "fmi3ExitConfigurationMode",
            EnterEventMode => "fmi3EnterEventMode",
            EnterStepMode => "fmi3EnterStepMode",
            GetAdjointDerivative => "fmi3GetAdjointDerivative",
            GetNumberOfVariableDependencies => "fmi3GetNumberOfVariableDependencies",
            GetVariableDependencies => "fmi3GetVariableDependencies",
            GetOther(name) | SetOther(name) | Unsupported(name) => name,
            // Never called through this API; named as FMI 2.0 does.
            SetupExperiment
            | SetRealInputDerivatives
            | CancelStep
            | GetStatus
            | GetRealStatus
            | GetIntegerStatus
            | GetBooleanStatus
            | GetStringStatus => function.c_name(),
        }
    }

    fn state_name(state: State) -> &'static str {
        match state {
            State::Instantiated => "Instantiated",
            State::InitializationMode => "Initialization Mode",
            State::StepComplete => "Step Mode",
            State::StepFailed => "stepFailed (an FMI 2.0 state)",
            State::Terminated => "Terminated",
            State::Error => "Terminated (after fmi3Error)",
            State::Fatal => "Fatal",
        }
    }

    const DISCARDED_STEP: State = State::StepComplete;
    const REFUSAL_ENTERS_ERROR: bool = true;
    const EXPERIMENT: Function = Function::EnterInitializationMode;
    const TOKEN: &'static str = "instantiationToken";

    fn reachable(state: State) -> bool {
        state != State::StepFailed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [State; 7] = [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::StepFailed,
        State::Terminated,
        State::Error,
        State::Fatal,
    ];

    #[test]
    fn the_table_matches_the_standard_on_key_entries() {
        let allowed = |f: Function, s: State| Fmi3::allowed_states(f).contains(s);
        // 2.3.2: start values can be read in Instantiated, unlike FMI 2.0.
        assert!(allowed(Function::GetReal, State::Instantiated));
        assert!(!fmi2::Fmi2::allowed_states(Function::GetReal).contains(State::Instantiated));
        // 4.2.1: fmi3DoStep only in Step Mode; fmi3Terminate only in an initialized state.
        assert!(allowed(Function::DoStep, State::StepComplete));
        assert!(!allowed(Function::Terminate, State::InitializationMode));
        // After fmi3Error (Terminated): restore or reset, and read values for diagnosis.
        for f in [Function::SetFmuState, Function::Reset, Function::GetReal] {
            assert!(allowed(f, State::Error), "{f:?}");
        }
        assert!(!allowed(Function::DoStep, State::Error));
        // No FMI 2.0-only function and no function of another interface in any state.
        for s in ALL {
            for f in [
                Function::SetupExperiment,
                Function::CancelStep,
                Function::GetRealStatus,
                Function::EnterStepMode,
            ] {
                assert!(!allowed(f, s), "{f:?} in {s:?}");
            }
            // fmi3Fatal: the importer must not call any other function.
            if s == State::Fatal {
                assert!(!allowed(Function::Reset, s));
                assert!(!allowed(Function::Unsupported("fmi3SetTime"), s));
            }
        }
        assert!(!Fmi3::reachable(State::StepFailed));
    }
}
