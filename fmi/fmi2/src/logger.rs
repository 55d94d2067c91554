//! Messages to the host's logger callback (`fmi2CallbackLogger` or FMI 3.0's
//! `fmi3LogMessageCallback`), filtered by the log categories that `fmi2SetDebugLogging` /
//! `fmi3SetDebugLogging` switched on.

use crate::types::{CallbackLogger, ComponentEnvironment, Status};
use std::ffi::{c_char, c_int, c_void, CString};

/// `fmi3LogMessageCallback` (FMI 3.0, section 2.3.1): not variadic, no instance name.
pub type LogMessageCallback =
    unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);

/// Where the messages go: the host's callback of either standard and the environment
/// pointer it was given with it.
#[derive(Clone, Copy)]
pub enum Sink {
    Fmi2(Option<CallbackLogger>, ComponentEnvironment),
    Fmi3(Option<LogMessageCallback>, *mut c_void),
}

/// Categories every FMU declares, in this order, before its own: the name, and the status
/// whose messages it holds or, for the others, the description. The descriptions of the
/// status categories name the status in the standard's words ([`layer_category_description`]).
pub const LAYER_CATEGORIES: [(&str, Category); 6] = [
    (
        "logEvents",
        Category::Other("Model events and information messages"),
    ),
    ("logStatusWarning", Category::Status("Warning")),
    ("logStatusDiscard", Category::Status("Discard")),
    ("logStatusError", Category::Status("Error")),
    ("logStatusFatal", Category::Status("Fatal")),
    ("logAll", Category::Other("All messages")),
];

/// What a layer category holds.
#[derive(Clone, Copy, Debug)]
pub enum Category {
    /// The messages of this status.
    Status(&'static str),
    /// Described as given.
    Other(&'static str),
}

/// The description of a layer category for a standard whose status names begin with
/// `status_prefix` ("fmi2", "fmi3").
pub fn layer_category_description(category: Category, status_prefix: &str) -> String {
    match category {
        Category::Status(status) => format!("Messages with status {status_prefix}{status}"),
        Category::Other(text) => text.to_string(),
    }
}
const EVENTS: usize = 0;
const WARNING: usize = 1;
const DISCARD: usize = 2;
const ERROR: usize = 3;
const FATAL: usize = 4;
const ALL: usize = 5;

#[derive(Clone)]
pub struct Logger {
    sink: Sink,
    instance_name: CString,
    categories: Vec<&'static str>,
    enabled: Vec<bool>,
}

impl Logger {
    /// Errors and fatal errors are always reported (the standard expects the master to show
    /// them); the other categories follow `logging_on`.
    pub fn new(
        callback: Option<CallbackLogger>,
        environment: ComponentEnvironment,
        instance_name: &str,
        model_categories: &[(&'static str, &'static str)],
        logging_on: bool,
    ) -> Self {
        Self::to_sink(
            Sink::Fmi2(callback, environment),
            instance_name,
            model_categories,
            logging_on,
        )
    }

    pub fn to_sink(
        sink: Sink,
        instance_name: &str,
        model_categories: &[(&'static str, &'static str)],
        logging_on: bool,
    ) -> Self {
        let categories: Vec<&'static str> = LAYER_CATEGORIES
            .iter()
            .map(|(n, _)| *n)
            .chain(model_categories.iter().map(|(n, _)| *n))
            .collect();
        let mut logger = Self {
            sink,
            instance_name: CString::new(instance_name.replace('\0', "?"))
                .expect("no interior NUL after replace"),
            enabled: vec![false; categories.len()],
            categories,
        };
        logger.set_all(logging_on);
        logger
    }

    /// Every category but logAll, which is only switched by name: then switching off one
    /// category after `loggingOn = true` silences it.
    fn set_all(&mut self, on: bool) {
        for (i, e) in self.enabled.iter_mut().enumerate() {
            *e = i != ALL && (on || i == ERROR || i == FATAL);
        }
    }

    pub fn enabled(&self) -> &[bool] {
        &self.enabled
    }

    pub fn restore_enabled(&mut self, enabled: &[bool]) {
        self.enabled.copy_from_slice(enabled);
    }

    /// `fmi2SetDebugLogging`: with no categories, `on` applies to all of them (errors stay
    /// on); otherwise to the named ones. An unknown name refuses the whole call.
    pub fn set_debug_logging(&mut self, on: bool, names: &[&str]) -> Result<(), String> {
        if names.is_empty() {
            self.set_all(on);
            return Ok(());
        }
        let mut indices = Vec::with_capacity(names.len());
        for name in names {
            let i = self
                .categories
                .iter()
                .position(|c| c == name)
                .ok_or_else(|| {
                    format!(
                        "unknown log category '{name}' (declared: {})",
                        self.categories.join(", ")
                    )
                })?;
            indices.push(i);
        }
        for i in indices {
            self.enabled[i] = on;
        }
        Ok(())
    }

    fn category_index(&self, name: &str) -> usize {
        self.categories
            .iter()
            .position(|c| *c == name)
            .unwrap_or(EVENTS)
    }

    /// Sends `message` if its category (or logAll) is on. The message is passed as the
    /// argument of a `"%s"` format, so a `%` in it is printed, not interpreted.
    pub fn log(&self, status: Status, category: &str, message: &str) {
        let index = match status {
            Status::Warning => WARNING,
            Status::Discard => DISCARD,
            Status::Error => ERROR,
            Status::Fatal => FATAL,
            Status::Ok | Status::Pending => self.category_index(category),
        };
        if !(self.enabled[index] || self.enabled[ALL]) {
            return;
        }
        if matches!(self.sink, Sink::Fmi2(None, _) | Sink::Fmi3(None, _)) {
            return;
        }
        let category = CString::new(self.categories[index]).expect("category names have no NUL");
        let text = CString::new(message.replace('\0', "?")).expect("no interior NUL after replace");
        match self.sink {
            Sink::Fmi2(Some(callback), environment) => {
                // SAFETY: the callback was handed to fmi2Instantiate for exactly this use;
                // every pointer is a valid NUL-terminated string that outlives the call, and
                // the format "%s" consumes exactly the one string argument passed.
                unsafe {
                    callback(
                        environment,
                        self.instance_name.as_ptr(),
                        status as c_int,
                        category.as_ptr(),
                        c"%s".as_ptr(),
                        text.as_ptr(),
                    );
                }
            }
            Sink::Fmi3(Some(callback), environment) => {
                // SAFETY: the callback was handed to fmi3InstantiateCoSimulation for exactly
                // this use; both strings are valid and NUL-terminated for the call. (FMI 3.0
                // has no fmi3Pending: the layer never logs with it.)
                unsafe {
                    callback(
                        environment,
                        status as c_int,
                        category.as_ptr(),
                        text.as_ptr(),
                    );
                }
            }
            Sink::Fmi2(None, _) | Sink::Fmi3(None, _) => {}
        }
    }
}

/// The handle a model logs through.
pub struct Log<'a> {
    pub(crate) logger: &'a Logger,
    /// Set while the layer computes the outputs of initialization mode: that computation is
    /// done again, for good, by `fmi2ExitInitializationMode`, whose messages are the ones
    /// the master sees (once).
    pub(crate) muted: bool,
}

impl Log<'_> {
    /// An information message in one of the model's categories (or logEvents).
    pub fn info(&self, category: &str, message: &str) {
        if !self.muted {
            self.logger.log(Status::Ok, category, message);
        }
    }

    pub fn warning(&self, message: &str) {
        if !self.muted {
            self.logger
                .log(Status::Warning, "logStatusWarning", message);
        }
    }
}
