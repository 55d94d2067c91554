//! A minimal FMI 3.0 Co-Simulation importer, the twin of the crate's FMI 2.0 one: loads
//! `binaries/x86_64-linux/<id>.so` with `dlopen` and calls the C API directly. It has what
//! the step-cost benchmark needs: instantiate, initialize, set Float64 and String values,
//! step, get Float64 values (arrays included: `nValues` counts elements, not variables).

use crate::Messages;
use libloading::{Library, Symbol};
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::Path;

pub type Instance = *mut c_void;

/// `fmi3LogMessageCallback`: not variadic in FMI 3.0, so it is written in Rust.
type LogMessage = unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);

/// Records a message in the [`Messages`] the instance environment points to.
///
/// # Safety
/// `env` points to a live [`Messages`]; `category` and `message` are NULL or valid
/// NUL-terminated strings.
unsafe extern "C" fn log_message(
    env: *mut c_void,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    let text = |p: *const c_char| {
        if p.is_null() {
            "<NULL>".to_string()
        } else {
            // SAFETY: a non-NULL pointer is a valid C string (the function's contract).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    // SAFETY: env is the boxed Messages of the Slave (the function's contract).
    let messages = unsafe { &*(env as *const Messages) };
    messages
        .0
        .lock()
        .expect("not poisoned")
        .push((status, text(category), text(message)));
}

macro_rules! api3 {
    ($($field:ident : $name:literal = fn($($arg:ty),*) $(-> $ret:ty)?;)*) => {
        struct Api { $($field: unsafe extern "C" fn($($arg),*) $(-> $ret)?,)* }
        impl Api {
            /// # Safety
            /// The library must export these symbols with the FMI 3.0 signatures.
            unsafe fn load(lib: &Library) -> Result<Self, String> {
                Ok(Self { $($field: {
                    // SAFETY: the FMI 3.0 standard fixes each symbol's signature.
                    let s: Symbol<unsafe extern "C" fn($($arg),*) $(-> $ret)?> = unsafe { lib.get($name) }
                        .map_err(|e| format!("missing symbol {}: {e}", String::from_utf8_lossy($name)))?;
                    *s
                },)* })
            }
        }
    };
}

api3! {
    instantiate: b"fmi3InstantiateCoSimulation" = fn(*const c_char, *const c_char, *const c_char, bool, bool, bool, bool, *const u32, usize, *mut c_void, Option<LogMessage>, *const c_void) -> Instance;
    free_instance: b"fmi3FreeInstance" = fn(Instance);
    enter_init: b"fmi3EnterInitializationMode" = fn(Instance, bool, f64, f64, bool, f64) -> c_int;
    exit_init: b"fmi3ExitInitializationMode" = fn(Instance) -> c_int;
    terminate: b"fmi3Terminate" = fn(Instance) -> c_int;
    get_float64: b"fmi3GetFloat64" = fn(Instance, *const u32, usize, *mut f64, usize) -> c_int;
    set_float64: b"fmi3SetFloat64" = fn(Instance, *const u32, usize, *const f64, usize) -> c_int;
    set_string: b"fmi3SetString" = fn(Instance, *const u32, usize, *const *const c_char, usize) -> c_int;
    do_step: b"fmi3DoStep" = fn(Instance, f64, f64, bool, *mut bool, *mut bool, *mut bool, *mut f64) -> c_int;
}

/// A loaded FMI 3.0 FMU binary.
pub struct Fmu {
    api: Api,
    _lib: Library,
}

/// One Co-Simulation instance; freed on drop.
pub struct Slave<'a> {
    fmu: &'a Fmu,
    c: Instance,
    pub messages: Box<Messages>,
}

fn check(slave: &Slave<'_>, function: &str, status: c_int) -> Result<(), String> {
    if status == 0 {
        Ok(())
    } else {
        let log = slave.messages.0.lock().expect("not poisoned");
        Err(format!(
            "{function} returned status {status}; logged: {:?}",
            *log
        ))
    }
}

impl Fmu {
    /// Loads the shared library of an extracted FMU (`binaries/x86_64-linux/<id>.so`).
    pub fn load(library: &Path) -> Result<Self, String> {
        let lib = crate::open(library)?;
        // SAFETY: an FMI 3.0 library exports these symbols with the standard's signatures.
        let api = unsafe { Api::load(&lib) }?;
        Ok(Self { api, _lib: lib })
    }

    /// `fmi3InstantiateCoSimulation` without event mode, early return or intermediate
    /// updates. `resource_path` is the resources folder as a path (FMI 3.0 passes no URI).
    pub fn instantiate(
        &self,
        name: &str,
        token: &str,
        resource_path: &str,
        logging_on: bool,
    ) -> Result<Slave<'_>, String> {
        let messages = Box::<Messages>::default();
        let (name_c, token_c, path_c) = (
            CString::new(name).map_err(|e| e.to_string())?,
            CString::new(token).map_err(|e| e.to_string())?,
            CString::new(resource_path).map_err(|e| e.to_string())?,
        );
        // SAFETY: valid strings; the environment (boxed in the Slave) outlives the instance;
        // no intermediate variables (NULL, 0) and no intermediate-update callback (NULL).
        let c = unsafe {
            (self.api.instantiate)(
                name_c.as_ptr(),
                token_c.as_ptr(),
                path_c.as_ptr(),
                false,
                logging_on,
                false,
                false,
                std::ptr::null(),
                0,
                &*messages as *const Messages as *mut c_void,
                Some(log_message),
                std::ptr::null(),
            )
        };
        if c.is_null() {
            let log = messages.0.lock().expect("not poisoned");
            return Err(format!(
                "fmi3InstantiateCoSimulation returned NULL: {:?}",
                *log
            ));
        }
        Ok(Slave {
            fmu: self,
            c,
            messages,
        })
    }
}

impl Slave<'_> {
    /// `fmi3EnterInitializationMode` (no tolerance) and `fmi3ExitInitializationMode`.
    pub fn initialize(&mut self, start: f64, stop: Option<f64>) -> Result<(), String> {
        let api = &self.fmu.api;
        // SAFETY: a live instance; plain values.
        let status = unsafe {
            (api.enter_init)(
                self.c,
                false,
                0.0,
                start,
                stop.is_some(),
                stop.unwrap_or(0.0),
            )
        };
        check(self, "fmi3EnterInitializationMode", status)?;
        // SAFETY: a live instance.
        let status = unsafe { (api.exit_init)(self.c) };
        check(self, "fmi3ExitInitializationMode", status)
    }

    /// `fmi3SetFloat64` of `vrs`, whose elements are `values` (in order, all of them).
    pub fn set_float64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), String> {
        // SAFETY: vrs has vrs.len() and values values.len() elements.
        let status = unsafe {
            (self.fmu.api.set_float64)(
                self.c,
                vrs.as_ptr(),
                vrs.len(),
                values.as_ptr(),
                values.len(),
            )
        };
        check(self, "fmi3SetFloat64", status)
    }

    /// `fmi3SetString` of scalar String variables.
    pub fn set_string(&mut self, vrs: &[u32], values: &[&str]) -> Result<(), String> {
        let owned: Vec<CString> = values
            .iter()
            .map(|v| CString::new(*v).map_err(|e| format!("fmi3SetString: {e}")))
            .collect::<Result<_, _>>()?;
        let pointers: Vec<*const c_char> = owned.iter().map(|v| v.as_ptr()).collect();
        // SAFETY: vrs has vrs.len() and pointers pointers.len() elements; the strings
        // outlive the call.
        let status = unsafe {
            (self.fmu.api.set_string)(
                self.c,
                vrs.as_ptr(),
                vrs.len(),
                pointers.as_ptr(),
                pointers.len(),
            )
        };
        check(self, "fmi3SetString", status)
    }

    /// `fmi3GetFloat64` of `vrs` into `values`, which holds all their elements.
    pub fn get_float64(&mut self, vrs: &[u32], values: &mut [f64]) -> Result<(), String> {
        // SAFETY: vrs has vrs.len() and values values.len() elements.
        let status = unsafe {
            (self.fmu.api.get_float64)(
                self.c,
                vrs.as_ptr(),
                vrs.len(),
                values.as_mut_ptr(),
                values.len(),
            )
        };
        check(self, "fmi3GetFloat64", status)
    }

    /// `fmi3DoStep` from `t` by `h`; an early return or a request to terminate is an error.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        let (mut event, mut terminate, mut early, mut last) = (false, false, false, 0.0);
        // SAFETY: a live instance; the out-pointers point to locals.
        let status = unsafe {
            (self.fmu.api.do_step)(
                self.c,
                t,
                h,
                true,
                &mut event,
                &mut terminate,
                &mut early,
                &mut last,
            )
        };
        check(self, "fmi3DoStep", status)?;
        if terminate || early {
            return Err(format!(
                "fmi3DoStep(t = {t}, h = {h}): terminateSimulation = {terminate}, earlyReturn = {early}, lastSuccessfulTime = {last}"
            ));
        }
        Ok(())
    }

    pub fn terminate(&mut self) -> Result<(), String> {
        // SAFETY: a live instance.
        let status = unsafe { (self.fmu.api.terminate)(self.c) };
        check(self, "fmi3Terminate", status)
    }
}

impl Drop for Slave<'_> {
    fn drop(&mut self) {
        // SAFETY: the instance is live and freed exactly once.
        unsafe { (self.fmu.api.free_instance)(self.c) }
    }
}

/// Reads `instantiationToken="..."` from an extracted FMU's modelDescription.xml.
pub fn read_instantiation_token(model_description: &Path) -> Result<String, String> {
    let xml = std::fs::read_to_string(model_description)
        .map_err(|e| format!("{}: {e}", model_description.display()))?;
    let key = "instantiationToken=\"";
    let start = xml.find(key).ok_or("no instantiationToken attribute")? + key.len();
    let end = xml[start..]
        .find('"')
        .ok_or("unterminated instantiationToken")?
        + start;
    Ok(xml[start..end].to_string())
}
