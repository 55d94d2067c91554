//! The C types of `fmi2FunctionTypes.h` / `fmi2TypesPlatform.h` (FMI 2.0, section 2.1.2).

use std::ffi::{c_char, c_int, c_void};

pub type Component = *mut c_void;
pub type ComponentEnvironment = *mut c_void;
pub type FmuState = *mut c_void;
pub type ValueReference = u32;
pub type Real = f64;
pub type Integer = c_int;
/// `fmi2Boolean` is an `int`: 0 is false, anything else is true.
pub type Boolean = c_int;
pub const TRUE: Boolean = 1;
pub const FALSE: Boolean = 0;

/// `fmi2Status`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
    Pending = 5,
}

/// `fmi2Type`, received as a plain `int` so that an out-of-range value is not undefined
/// behaviour on the Rust side.
pub const MODEL_EXCHANGE: c_int = 0;
pub const CO_SIMULATION: c_int = 1;

/// `fmi2StatusKind`, received as a plain `int` for the same reason.
pub const DO_STEP_STATUS: c_int = 0;
pub const PENDING_STATUS: c_int = 1;
pub const LAST_SUCCESSFUL_TIME: c_int = 2;
pub const TERMINATED: c_int = 3;

/// `fmi2CallbackLogger`: variadic, printf-style.
pub type CallbackLogger = unsafe extern "C" fn(
    ComponentEnvironment,
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    ...
);
pub type CallbackAllocateMemory = unsafe extern "C" fn(usize, usize) -> *mut c_void;
pub type CallbackFreeMemory = unsafe extern "C" fn(*mut c_void);
pub type StepFinished = unsafe extern "C" fn(ComponentEnvironment, c_int);

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct CallbackFunctions {
    pub logger: Option<CallbackLogger>,
    pub allocate_memory: Option<CallbackAllocateMemory>,
    pub free_memory: Option<CallbackFreeMemory>,
    pub step_finished: Option<StepFinished>,
    pub component_environment: ComponentEnvironment,
}
