//! The C entry points, generic over the model. Each turns the host's pointers into Rust
//! values (refusing NULL where the standard does not allow it, and a get or set of more
//! values than [`crate::MAX_VALUES_PER_CALL`] before its arrays are read), calls the safe
//! [`Instance`] method and catches any panic, which becomes `fmi2Fatal`.
//!
//! The `export_fmu!` macro instantiates these for one model under the standard's names.

use crate::instance::{check_value_count, Instance, Outcome, Refusal};
use crate::logger::Logger;
use crate::model::{Environment, Model};
use crate::snapshot::Snapshot;
use crate::state::Function;
use crate::types::*;
use crate::uri;
use std::ffi::{c_char, c_int, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr;

pub fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic".to_string()
    }
}

/// What the C boundary needs of an instance of either standard's API.
pub trait Entered {
    /// The status of `outcome`, logged and with the state machine moved as the standard says.
    fn finish(&mut self, function: Function, outcome: Outcome<Status>) -> Status;
    /// After a panic inside `function`: the instance is unusable from now on.
    fn enter_fatal(&mut self, function: Function, what: &str);
}

impl<M: Model, S: crate::Standard> Entered for Instance<M, S> {
    fn finish(&mut self, function: Function, outcome: Outcome<Status>) -> Status {
        Instance::finish(self, function, outcome)
    }

    fn enter_fatal(&mut self, function: Function, what: &str) {
        Instance::enter_fatal(self, function, what)
    }
}

/// An instance type of either standard's API: the engine instance inside it.
pub trait Engine: Entered {
    type Model: Model;
    type Standard: crate::Standard;
    fn engine(&mut self) -> &mut Instance<Self::Model, Self::Standard>;
}

impl<M: Model, S: crate::Standard> Engine for Instance<M, S> {
    type Model = M;
    type Standard = S;
    fn engine(&mut self) -> &mut Instance<M, S> {
        self
    }
}

/// Runs `body` on the instance of type `I` behind `c`, with the standard's bookkeeping
/// around it: the outcome logged and turned into a status, a panic contained and turned
/// into `Fatal`.
///
/// # Safety
/// `c` is NULL or an instance of type `I` returned by this library's instantiate function
/// and not yet freed, and the host does not call into the same instance from two threads at
/// once (the FMI contract).
pub unsafe fn call_on<I: Entered>(
    c: *mut std::ffi::c_void,
    function: Function,
    body: impl FnOnce(&mut I) -> Outcome<Status>,
) -> Status {
    if c.is_null() {
        return Status::Error;
    }
    let instance = c as *mut I;
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: see the function's contract; the reference lives only inside this closure.
        let inst = unsafe { &mut *instance };
        let outcome = body(inst);
        inst.finish(function, outcome)
    }));
    match result {
        Ok(status) => status,
        Err(payload) => {
            let what = panic_text(payload.as_ref());
            let _ = catch_unwind(AssertUnwindSafe(|| {
                // SAFETY: the reference taken inside the closure above is gone.
                unsafe { &mut *instance }.enter_fatal(function, &what)
            }));
            Status::Fatal
        }
    }
}

/// [`call_on`] for an FMI 2.0 instance of `M`.
///
/// # Safety
/// As for [`call_on`].
unsafe fn call<M: Model>(
    c: Component,
    function: Function,
    body: impl FnOnce(&mut Instance<M>) -> Outcome<Status>,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe { call_on::<Instance<M>>(c, function, body) }
}

/// [`call`] for the `fmi2Get*` and `fmi2Set*` functions: `nvr` is checked before `body` reads
/// the arrays or allocates anything for their values.
///
/// # Safety
/// As for [`call`].
unsafe fn call_values<M: Model>(
    c: Component,
    function: Function,
    nvr: usize,
    body: impl FnOnce(&mut Instance<M>) -> Outcome<Status>,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, function, |inst| {
            check_value_count(nvr)?;
            body(inst)
        })
    }
}

/// `n` values at `p` (a get or set's array: its count is `nvr`).
///
/// # Safety
/// `p` is NULL or points to `n` readable values.
pub unsafe fn slice<'a, T>(p: *const T, n: usize, name: &str) -> Outcome<&'a [T]> {
    // SAFETY: forwarded contract.
    unsafe { slice_counted(p, n, name, "nvr") }
}

/// `n` values at `p`, whose count the caller passed as the argument `count`; a NULL
/// array with values to read is refused naming both.
///
/// # Safety
/// `p` is NULL or points to `n` readable values.
pub unsafe fn slice_counted<'a, T>(
    p: *const T,
    n: usize,
    name: &str,
    count: &str,
) -> Outcome<&'a [T]> {
    if n == 0 {
        Ok(&[])
    } else if p.is_null() {
        Err(Refusal::Error(format!(
            "{name} is NULL while {count} = {n}"
        )))
    } else {
        // SAFETY: non-null and, by the caller's contract, valid for n reads.
        Ok(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// [`slice`] for writing.
///
/// # Safety
/// `p` is NULL or points to `n` writable values.
pub unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, name: &str) -> Outcome<&'a mut [T]> {
    // SAFETY: forwarded contract.
    unsafe { slice_mut_counted(p, n, name, "nvr") }
}

/// [`slice_counted`] for writing.
///
/// # Safety
/// `p` is NULL or points to `n` writable values.
pub unsafe fn slice_mut_counted<'a, T>(
    p: *mut T,
    n: usize,
    name: &str,
    count: &str,
) -> Outcome<&'a mut [T]> {
    if n == 0 {
        Ok(&mut [])
    } else if p.is_null() {
        Err(Refusal::Error(format!(
            "{name} is NULL while {count} = {n}"
        )))
    } else {
        // SAFETY: non-null and, by the caller's contract, valid for n writes.
        Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// The strings behind `pointers`, the array the host passed as `name`; the first that is
/// NULL or not UTF-8 refuses the call naming its index.
///
/// # Safety
/// Each pointer is NULL or a NUL-terminated string.
pub unsafe fn strings(pointers: &[*const c_char], name: &str) -> Outcome<Vec<String>> {
    let mut values = Vec::with_capacity(pointers.len());
    for (i, &p) in pointers.iter().enumerate() {
        // SAFETY: forwarded contract.
        let value = unsafe { text(p, &format!("{name}[{i}]")) }.map_err(Refusal::Error)?;
        values.push(value.to_string());
    }
    Ok(values)
}

/// # Safety
/// `p` is NULL or a NUL-terminated string.
pub unsafe fn text<'a>(p: *const c_char, name: &str) -> Result<&'a str, String> {
    if p.is_null() {
        return Err(format!("{name} is NULL"));
    }
    // SAFETY: non-null, NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| format!("{name} is not valid UTF-8"))
}

pub fn out<T>(p: *mut T, name: &str) -> Outcome<*mut T> {
    if p.is_null() {
        Err(Refusal::Error(format!("{name} is NULL")))
    } else {
        Ok(p)
    }
}

pub fn get_types_platform() -> *const c_char {
    c"default".as_ptr()
}

pub fn get_version() -> *const c_char {
    c"2.0".as_ptr()
}

/// # Safety
/// The arguments follow the FMI 2.0 contract of `fmi2Instantiate`.
pub unsafe fn instantiate<M: Model>(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: Boolean,
    logging_on: Boolean,
) -> Component {
    if functions.is_null() {
        return ptr::null_mut();
    }
    let made = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: non-null, and the host passes a valid fmi2CallbackFunctions.
        let f = unsafe { *functions };
        // SAFETY: each pointer is NULL or a NUL-terminated string (the FMI contract).
        let name = unsafe { text(instance_name, "instanceName") };
        let logger = Logger::new(
            f.logger,
            f.component_environment,
            name.as_deref().unwrap_or(""),
            M::info().log_categories,
            logging_on != FALSE,
        );
        let fail = |why: String| {
            logger.log(
                Status::Error,
                "logStatusError",
                &format!("fmi2Instantiate: {why}"),
            );
            ptr::null_mut()
        };
        let name = match name {
            Ok(n) => n,
            Err(e) => return fail(e),
        };
        // SAFETY: as above.
        let guid = match unsafe { text(guid, "fmuGUID") } {
            Ok(g) => g,
            Err(e) => return fail(e),
        };
        let resource_dir = if resource_location.is_null() {
            None
        } else {
            // SAFETY: as above.
            match unsafe { text(resource_location, "fmuResourceLocation") } {
                Ok("") => None,
                Ok(location) => match uri::resource_dir(location) {
                    Ok(dir) => Some(dir),
                    Err(e) => return fail(e),
                },
                Err(e) => return fail(e),
            }
        };
        let env = Environment {
            instance_name: name.to_string(),
            resource_dir,
        };
        match Instance::<M>::new(logger.clone(), fmu_type, guid, &env) {
            Ok(instance) => Box::into_raw(Box::new(instance)) as Component,
            Err(e) => fail(e),
        }
    }));
    made.unwrap_or(ptr::null_mut())
}

/// # Safety
/// `c` is NULL or a live component of this library; it is invalid afterwards.
pub unsafe fn free_instance<M: Model>(c: Component) {
    if c.is_null() {
        return;
    }
    let instance = c as *mut Instance<M>;
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: a live component; checked for the state table before it is freed.
        let inst = unsafe { &mut *instance };
        if let Err(refusal) = inst.allowed(Function::FreeInstance) {
            inst.finish(Function::FreeInstance, Err(refusal));
            return;
        }
        // SAFETY: the component was made by Box::into_raw in instantiate and is freed once.
        drop(unsafe { Box::from_raw(instance) });
    }));
}

/// # Safety
/// FMI 2.0 contract of `fmi2SetDebugLogging`.
pub unsafe fn set_debug_logging<I: Engine>(
    c: *mut std::ffi::c_void,
    logging_on: bool,
    n_categories: usize,
    categories: *const *const c_char,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::SetDebugLogging, |inst| {
            let pointers = slice_counted(categories, n_categories, "categories[]", "nCategories")?;
            // Grown as the names are read, not reserved for nCategories: a count no array
            // holds must not make the layer allocate for it (a failed allocation aborts the
            // process); the first name that is not one refuses the call.
            let mut names = Vec::new();
            for (i, &p) in pointers.iter().enumerate() {
                names.push(text(p, &format!("categories[{i}]")).map_err(Refusal::Error)?);
            }
            inst.engine().set_debug_logging(logging_on, &names)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SetupExperiment`.
pub unsafe fn setup_experiment<M: Model>(
    c: Component,
    tolerance_defined: Boolean,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: Boolean,
    stop_time: f64,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::SetupExperiment, |inst| {
            inst.setup_experiment(
                (tolerance_defined != FALSE).then_some(tolerance),
                start_time,
                (stop_time_defined != FALSE).then_some(stop_time),
            )
        })
    }
}

macro_rules! simple {
    ($(#[$doc:meta])* $name:ident, $function:ident, $method:ident) => {
        $(#[$doc])*
        /// # Safety
        /// `c` is NULL or a live component of this library.
        pub unsafe fn $name<M: Model>(c: Component) -> Status {
            // SAFETY: forwarded contract.
            unsafe { call::<M>(c, Function::$function, |inst| inst.$method()) }
        }
    };
}
simple!(
    enter_initialization_mode,
    EnterInitializationMode,
    enter_initialization_mode
);
simple!(
    exit_initialization_mode,
    ExitInitializationMode,
    exit_initialization_mode
);
simple!(terminate, Terminate, terminate);
simple!(reset, Reset, reset);

/// # Safety
/// FMI 2.0 contract of `fmi2GetReal`.
pub unsafe fn get_real<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *mut f64,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::GetReal, nvr, |inst| {
            inst.get(
                Function::GetReal,
                slice(vr, nvr, "vr[]")?,
                slice_mut(value, nvr, "value[]")?,
            )
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2GetInteger`.
pub unsafe fn get_integer<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *mut c_int,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::GetInteger, nvr, |inst| {
            inst.get(
                Function::GetInteger,
                slice(vr, nvr, "vr[]")?,
                slice_mut(value, nvr, "value[]")?,
            )
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2GetBoolean`.
pub unsafe fn get_boolean<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *mut Boolean,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::GetBoolean, nvr, |inst| {
            let vrs = slice(vr, nvr, "vr[]")?;
            let out = slice_mut(value, nvr, "value[]")?;
            let mut values = vec![false; nvr];
            let status = inst.get(Function::GetBoolean, vrs, &mut values)?;
            for (o, v) in out.iter_mut().zip(values) {
                *o = if v { TRUE } else { FALSE };
            }
            Ok(status)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2GetString`.
pub unsafe fn get_string<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *mut *const c_char,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::GetString, nvr, |inst| {
            let vrs = slice(vr, nvr, "vr[]")?;
            let out = slice_mut(value, nvr, "value[]")?;
            let pointers = inst.get_strings(vrs)?;
            out.copy_from_slice(&pointers);
            Ok(Status::Ok)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SetReal`.
pub unsafe fn set_real<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *const f64,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::SetReal, nvr, |inst| {
            inst.set(
                Function::SetReal,
                slice(vr, nvr, "vr[]")?,
                slice(value, nvr, "value[]")?,
            )
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SetInteger`.
pub unsafe fn set_integer<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *const c_int,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::SetInteger, nvr, |inst| {
            inst.set(
                Function::SetInteger,
                slice(vr, nvr, "vr[]")?,
                slice(value, nvr, "value[]")?,
            )
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SetBoolean`.
pub unsafe fn set_boolean<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *const Boolean,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::SetBoolean, nvr, |inst| {
            let values: Vec<bool> = slice(value, nvr, "value[]")?
                .iter()
                .map(|&b| b != FALSE)
                .collect();
            inst.set(Function::SetBoolean, slice(vr, nvr, "vr[]")?, &values)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SetString`.
pub unsafe fn set_string<M: Model>(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *const *const c_char,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_values::<M>(c, Function::SetString, nvr, |inst| {
            let values = strings(slice(value, nvr, "value[]")?, "value")?;
            inst.set(Function::SetString, slice(vr, nvr, "vr[]")?, &values)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2GetFMUstate`.
pub unsafe fn get_fmu_state<I: Engine>(c: *mut std::ffi::c_void, state: *mut FmuState) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::GetFmuState, |inst| {
            let state = out(state, "FMUstate")?;
            let slot = *state as *mut Snapshot<I::Model>;
            *state = inst.engine().get_fmu_state(slot)? as FmuState;
            Ok(Status::Ok)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SetFMUstate`.
pub unsafe fn set_fmu_state<I: Engine>(c: *mut std::ffi::c_void, state: FmuState) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::SetFmuState, |inst| {
            inst.engine()
                .set_fmu_state(state as *mut Snapshot<I::Model>)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2FreeFMUstate`.
pub unsafe fn free_fmu_state<I: Engine>(c: *mut std::ffi::c_void, state: *mut FmuState) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::FreeFmuState, |inst| {
            let state = out(state, "FMUstate")?;
            let status = inst
                .engine()
                .free_fmu_state(*state as *mut Snapshot<I::Model>)?;
            *state = ptr::null_mut();
            Ok(status)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SerializedFMUstateSize`.
pub unsafe fn serialized_fmu_state_size<I: Engine>(
    c: *mut std::ffi::c_void,
    state: FmuState,
    size: *mut usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::SerializedFmuStateSize, |inst| {
            let size = out(size, "size")?;
            *size = inst
                .engine()
                .serialized_size(state as *mut Snapshot<I::Model>)?;
            Ok(Status::Ok)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2SerializeFMUstate`.
pub unsafe fn serialize_fmu_state<I: Engine>(
    c: *mut std::ffi::c_void,
    state: FmuState,
    bytes: *mut c_char,
    size: usize,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::SerializeFmuState, |inst| {
            let buffer = slice_mut(bytes as *mut u8, size, "serializedState")?;
            inst.engine()
                .serialize(state as *mut Snapshot<I::Model>, buffer)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2DeSerializeFMUstate`.
pub unsafe fn deserialize_fmu_state<I: Engine>(
    c: *mut std::ffi::c_void,
    bytes: *const c_char,
    size: usize,
    state: *mut FmuState,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::DeSerializeFmuState, |inst| {
            let state = out(state, "FMUstate")?;
            let data = slice(bytes as *const u8, size, "serializedState")?;
            *state = inst
                .engine()
                .deserialize(data, *state as *mut Snapshot<I::Model>)?
                as FmuState;
            Ok(Status::Ok)
        })
    }
}

/// # Safety
/// `c` is NULL or a live component of this library.
pub unsafe fn get_directional_derivative<I: Engine>(c: *mut std::ffi::c_void) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call_on::<I>(c, Function::GetDirectionalDerivative, |inst| {
            inst.engine().unsupported(
                Function::GetDirectionalDerivative,
                "providesDirectionalDerivative=\"false\"",
            )
        })
    }
}

/// # Safety
/// `c` is NULL or a live component of this library.
pub unsafe fn set_real_input_derivatives<M: Model>(c: Component) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::SetRealInputDerivatives, |inst| {
            inst.unsupported(
                Function::SetRealInputDerivatives,
                "canInterpolateInputs=\"false\"",
            )
        })
    }
}

/// # Safety
/// `c` is NULL or a live component of this library.
pub unsafe fn get_real_output_derivatives<M: Model>(c: Component) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::GetRealOutputDerivatives, |inst| {
            inst.unsupported(
                Function::GetRealOutputDerivatives,
                "maxOutputDerivativeOrder=\"0\"",
            )
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2DoStep`.
pub unsafe fn do_step<M: Model>(
    c: Component,
    current: f64,
    step: f64,
    _no_set_prior: Boolean,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe { call::<M>(c, Function::DoStep, |inst| inst.do_step(current, step)) }
}

/// # Safety
/// `c` is NULL or a live component of this library.
pub unsafe fn cancel_step<M: Model>(c: Component) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::CancelStep, |inst| {
            inst.allowed(Function::CancelStep)?;
            Ok(Status::Ok)
        })
    }
}

/// # Safety
/// `c` is NULL or a live component of this library.
pub unsafe fn get_status<M: Model>(c: Component, function: Function, kind: c_int) -> Status {
    // SAFETY: forwarded contract.
    unsafe { call::<M>(c, function, |inst| inst.status(function, kind)) }
}

/// # Safety
/// FMI 2.0 contract of `fmi2GetRealStatus`.
pub unsafe fn get_real_status<M: Model>(c: Component, kind: c_int, value: *mut f64) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::GetRealStatus, |inst| {
            let value = out(value, "value")?;
            *value = inst.real_status(kind)?;
            Ok(Status::Ok)
        })
    }
}

/// # Safety
/// FMI 2.0 contract of `fmi2GetBooleanStatus`.
pub unsafe fn get_boolean_status<M: Model>(
    c: Component,
    kind: c_int,
    value: *mut Boolean,
) -> Status {
    // SAFETY: forwarded contract.
    unsafe {
        call::<M>(c, Function::GetBooleanStatus, |inst| {
            let value = out(value, "value")?;
            *value = if inst.boolean_status(kind)? {
                TRUE
            } else {
                FALSE
            };
            Ok(Status::Ok)
        })
    }
}

/// Exports the 34 functions of FMI 2.0 for Co-Simulation for one model type. Use once per
/// shared library: `fmi2::export_fmu!(MyModel);`
#[macro_export]
macro_rules! export_fmu {
    ($model:ty) => {
        mod fmi2_exports {
            #![allow(non_snake_case, clippy::missing_safety_doc)]
            use super::*;
            use std::ffi::{c_char, c_int};
            use $crate::ffi;
            use $crate::types::*;
            use $crate::Function;
            type M = $model;

            // SAFETY (all functions below): they are the C ABI entry points. The host keeps
            // the FMI 2.0 calling contract; each forwards its arguments unchanged to the
            // generic implementation in `fmi2::ffi`, which checks what can be checked.

            #[no_mangle]
            pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
                ffi::get_types_platform()
            }
            #[no_mangle]
            pub extern "C" fn fmi2GetVersion() -> *const c_char {
                ffi::get_version()
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetDebugLogging(
                c: Component,
                on: Boolean,
                n: usize,
                cats: *const *const c_char,
            ) -> Status {
                unsafe { ffi::set_debug_logging::<$crate::Instance<M>>(c, on != FALSE, n, cats) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Instantiate(
                name: *const c_char,
                kind: c_int,
                guid: *const c_char,
                resources: *const c_char,
                functions: *const CallbackFunctions,
                visible: Boolean,
                logging_on: Boolean,
            ) -> Component {
                unsafe {
                    ffi::instantiate::<M>(
                        name, kind, guid, resources, functions, visible, logging_on,
                    )
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
                unsafe { ffi::free_instance::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetupExperiment(
                c: Component,
                tol_defined: Boolean,
                tol: f64,
                start: f64,
                stop_defined: Boolean,
                stop: f64,
            ) -> Status {
                unsafe {
                    ffi::setup_experiment::<M>(c, tol_defined, tol, start, stop_defined, stop)
                }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Component) -> Status {
                unsafe { ffi::enter_initialization_mode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Component) -> Status {
                unsafe { ffi::exit_initialization_mode::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Terminate(c: Component) -> Status {
                unsafe { ffi::terminate::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Reset(c: Component) -> Status {
                unsafe { ffi::reset::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetReal(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *mut f64,
            ) -> Status {
                unsafe { ffi::get_real::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetInteger(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *mut c_int,
            ) -> Status {
                unsafe { ffi::get_integer::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBoolean(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *mut Boolean,
            ) -> Status {
                unsafe { ffi::get_boolean::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetString(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *mut *const c_char,
            ) -> Status {
                unsafe { ffi::get_string::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetReal(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *const f64,
            ) -> Status {
                unsafe { ffi::set_real::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetInteger(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *const c_int,
            ) -> Status {
                unsafe { ffi::set_integer::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetBoolean(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *const Boolean,
            ) -> Status {
                unsafe { ffi::set_boolean::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetString(
                c: Component,
                vr: *const u32,
                n: usize,
                v: *const *const c_char,
            ) -> Status {
                unsafe { ffi::set_string::<M>(c, vr, n, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetFMUstate(c: Component, s: *mut FmuState) -> Status {
                unsafe { ffi::get_fmu_state::<$crate::Instance<M>>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetFMUstate(c: Component, s: FmuState) -> Status {
                unsafe { ffi::set_fmu_state::<$crate::Instance<M>>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2FreeFMUstate(c: Component, s: *mut FmuState) -> Status {
                unsafe { ffi::free_fmu_state::<$crate::Instance<M>>(c, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
                c: Component,
                s: FmuState,
                size: *mut usize,
            ) -> Status {
                unsafe { ffi::serialized_fmu_state_size::<$crate::Instance<M>>(c, s, size) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializeFMUstate(
                c: Component,
                s: FmuState,
                bytes: *mut c_char,
                size: usize,
            ) -> Status {
                unsafe { ffi::serialize_fmu_state::<$crate::Instance<M>>(c, s, bytes, size) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
                c: Component,
                bytes: *const c_char,
                size: usize,
                s: *mut FmuState,
            ) -> Status {
                unsafe { ffi::deserialize_fmu_state::<$crate::Instance<M>>(c, bytes, size, s) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
                c: Component,
                _unknowns: *const u32,
                _n_unknowns: usize,
                _knowns: *const u32,
                _n_knowns: usize,
                _dv_known: *const f64,
                _dv_unknown: *mut f64,
            ) -> Status {
                unsafe { ffi::get_directional_derivative::<$crate::Instance<M>>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
                c: Component,
                _vr: *const u32,
                _n: usize,
                _order: *const c_int,
                _v: *const f64,
            ) -> Status {
                unsafe { ffi::set_real_input_derivatives::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
                c: Component,
                _vr: *const u32,
                _n: usize,
                _order: *const c_int,
                _v: *mut f64,
            ) -> Status {
                unsafe { ffi::get_real_output_derivatives::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2DoStep(
                c: Component,
                t: f64,
                h: f64,
                no_prior: Boolean,
            ) -> Status {
                unsafe { ffi::do_step::<M>(c, t, h, no_prior) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2CancelStep(c: Component) -> Status {
                unsafe { ffi::cancel_step::<M>(c) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetStatus(
                c: Component,
                kind: c_int,
                _v: *mut c_int,
            ) -> Status {
                unsafe { ffi::get_status::<M>(c, Function::GetStatus, kind) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetRealStatus(
                c: Component,
                kind: c_int,
                v: *mut f64,
            ) -> Status {
                unsafe { ffi::get_real_status::<M>(c, kind, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetIntegerStatus(
                c: Component,
                kind: c_int,
                _v: *mut c_int,
            ) -> Status {
                unsafe { ffi::get_status::<M>(c, Function::GetIntegerStatus, kind) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBooleanStatus(
                c: Component,
                kind: c_int,
                v: *mut Boolean,
            ) -> Status {
                unsafe { ffi::get_boolean_status::<M>(c, kind, v) }
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetStringStatus(
                c: Component,
                kind: c_int,
                _v: *mut *const c_char,
            ) -> Status {
                unsafe { ffi::get_status::<M>(c, Function::GetStringStatus, kind) }
            }
        }
    };
}
