//! An FMI 3.0 instance: the engine instance with the FMI 3.0 state table, and the array
//! view through which its gets and sets reach the table's scalars.

use crate::arrays::{Arrays, Kind, TIME};
use crate::state::Fmi3;
use fmi2::ffi::{Engine, Entered};
use fmi2::{Function, Instance, Model, Outcome, Refusal, Status};

pub type Inner<M> = Instance<M, Fmi3>;

pub struct Fmi3Instance<M: Model> {
    pub inner: Inner<M>,
    arrays: Arrays,
    /// The FMI 2.0 value references of the current call's elements, kept so that a call
    /// does not allocate for them.
    elements: Vec<u32>,
}

/// The FMI 3.0 value types that variables of these FMUs can have.
pub trait Value: fmi2::ScalarValue + Clone + Default {
    const KIND: Kind;
    /// `time` as this type, for Float64.
    fn time(t: f64) -> Option<Self>;
}

impl Value for f64 {
    const KIND: Kind = Kind::Float64;
    fn time(t: f64) -> Option<Self> {
        Some(t)
    }
}

macro_rules! not_time {
    ($t:ty, $kind:ident) => {
        impl Value for $t {
            const KIND: Kind = Kind::$kind;
            fn time(_: f64) -> Option<Self> {
                None
            }
        }
    };
}
not_time!(i32, Int32);
not_time!(bool, Boolean);
not_time!(String, String);

impl<M: Model> Fmi3Instance<M> {
    pub fn new(inner: Inner<M>) -> Result<Self, String> {
        let arrays = Arrays::of(inner.table())?;
        Ok(Self {
            inner,
            arrays,
            elements: Vec::new(),
        })
    }

    fn variable(&self, vr: u32) -> Outcome<&crate::arrays::ArrayVariable> {
        self.arrays.get(vr).ok_or_else(|| {
            Refusal::Error(format!(
                "unknown value reference {vr} (this FMU has 0..{})",
                self.arrays.variables.len() - 1
            ))
        })
    }

    /// Checks the value references of a get or set of `kind` and collects their elements:
    /// every reference known and of that type, and `n_values` the number of values they
    /// hold together (section 2.2.6.2: "nValues ... the total number of values"). Returns
    /// whether `time` is among them.
    fn resolve(&mut self, kind: Kind, vrs: &[u32], n_values: usize) -> Outcome<bool> {
        let mut elements = std::mem::take(&mut self.elements);
        elements.clear();
        let mut has_time = false;
        let mut count = 0usize;
        for &vr in vrs {
            let v = match self.variable(vr) {
                Ok(v) => v,
                Err(e) => {
                    self.elements = elements;
                    return Err(e);
                }
            };
            if v.kind != kind {
                let e = format!(
                    "value reference {vr} is '{}', a {} variable",
                    v.name,
                    v.kind.name()
                );
                self.elements = elements;
                return Err(Refusal::Error(e));
            }
            has_time |= v.is_time();
            count += v.len();
            elements.extend_from_slice(&v.elements);
        }
        self.elements = elements;
        if count != n_values {
            return Err(Refusal::Error(format!(
                "nValues = {n_values}, but the {} value references hold {count} values",
                vrs.len()
            )));
        }
        Ok(has_time)
    }

    /// `fmi3Get{Float64, Int32, Boolean, String}` into `out` (`nValues` long), after the
    /// state check; the values of an array in order.
    pub fn get<T: Value>(
        &mut self,
        function: Function,
        vrs: &[u32],
        out: &mut [T],
    ) -> Outcome<Status> {
        self.inner.allowed(function)?;
        let has_time = self.resolve(T::KIND, vrs, out.len())?;
        let elements = std::mem::take(&mut self.elements);
        let result = if has_time {
            self.get_with_time(vrs, &elements, out)
        } else {
            self.inner.get_checked(&elements, out)
        };
        self.elements = elements;
        result
    }

    fn get_with_time<T: Value>(
        &mut self,
        vrs: &[u32],
        elements: &[u32],
        out: &mut [T],
    ) -> Outcome<Status> {
        let mut values = vec![T::default(); elements.len()];
        let status = self.inner.get_checked(elements, &mut values)?;
        let time = T::time(self.inner.time()).expect("time is Float64");
        let mut from = values.into_iter();
        let mut at = 0;
        for &vr in vrs {
            let n = self.arrays.variables[vr as usize].len();
            for slot in &mut out[at..at + n] {
                *slot = if vr == TIME {
                    time.clone()
                } else {
                    from.next().expect("one value per element")
                };
            }
            at += n;
        }
        Ok(status)
    }

    /// `fmi3GetString`: the pointers stay valid until the next call.
    pub fn get_strings(
        &mut self,
        vrs: &[u32],
        n_values: usize,
    ) -> Outcome<Vec<*const std::ffi::c_char>> {
        self.inner.allowed(Function::GetString)?;
        self.resolve(Kind::String, vrs, n_values)?;
        let elements = std::mem::take(&mut self.elements);
        let result = self.inner.get_strings(&elements);
        self.elements = elements;
        result
    }

    /// `fmi3Set{Float64, Int32, Boolean, String}`: `values` (`nValues` long), arrays in order.
    pub fn set<T: Value>(
        &mut self,
        function: Function,
        vrs: &[u32],
        values: &[T],
    ) -> Outcome<Status> {
        self.inner.allowed(function)?;
        if self.resolve(T::KIND, vrs, values.len())? {
            return Err(Refusal::Error(
                "'time' (value reference 0) is the independent variable: the master sets it \
                 through fmi3EnterInitializationMode and fmi3DoStep"
                    .into(),
            ));
        }
        let elements = std::mem::take(&mut self.elements);
        let result = self.inner.set(function, &elements, values);
        self.elements = elements;
        result
    }

    /// A get or set of a type no variable has: allowed in the state, every value reference
    /// checked (so a known one is refused naming its variable and type), nothing moved.
    pub fn other_type(&mut self, function: Function, vrs: &[u32]) -> Outcome<Status> {
        self.inner.allowed(function)?;
        if let Some(&vr) = vrs.first() {
            let v = self.variable(vr)?;
            return Err(Refusal::Error(format!(
                "value reference {vr} is '{}', a {} variable",
                v.name,
                v.kind.name()
            )));
        }
        Ok(Status::Ok)
    }

    /// `fmi3DoStep`: the engine's step and the flags the standard asks for. No events, no
    /// early return: the FMU always reaches the end of the step or refuses it whole.
    pub fn do_step(&mut self, current: f64, step: f64) -> (Outcome<Status>, DoStepFlags) {
        let outcome = self.inner.do_step(current, step);
        let flags = DoStepFlags {
            event_handling_needed: false,
            terminate_simulation: matches!(outcome, Err(Refusal::Error(_))),
            early_return: false,
            last_successful_time: self.inner.last_successful_time(),
        };
        (outcome, flags)
    }
}

/// The output arguments of `fmi3DoStep`.
pub struct DoStepFlags {
    pub event_handling_needed: bool,
    pub terminate_simulation: bool,
    pub early_return: bool,
    pub last_successful_time: f64,
}

impl<M: Model> Entered for Fmi3Instance<M> {
    fn finish(&mut self, function: Function, outcome: Outcome<Status>) -> Status {
        self.inner.finish(function, outcome)
    }

    fn enter_fatal(&mut self, function: Function, what: &str) {
        self.inner.enter_fatal(function, what)
    }
}

impl<M: Model> Engine for Fmi3Instance<M> {
    type Model = M;
    type Standard = Fmi3;
    fn engine(&mut self) -> &mut Inner<M> {
        &mut self.inner
    }
}
