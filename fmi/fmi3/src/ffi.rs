//! The FMI 3.0 C entry points, generic over the model. Each turns the host's pointers into
//! Rust values (refusing NULL where the standard does not allow it, and more values than
//! [`fmi2::MAX_VALUES_PER_CALL`] before any array is read), calls the safe instance method
//! and catches any panic (`fmi3Fatal`), through the same `fmi2::ffi` helpers as the FMI 2.0
//! entry points. The FMU-state, logging and derivative entry points are the FMI 2.0 layer's
//! own, which are generic over the instance type.
//!
//! `fmi3Status` has the values of `fmi2Status` without `fmi2Pending`, which the layer never
//! returns, so [`Status`] serves both.

use crate::instance::{Fmi3Instance, Value};
use crate::state::Fmi3;
use fmi2::ffi::{call_on, out, slice_counted, slice_mut_counted, strings, text};
use fmi2::{
    check_count, Environment, Function, Instance, LogMessageCallback, Logger, Model, Outcome, Sink,
    Status,
};
use std::ffi::{c_char, c_void};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::ptr;

/// `fmi3Instance`.
pub type Handle = *mut c_void;

/// `fmi3IntermediateUpdateCallback`: received and never called (these FMUs do not provide
/// intermediate updates).
pub type IntermediateUpdateCallback =
    unsafe extern "C" fn(*mut c_void, f64, bool, bool, bool, bool, *mut bool, *mut f64);

pub fn get_version() -> *const c_char {
    c"3.0".as_ptr()
}

/// # Safety
/// `c` is NULL or a live instance of this library, of model `M`.
unsafe fn call<M: Model>(
    c: Handle,
    function: Function,
    body: impl FnOnce(&mut Fmi3Instance<M>) -> Outcome<Status>,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe { call_on::<Fmi3Instance<M>>(c, function, body) }
}

/// # Safety
/// The arguments follow the FMI 3.0 contract of `fmi3InstantiateCoSimulation`.
#[allow(clippy::too_many_arguments)]
pub unsafe fn instantiate_co_simulation<M: Model>(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const u32,
    n_required_intermediate_variables: usize,
    environment: *mut c_void,
    log_message: Option<LogMessageCallback>,
    _intermediate_update: Option<IntermediateUpdateCallback>,
) -> Handle {
    let made = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: each pointer is NULL or a NUL-terminated string (the FMI contract).
        let name = unsafe { text(instance_name, "instanceName") };
        let logger = Logger::to_sink(
            Sink::Fmi3(log_message, environment),
            name.as_deref().unwrap_or(""),
            M::info().log_categories,
            logging_on,
        );
        let fail = |why: String| {
            logger.log(
                Status::Error,
                "logStatusError",
                &format!("fmi3InstantiateCoSimulation: {why}"),
            );
            ptr::null_mut()
        };
        let name = match name {
            Ok(n) => n,
            Err(e) => return fail(e),
        };
        if event_mode_used {
            return fail(
                "eventModeUsed = true, but this FMU has no Event Mode (hasEventMode = false)"
                    .into(),
            );
        }
        if n_required_intermediate_variables > 0 {
            return fail(format!(
                "nRequiredIntermediateVariables = {n_required_intermediate_variables}, but this \
                 FMU provides no intermediate update (providesIntermediateUpdate = false)"
            ));
        }
        // SAFETY: as above.
        let token = match unsafe { text(instantiation_token, "instantiationToken") } {
            Ok(t) => t,
            Err(e) => return fail(e),
        };
        // FMI 3.0 passes a file path (with a trailing separator), not a URI (2.3.1).
        let resource_dir = if resource_path.is_null() {
            None
        } else {
            // SAFETY: as above.
            match unsafe { text(resource_path, "resourcePath") } {
                Ok("") => None,
                Ok(path) => Some(PathBuf::from(path)),
                Err(e) => return fail(e),
            }
        };
        let env = Environment {
            instance_name: name.to_string(),
            resource_dir,
        };
        let inner =
            match Instance::<M, Fmi3>::new(logger.clone(), fmi2::types::CO_SIMULATION, token, &env)
            {
                Ok(inner) => inner,
                Err(e) => return fail(e),
            };
        match Fmi3Instance::new(inner) {
            Ok(instance) => Box::into_raw(Box::new(instance)) as Handle,
            Err(e) => fail(format!("invalid variable table: {e}")),
        }
    }));
    made.unwrap_or(ptr::null_mut())
}

/// `fmi3InstantiateModelExchange` and `fmi3InstantiateScheduledExecution`: logged and
/// refused, these FMUs are Co-Simulation only.
///
/// # Safety
/// `log_message` is NULL or the host's callback for `environment`.
pub unsafe fn instantiate_other(
    interface: &str,
    environment: *mut c_void,
    log_message: Option<LogMessageCallback>,
) -> Handle {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        Logger::to_sink(Sink::Fmi3(log_message, environment), "", &[], false).log(
            Status::Error,
            "logStatusError",
            &format!(
                "fmi3Instantiate{interface}: this FMU implements only Co-Simulation \
                 (fmi3InstantiateCoSimulation)"
            ),
        );
    }));
    ptr::null_mut()
}

/// # Safety
/// `c` is NULL or a live instance of this library; it is invalid afterwards.
pub unsafe fn free_instance<M: Model>(c: Handle) {
    if c.is_null() {
        return;
    }
    let instance = c as *mut Fmi3Instance<M>;
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: a live instance; checked for the state table before it is freed.
        let inst = unsafe { &mut *instance };
        if let Err(refusal) = inst.inner.allowed(Function::FreeInstance) {
            inst.inner.finish(Function::FreeInstance, Err(refusal));
            return;
        }
        // SAFETY: made by Box::into_raw in instantiate_co_simulation and freed once.
        drop(unsafe { Box::from_raw(instance) });
    }));
}

/// # Safety
/// FMI 3.0 contract of `fmi3EnterInitializationMode`.
pub unsafe fn enter_initialization_mode<M: Model>(
    c: Handle,
    tolerance_defined: bool,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: bool,
    stop_time: f64,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::EnterInitializationMode, |inst| {
            inst.inner.enter_initialization_mode_at(
                tolerance_defined.then_some(tolerance),
                start_time,
                stop_time_defined.then_some(stop_time),
            )
        })
    }
}

/// # Safety
/// `c` is NULL or a live instance of this library.
pub unsafe fn exit_initialization_mode<M: Model>(c: Handle) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::ExitInitializationMode, |inst| {
            inst.inner.exit_initialization_mode()
        })
    }
}

/// # Safety
/// `c` is NULL or a live instance of this library.
pub unsafe fn terminate<M: Model>(c: Handle) -> Status {
    // SAFETY: forwarded contract.
    unsafe { call::<M>(c, Function::Terminate, |inst| inst.inner.terminate()) }
}

/// # Safety
/// `c` is NULL or a live instance of this library.
pub unsafe fn reset<M: Model>(c: Handle) -> Status {
    // SAFETY: forwarded contract.
    unsafe { call::<M>(c, Function::Reset, |inst| inst.inner.reset()) }
}

/// [`call`] for the getters and setters: both counts checked against the limit before any
/// array is read or anything allocated for the values, then `body` with the value
/// references.
///
/// # Safety
/// As for [`call`]; `vrs` holds `n_vrs` references.
unsafe fn call_values<M: Model>(
    c: Handle,
    function: Function,
    vrs: *const u32,
    n_vrs: usize,
    n_values: usize,
    body: impl FnOnce(&mut Fmi3Instance<M>, &[u32]) -> Outcome<Status>,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, function, |inst| {
            check_count(n_values, "nValues")?;
            check_count(n_vrs, "nValueReferences")?;
            body(
                inst,
                slice_counted(vrs, n_vrs, "valueReferences[]", "nValueReferences")?,
            )
        })
    }
}

/// The values array of a setter.
///
/// # Safety
/// `p` is NULL or points to `n` readable values.
unsafe fn values<'a, T>(p: *const T, n: usize) -> Outcome<&'a [T]> {
    // SAFETY: forwarded contract.
    unsafe { slice_counted(p, n, "values[]", "nValues") }
}

/// The values array of a getter.
///
/// # Safety
/// `p` is NULL or points to `n` writable values.
unsafe fn values_mut<'a, T>(p: *mut T, n: usize) -> Outcome<&'a mut [T]> {
    // SAFETY: forwarded contract.
    unsafe { slice_mut_counted(p, n, "values[]", "nValues") }
}

/// `fmi3Get{Float64, Int32}`.
///
/// # Safety
/// FMI 3.0 contract of the getters: `vrs` holds `n_vrs` references, `out` room for
/// `n_values` values.
pub unsafe fn get<M: Model, T: Value + Copy>(
    c: Handle,
    function: Function,
    vrs: *const u32,
    n_vrs: usize,
    out: *mut T,
    n_values: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, function, vrs, n_vrs, n_values, |inst, vrs| {
            inst.get(function, vrs, values_mut(out, n_values)?)
        })
    }
}

/// `fmi3Set{Float64, Int32}`.
///
/// # Safety
/// FMI 3.0 contract of the setters.
pub unsafe fn set<M: Model, T: Value + Copy>(
    c: Handle,
    function: Function,
    vrs: *const u32,
    n_vrs: usize,
    given: *const T,
    n_values: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, function, vrs, n_vrs, n_values, |inst, vrs| {
            inst.set(function, vrs, values(given, n_values)?)
        })
    }
}

/// `fmi3GetBoolean`. `fmi3Boolean` is C's `bool`; the values are written as bytes 0 and 1.
///
/// # Safety
/// FMI 3.0 contract of `fmi3GetBoolean`.
pub unsafe fn get_boolean<M: Model>(
    c: Handle,
    vrs: *const u32,
    n_vrs: usize,
    out: *mut u8,
    n_values: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(
            c,
            Function::GetBoolean,
            vrs,
            n_vrs,
            n_values,
            |inst, vrs| {
                let out = values_mut(out, n_values)?;
                let mut got = vec![false; n_values];
                let status = inst.get(Function::GetBoolean, vrs, &mut got)?;
                for (o, v) in out.iter_mut().zip(got) {
                    *o = u8::from(v);
                }
                Ok(status)
            },
        )
    }
}

/// `fmi3SetBoolean`: read as bytes, any non-zero byte is true, so that a host's stray bit
/// pattern is not undefined behaviour here.
///
/// # Safety
/// FMI 3.0 contract of `fmi3SetBoolean`.
pub unsafe fn set_boolean<M: Model>(
    c: Handle,
    vrs: *const u32,
    n_vrs: usize,
    given: *const u8,
    n_values: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(
            c,
            Function::SetBoolean,
            vrs,
            n_vrs,
            n_values,
            |inst, vrs| {
                let flags: Vec<bool> = values(given, n_values)?.iter().map(|&b| b != 0).collect();
                inst.set(Function::SetBoolean, vrs, &flags)
            },
        )
    }
}

/// # Safety
/// FMI 3.0 contract of `fmi3GetString`.
pub unsafe fn get_string<M: Model>(
    c: Handle,
    vrs: *const u32,
    n_vrs: usize,
    out: *mut *const c_char,
    n_values: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::GetString, vrs, n_vrs, n_values, |inst, vrs| {
            let out = values_mut(out, n_values)?;
            let pointers = inst.get_strings(vrs, n_values)?;
            out.copy_from_slice(&pointers);
            Ok(Status::Ok)
        })
    }
}

/// # Safety
/// FMI 3.0 contract of `fmi3SetString`.
pub unsafe fn set_string<M: Model>(
    c: Handle,
    vrs: *const u32,
    n_vrs: usize,
    given: *const *const c_char,
    n_values: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::SetString, vrs, n_vrs, n_values, |inst, vrs| {
            let texts = strings(values(given, n_values)?, "values")?;
            inst.set(Function::SetString, vrs, &texts)
        })
    }
}

/// A get or set of a type no variable has (Float32, Int8..UInt64 but Int32, Binary, Clock):
/// its values are never read.
///
/// # Safety
/// `c` is NULL or a live instance; `vrs` holds `n_vrs` references.
pub unsafe fn other_type<M: Model>(
    c: Handle,
    function: Function,
    vrs: *const u32,
    n_vrs: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, function, vrs, n_vrs, 0, |inst, vrs| {
            inst.other_type(function, vrs)
        })
    }
}

/// A function whose capability flag is false, refused after the state check.
///
/// # Safety
/// `c` is NULL or a live instance of this library.
pub unsafe fn unsupported<M: Model>(c: Handle, function: Function, capability: &str) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, function, |inst| {
            inst.inner.unsupported(function, capability)
        })
    }
}

/// # Safety
/// FMI 3.0 contract of `fmi3DoStep`.
#[allow(clippy::too_many_arguments)]
pub unsafe fn do_step<M: Model>(
    c: Handle,
    current: f64,
    step: f64,
    _no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::DoStep, |inst| {
            let event = out(event_handling_needed, "eventHandlingNeeded")?;
            let terminate = out(terminate_simulation, "terminateSimulation")?;
            let early = out(early_return, "earlyReturn")?;
            let last = out(last_successful_time, "lastSuccessfulTime")?;
            let (outcome, flags) = inst.do_step(current, step);
            // All four checked non-NULL above; the host passes writable locations.
            *event = flags.event_handling_needed;
            *terminate = flags.terminate_simulation;
            *early = flags.early_return;
            *last = flags.last_successful_time;
            outcome
        })
    }
}
