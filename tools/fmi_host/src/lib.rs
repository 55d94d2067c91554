//! A minimal FMI 2.0 Co-Simulation importer: loads an FMU's shared library with `dlopen`
//! and calls its C API directly. It exists so that the layer can be exercised without
//! Python: under valgrind, and as the baseline of the step-cost benchmark. The module
//! [`fmi3`] is the same for FMI 3.0 Co-Simulation.

pub mod fmi3;

use libloading::{Library, Symbol};
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::Path;
use std::sync::Mutex;

pub type Component = *mut c_void;
type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

#[repr(C)]
struct CallbackFunctions {
    logger: Option<Logger>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    component_environment: *mut c_void,
}

extern "C" {
    fn fmi_host_logger(
        env: *mut c_void,
        instance: *const c_char,
        status: c_int,
        category: *const c_char,
        format: *const c_char,
        ...
    );
}

unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: calloc has no preconditions.
    unsafe { libc_calloc(n, size) }
}

unsafe extern "C" fn free(p: *mut c_void) {
    // SAFETY: p came from calloc above or is NULL.
    unsafe { libc_free(p) }
}

extern "C" {
    #[link_name = "calloc"]
    fn libc_calloc(n: usize, size: usize) -> *mut c_void;
    #[link_name = "free"]
    fn libc_free(p: *mut c_void);
}

/// Messages an instance logged: (status, category, text).
#[derive(Default)]
pub struct Messages(pub Mutex<Vec<(i32, String, String)>>);

/// Receives messages from the C logger.
///
/// # Safety
/// Called only by `fmi_host_logger` with `env` pointing to a live [`Messages`] and valid
/// NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn fmi_host_record(
    env: *mut c_void,
    _instance: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: see the function's contract.
    let (messages, category, message) = unsafe {
        (
            &*(env as *const Messages),
            CStr::from_ptr(category).to_string_lossy().into_owned(),
            CStr::from_ptr(message).to_string_lossy().into_owned(),
        )
    };
    messages
        .0
        .lock()
        .expect("not poisoned")
        .push((status, category, message));
}

macro_rules! api {
    ($($field:ident : $name:literal = fn($($arg:ty),*) $(-> $ret:ty)?;)*) => {
        struct Api { $($field: unsafe extern "C" fn($($arg),*) $(-> $ret)?,)* }
        impl Api {
            /// # Safety
            /// The library must export these symbols with the FMI 2.0 signatures.
            unsafe fn load(lib: &Library) -> Result<Self, String> {
                Ok(Self { $($field: {
                    // SAFETY: the FMI 2.0 standard fixes each symbol's signature.
                    let s: Symbol<unsafe extern "C" fn($($arg),*) $(-> $ret)?> = unsafe { lib.get($name) }
                        .map_err(|e| format!("missing symbol {}: {e}", String::from_utf8_lossy($name)))?;
                    *s
                },)* })
            }
        }
    };
}

api! {
    instantiate: b"fmi2Instantiate" = fn(*const c_char, c_int, *const c_char, *const c_char, *const CallbackFunctions, c_int, c_int) -> Component;
    free_instance: b"fmi2FreeInstance" = fn(Component);
    setup_experiment: b"fmi2SetupExperiment" = fn(Component, c_int, f64, f64, c_int, f64) -> c_int;
    enter_init: b"fmi2EnterInitializationMode" = fn(Component) -> c_int;
    exit_init: b"fmi2ExitInitializationMode" = fn(Component) -> c_int;
    terminate: b"fmi2Terminate" = fn(Component) -> c_int;
    get_real: b"fmi2GetReal" = fn(Component, *const u32, usize, *mut f64) -> c_int;
    set_real: b"fmi2SetReal" = fn(Component, *const u32, usize, *const f64) -> c_int;
    set_string: b"fmi2SetString" = fn(Component, *const u32, usize, *const *const c_char) -> c_int;
    do_step: b"fmi2DoStep" = fn(Component, f64, f64, c_int) -> c_int;
    get_state: b"fmi2GetFMUstate" = fn(Component, *mut *mut c_void) -> c_int;
    set_state: b"fmi2SetFMUstate" = fn(Component, *mut c_void) -> c_int;
    free_state: b"fmi2FreeFMUstate" = fn(Component, *mut *mut c_void) -> c_int;
    state_size: b"fmi2SerializedFMUstateSize" = fn(Component, *mut c_void, *mut usize) -> c_int;
    serialize: b"fmi2SerializeFMUstate" = fn(Component, *mut c_void, *mut c_char, usize) -> c_int;
    deserialize: b"fmi2DeSerializeFMUstate" = fn(Component, *const c_char, usize, *mut *mut c_void) -> c_int;
}

/// A loaded FMU binary.
pub struct Fmu {
    api: Api,
    _lib: Library,
}

/// One instance; freed on drop.
pub struct Slave<'a> {
    fmu: &'a Fmu,
    c: Component,
    pub messages: Box<Messages>,
    _callbacks: Box<CallbackFunctions>,
}

fn check(function: &str, status: c_int) -> Result<(), String> {
    if status == 0 {
        Ok(())
    } else {
        Err(format!("{function} returned status {status}"))
    }
}

/// The FMU's shared library, opened (for either standard's API).
pub(crate) fn open(library: &Path) -> Result<Library, String> {
    // SAFETY: loading runs the library's initialisers; an FMU binary has no others than the
    // Rust runtime's.
    unsafe { Library::new(library) }.map_err(|e| format!("{}: {e}", library.display()))
}

impl Fmu {
    /// Loads `binaries/linux64/<id>.so` of an extracted FMU.
    pub fn load(library: &Path) -> Result<Self, String> {
        let lib = open(library)?;
        // SAFETY: an FMI 2.0 library exports these symbols with the standard's signatures.
        let api = unsafe { Api::load(&lib) }?;
        Ok(Self { api, _lib: lib })
    }

    pub fn instantiate(
        &self,
        name: &str,
        guid: &str,
        resource_uri: &str,
        logging_on: bool,
    ) -> Result<Slave<'_>, String> {
        let messages = Box::<Messages>::default();
        let callbacks = Box::new(CallbackFunctions {
            logger: Some(fmi_host_logger),
            allocate_memory: Some(allocate),
            free_memory: Some(free),
            step_finished: None,
            component_environment: &*messages as *const Messages as *mut c_void,
        });
        let (name_c, guid_c, uri_c) = (
            CString::new(name).map_err(|e| e.to_string())?,
            CString::new(guid).map_err(|e| e.to_string())?,
            CString::new(resource_uri).map_err(|e| e.to_string())?,
        );
        // SAFETY: valid strings and callbacks that outlive the instance (boxed in the Slave).
        let c = unsafe {
            (self.api.instantiate)(
                name_c.as_ptr(),
                1,
                guid_c.as_ptr(),
                uri_c.as_ptr(),
                &*callbacks,
                0,
                logging_on as c_int,
            )
        };
        if c.is_null() {
            let log = messages.0.lock().expect("not poisoned");
            return Err(format!("fmi2Instantiate returned NULL: {:?}", *log));
        }
        Ok(Slave {
            fmu: self,
            c,
            messages,
            _callbacks: callbacks,
        })
    }
}

impl Slave<'_> {
    pub fn initialize(&mut self, start: f64, stop: Option<f64>) -> Result<(), String> {
        let api = &self.fmu.api;
        // SAFETY: a live instance; plain values.
        unsafe {
            check(
                "fmi2SetupExperiment",
                (api.setup_experiment)(
                    self.c,
                    0,
                    0.0,
                    start,
                    stop.is_some() as c_int,
                    stop.unwrap_or(0.0),
                ),
            )?;
            check("fmi2EnterInitializationMode", (api.enter_init)(self.c))?;
            check("fmi2ExitInitializationMode", (api.exit_init)(self.c))
        }
    }

    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), String> {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: both slices have vrs.len() elements.
        check("fmi2SetReal", unsafe {
            (self.fmu.api.set_real)(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr())
        })
    }

    pub fn set_string(&mut self, vrs: &[u32], values: &[&str]) -> Result<(), String> {
        assert_eq!(vrs.len(), values.len());
        let owned: Vec<std::ffi::CString> = values
            .iter()
            .map(|v| std::ffi::CString::new(*v).map_err(|e| format!("fmi2SetString: {e}")))
            .collect::<Result<_, _>>()?;
        let pointers: Vec<*const c_char> = owned.iter().map(|v| v.as_ptr()).collect();
        // SAFETY: both slices have vrs.len() elements; the strings outlive the call.
        check("fmi2SetString", unsafe {
            (self.fmu.api.set_string)(self.c, vrs.as_ptr(), vrs.len(), pointers.as_ptr())
        })
    }

    pub fn get_real(&mut self, vrs: &[u32], values: &mut [f64]) -> Result<(), String> {
        assert_eq!(vrs.len(), values.len());
        // SAFETY: both slices have vrs.len() elements.
        check("fmi2GetReal", unsafe {
            (self.fmu.api.get_real)(self.c, vrs.as_ptr(), vrs.len(), values.as_mut_ptr())
        })
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        // SAFETY: a live instance; plain values.
        check("fmi2DoStep", unsafe {
            (self.fmu.api.do_step)(self.c, t, h, 1)
        })
    }

    /// Saves the state, serializes it and restores it through a deserialized copy: the
    /// whole FMU-state API in one call.
    pub fn save_serialize_restore(&mut self) -> Result<usize, String> {
        let api = &self.fmu.api;
        let mut state: *mut c_void = std::ptr::null_mut();
        let mut copy: *mut c_void = std::ptr::null_mut();
        let mut size = 0usize;
        // SAFETY: a live instance; out-pointers to locals; the buffer has `size` bytes.
        unsafe {
            check("fmi2GetFMUstate", (api.get_state)(self.c, &mut state))?;
            check(
                "fmi2SerializedFMUstateSize",
                (api.state_size)(self.c, state, &mut size),
            )?;
            let mut bytes = vec![0 as c_char; size];
            check(
                "fmi2SerializeFMUstate",
                (api.serialize)(self.c, state, bytes.as_mut_ptr(), size),
            )?;
            check(
                "fmi2DeSerializeFMUstate",
                (api.deserialize)(self.c, bytes.as_ptr(), size, &mut copy),
            )?;
            check("fmi2SetFMUstate", (api.set_state)(self.c, copy))?;
            check("fmi2FreeFMUstate", (api.free_state)(self.c, &mut state))?;
            check("fmi2FreeFMUstate", (api.free_state)(self.c, &mut copy))?;
        }
        Ok(size)
    }

    pub fn terminate(&mut self) -> Result<(), String> {
        // SAFETY: a live instance.
        check("fmi2Terminate", unsafe { (self.fmu.api.terminate)(self.c) })
    }
}

impl Drop for Slave<'_> {
    fn drop(&mut self) {
        // SAFETY: the instance is live and freed exactly once.
        unsafe { (self.fmu.api.free_instance)(self.c) }
    }
}

/// Reads `guid="..."` from an extracted FMU's modelDescription.xml.
pub fn read_guid(model_description: &Path) -> Result<String, String> {
    let xml = std::fs::read_to_string(model_description)
        .map_err(|e| format!("{}: {e}", model_description.display()))?;
    let start = xml.find("guid=\"").ok_or("no guid attribute")? + 6;
    let end = xml[start..].find('"').ok_or("unterminated guid")? + start;
    Ok(xml[start..end].to_string())
}

/// Value references of the named variables, read from the modelDescription.
pub fn value_references(model_description: &Path, names: &[String]) -> Result<Vec<u32>, String> {
    let xml = std::fs::read_to_string(model_description)
        .map_err(|e| format!("{}: {e}", model_description.display()))?;
    names
        .iter()
        .map(|name| {
            let key = format!("name=\"{name}\" valueReference=\"");
            let start = xml
                .find(&key)
                .ok_or_else(|| format!("no variable '{name}'"))?
                + key.len();
            let end = xml[start..]
                .find('"')
                .ok_or("unterminated valueReference")?
                + start;
            xml[start..end]
                .parse()
                .map_err(|e| format!("'{name}': {e}"))
        })
        .collect()
}
