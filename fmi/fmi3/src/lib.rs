//! The FMI 3.0 Co-Simulation C API for the same models as the FMI 2.0 one.
//!
//! A model written for the `fmi2` crate's [`fmi2::Model`] contract gets its FMI 3.0 entry
//! points with [`export_fmu!`]; nothing in the model changes. The engine, the all-or-nothing
//! steps, the FMU states and their serialized form, the checks of restored states and the
//! logging are the `fmi2` crate's, written once; this crate adds what FMI 3.0 does
//! differently: its state table ([`state::Fmi3`]), array variables over the table's
//! `name[k]` scalars ([`arrays`]), its C signatures ([`ffi`]) and its modelDescription
//! ([`describe`]).
//!
//! What these FMUs support of FMI 3.0: Co-Simulation with variable communication steps,
//! Float64/Int32/Boolean/String variables (arrays where the FMI 2.0 FMU has `name[k]`),
//! FMU states (get, set, serialize), log categories. Not supported, and declared so in the
//! capability flags: Model Exchange, Scheduled Execution, Event Mode and clocks,
//! intermediate update and early return, directional and adjoint derivatives, output
//! derivatives, per-element dependencies, structural parameters (no array's size depends
//! on a parameter: the plant's modal coordinates are always 20, unused ones 0, as in FMI 2.0).

pub mod arrays;
pub mod describe;
pub mod ffi;
pub mod instance;
pub mod state;

pub use describe::{describe, model_description_xml};
pub use instance::Fmi3Instance;
pub use state::Fmi3;

/// Exports the FMI 3.0 functions (all 75 of `fmi3Functions.h`, those of other interfaces
/// refusing) for one model type, beside the FMI 2.0 ones of `fmi2::export_fmu!` in the same
/// library: `fmi3::export_fmu!(MyModel);`
#[macro_export]
macro_rules! export_fmu {
    ($model:ty) => {
        mod fmi3_exports {
            #![allow(non_snake_case, clippy::missing_safety_doc, clippy::too_many_arguments)]
            use super::*;
            use std::ffi::{c_char, c_void};
            use $crate::ffi::{self, Handle, IntermediateUpdateCallback};
            use $crate::fmi2::{Function, LogMessageCallback, Status};
            type M = $model;
            type I = $crate::Fmi3Instance<M>;

            // SAFETY (all functions below): they are the C ABI entry points. The host keeps
            // the FMI 3.0 calling contract; each forwards its arguments unchanged to the
            // generic implementation in `fmi3::ffi` or `fmi2::ffi`, which checks what can
            // be checked.

            #[no_mangle]
            pub extern "C" fn fmi3GetVersion() -> *const c_char {
                ffi::get_version()
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetDebugLogging(
                c: Handle,
                on: bool,
                n: usize,
                categories: *const *const c_char,
            ) -> Status {
                unsafe { $crate::fmi2::ffi::set_debug_logging::<I>(c, on, n, categories) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
                name: *const c_char,
                token: *const c_char,
                resources: *const c_char,
                visible: bool,
                logging_on: bool,
                event_mode_used: bool,
                early_return_allowed: bool,
                required: *const u32,
                n_required: usize,
                environment: *mut c_void,
                log: Option<LogMessageCallback>,
                update: Option<IntermediateUpdateCallback>,
            ) -> Handle {
                unsafe {
                    ffi::instantiate_co_simulation::<M>(
                        name,
                        token,
                        resources,
                        visible,
                        logging_on,
                        event_mode_used,
                        early_return_allowed,
                        required,
                        n_required,
                        environment,
                        log,
                        update,
                    )
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateModelExchange(
                _name: *const c_char,
                _token: *const c_char,
                _resources: *const c_char,
                _visible: bool,
                _logging_on: bool,
                environment: *mut c_void,
                log: Option<LogMessageCallback>,
            ) -> Handle {
                unsafe { ffi::instantiate_other("ModelExchange", environment, log) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
                _name: *const c_char,
                _token: *const c_char,
                _resources: *const c_char,
                _visible: bool,
                _logging_on: bool,
                environment: *mut c_void,
                log: Option<LogMessageCallback>,
                _clock_update: *const c_void,
                _lock: *const c_void,
                _unlock: *const c_void,
            ) -> Handle {
                unsafe { ffi::instantiate_other("ScheduledExecution", environment, log) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3FreeInstance(c: Handle) {
                unsafe { ffi::free_instance::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterInitializationMode(
                c: Handle,
                tolerance_defined: bool,
                tolerance: f64,
                start_time: f64,
                stop_time_defined: bool,
                stop_time: f64,
            ) -> Status {
                unsafe {
                    ffi::enter_initialization_mode::<M>(
                        c,
                        tolerance_defined,
                        tolerance,
                        start_time,
                        stop_time_defined,
                        stop_time,
                    )
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3ExitInitializationMode(c: Handle) -> Status {
                unsafe { ffi::exit_initialization_mode::<M>(c) }
            }
            // Functions whose capability flag is false (or whose state is never
            // entered): the state checked, then refused naming the capability. The
            // instance comes first in each, so the other arguments are not declared.
            $crate::refused!(
                fmi3EnterEventMode, EnterEventMode, "hasEventMode=\"false\"";
                fmi3GetNumberOfVariableDependencies, GetNumberOfVariableDependencies, "providesPerElementDependencies=\"false\"";
                fmi3GetVariableDependencies, GetVariableDependencies, "providesPerElementDependencies=\"false\"";
                fmi3GetDirectionalDerivative, GetDirectionalDerivative, "providesDirectionalDerivatives=\"false\"";
                fmi3GetAdjointDerivative, GetAdjointDerivative, "providesAdjointDerivatives=\"false\"";
                fmi3EnterConfigurationMode, EnterConfigurationMode, "no structuralParameter (section 2.3.3: it must not be called then)";
                fmi3ExitConfigurationMode, ExitConfigurationMode, "no structuralParameter";
                fmi3EnterStepMode, EnterStepMode, "hasEventMode=\"false\"";
                fmi3GetOutputDerivatives, GetRealOutputDerivatives, "maxOutputDerivativeOrder=\"0\"";
            );
            #[no_mangle]
            pub unsafe extern "C" fn fmi3Terminate(c: Handle) -> Status {
                unsafe { ffi::terminate::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3Reset(c: Handle) -> Status {
                unsafe { ffi::reset::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFloat64(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *mut f64,
                n_values: usize,
            ) -> Status {
                unsafe { ffi::get::<M, f64>(c, Function::GetReal, vrs, n_vrs, values, n_values) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt32(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *mut i32,
                n_values: usize,
            ) -> Status {
                unsafe {
                    ffi::get::<M, i32>(c, Function::GetInteger, vrs, n_vrs, values, n_values)
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetBoolean(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *mut u8,
                n_values: usize,
            ) -> Status {
                unsafe { ffi::get_boolean::<M>(c, vrs, n_vrs, values, n_values) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetString(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *mut *const c_char,
                n_values: usize,
            ) -> Status {
                unsafe { ffi::get_string::<M>(c, vrs, n_vrs, values, n_values) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFloat64(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *const f64,
                n_values: usize,
            ) -> Status {
                unsafe { ffi::set::<M, f64>(c, Function::SetReal, vrs, n_vrs, values, n_values) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt32(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *const i32,
                n_values: usize,
            ) -> Status {
                unsafe {
                    ffi::set::<M, i32>(c, Function::SetInteger, vrs, n_vrs, values, n_values)
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetBoolean(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *const u8,
                n_values: usize,
            ) -> Status {
                unsafe { ffi::set_boolean::<M>(c, vrs, n_vrs, values, n_values) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetString(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
                values: *const *const c_char,
                n_values: usize,
            ) -> Status {
                unsafe { ffi::set_string::<M>(c, vrs, n_vrs, values, n_values) }
            }
            // The getters and setters of types no variable of these FMUs has: the value
            // references are checked and refused; the other arguments are not read.
            $crate::other_types!(
                fmi3GetFloat32, fmi3GetInt8, fmi3GetUInt8, fmi3GetInt16, fmi3GetUInt16,
                fmi3GetUInt32, fmi3GetInt64, fmi3GetUInt64, fmi3GetBinary, fmi3GetClock;
                GetOther
            );
            $crate::other_types!(
                fmi3SetFloat32, fmi3SetInt8, fmi3SetUInt8, fmi3SetInt16, fmi3SetUInt16,
                fmi3SetUInt32, fmi3SetInt64, fmi3SetUInt64, fmi3SetBinary, fmi3SetClock;
                SetOther
            );
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFMUState(c: Handle, s: *mut *mut c_void) -> Status {
                unsafe { $crate::fmi2::ffi::get_fmu_state::<I>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFMUState(c: Handle, s: *mut c_void) -> Status {
                unsafe { $crate::fmi2::ffi::set_fmu_state::<I>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3FreeFMUState(c: Handle, s: *mut *mut c_void) -> Status {
                unsafe { $crate::fmi2::ffi::free_fmu_state::<I>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
                c: Handle,
                s: *mut c_void,
                size: *mut usize,
            ) -> Status {
                unsafe { $crate::fmi2::ffi::serialized_fmu_state_size::<I>(c, s, size) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializeFMUState(
                c: Handle,
                s: *mut c_void,
                bytes: *mut u8,
                size: usize,
            ) -> Status {
                unsafe {
                    $crate::fmi2::ffi::serialize_fmu_state::<I>(c, s, bytes as *mut c_char, size)
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3DeserializeFMUState(
                c: Handle,
                bytes: *const u8,
                size: usize,
                s: *mut *mut c_void,
            ) -> Status {
                unsafe {
                    $crate::fmi2::ffi::deserialize_fmu_state::<I>(
                        c,
                        bytes as *const c_char,
                        size,
                        s,
                    )
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3DoStep(
                c: Handle,
                current: f64,
                step: f64,
                no_set_prior: bool,
                event_handling_needed: *mut bool,
                terminate_simulation: *mut bool,
                early_return: *mut bool,
                last_successful_time: *mut f64,
            ) -> Status {
                unsafe {
                    ffi::do_step::<M>(
                        c,
                        current,
                        step,
                        no_set_prior,
                        event_handling_needed,
                        terminate_simulation,
                        early_return,
                        last_successful_time,
                    )
                }
            }
            // The functions of Model Exchange, Scheduled Execution, clocks and Event Mode:
            // present because fmi3Functions.h declares them, refused in every state.
            $crate::other_interfaces!(
                fmi3GetIntervalDecimal, fmi3GetIntervalFraction, fmi3GetShiftDecimal,
                fmi3GetShiftFraction, fmi3SetIntervalDecimal, fmi3SetIntervalFraction,
                fmi3SetShiftDecimal, fmi3SetShiftFraction, fmi3EvaluateDiscreteStates,
                fmi3UpdateDiscreteStates, fmi3EnterContinuousTimeMode,
                fmi3CompletedIntegratorStep, fmi3SetTime, fmi3SetContinuousStates,
                fmi3GetContinuousStateDerivatives, fmi3GetEventIndicators,
                fmi3GetContinuousStates, fmi3GetNominalsOfContinuousStates,
                fmi3GetNumberOfEventIndicators, fmi3GetNumberOfContinuousStates,
                fmi3ActivateModelPartition
            );
        }
    };
}

/// The entry points refused for a capability, for [`export_fmu!`].
#[doc(hidden)]
#[macro_export]
macro_rules! refused {
    ($($name:ident, $function:ident, $capability:expr;)+) => {
        $(
            #[no_mangle]
            pub unsafe extern "C" fn $name(c: Handle) -> Status {
                unsafe { ffi::unsupported::<M>(c, Function::$function, $capability) }
            }
        )+
    };
}

/// The typed getters or setters of types no variable has, for [`export_fmu!`].
#[doc(hidden)]
#[macro_export]
macro_rules! other_types {
    ($($name:ident),+; $kind:ident) => {
        $(
            #[no_mangle]
            pub unsafe extern "C" fn $name(
                c: Handle,
                vrs: *const u32,
                n_vrs: usize,
            ) -> Status {
                unsafe { ffi::other_type::<M>(c, Function::$kind(stringify!($name)), vrs, n_vrs) }
            }
        )+
    };
}

/// The functions of other interfaces, for [`export_fmu!`]: each takes the instance first
/// (the C convention passes it in the first register whatever follows) and is refused.
#[doc(hidden)]
#[macro_export]
macro_rules! other_interfaces {
    ($($name:ident),+) => {
        $(
            #[no_mangle]
            pub unsafe extern "C" fn $name(c: Handle) -> Status {
                unsafe {
                    ffi::unsupported::<M>(
                        c,
                        Function::Unsupported(stringify!($name)),
                        "Co-Simulation only",
                    )
                }
            }
        )+
    };
}

#[doc(hidden)]
pub use fmi2;
