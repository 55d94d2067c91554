//! A model's variable table: the single source of truth from which both the
//! modelDescription and the get/set dispatch of the C API are derived.
//!
//! A model declares each variable once, with a getter (and a setter where the causality
//! allows setting) that bind it to a field of the model's plain Rust struct. Value
//! references are assigned in declaration order, so they cannot collide.

pub use model_description::{Causality, Initial, Variability};

type Getter<M, T> = Box<dyn Fn(&M) -> T>;
type Setter<M, T> = Box<dyn Fn(&mut M, T)>;
type Check<T> = Box<dyn Fn(&T) -> Result<(), String>>;

/// How one variable reads and writes the model, and what values it accepts.
pub struct Access<M, T> {
    pub(crate) get: Getter<M, T>,
    pub(crate) set: Option<Setter<M, T>>,
    pub(crate) check: Option<Check<T>>,
    pub(crate) min: Option<T>,
    pub(crate) max: Option<T>,
}

impl<M, T: Clone> Access<M, T> {
    /// The value in `data`.
    pub fn value(&self, data: &M) -> T {
        (self.get)(data)
    }

    pub fn min(&self) -> Option<T> {
        self.min.clone()
    }

    pub fn max(&self) -> Option<T> {
        self.max.clone()
    }

    pub fn settable(&self) -> bool {
        self.set.is_some()
    }
}

pub enum Binding<M> {
    Real {
        access: Access<M, f64>,
        unit: Option<&'static str>,
        nominal: Option<f64>,
    },
    Integer(Access<M, i32>),
    Boolean(Access<M, bool>),
    String(Access<M, String>),
}

impl<M> Binding<M> {
    pub fn type_name(&self) -> &'static str {
        match self {
            Binding::Real { .. } => "Real",
            Binding::Integer(_) => "Integer",
            Binding::Boolean(_) => "Boolean",
            Binding::String(_) => "String",
        }
    }

    /// The variable's value in `data`, as text for a message.
    pub fn text_of(&self, data: &M) -> String {
        match self {
            Binding::Real { access, .. } => format!("{:?}", (access.get)(data)),
            Binding::Integer(a) => (a.get)(data).to_string(),
            Binding::Boolean(a) => (a.get)(data).to_string(),
            Binding::String(a) => format!("'{}'", (a.get)(data)),
        }
    }
}

/// Dependencies of an output or initial unknown, by name; `None`: not declared, which
/// `Variables::validate` refuses for the variables the modelDescription lists in
/// `<Outputs>` or `<InitialUnknowns>`. (Left out, the standard's default "depends on all
/// knowns" would make every importer see algebraic loops through the FMU that it does not
/// have; defaulting to "none" instead would claim a feedthrough-free FMU that may not be.)
pub type Dependencies = Option<Vec<String>>;

pub struct Variable<M> {
    pub name: String,
    pub description: String,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
    pub binding: Binding<M>,
    /// For outputs: the inputs they depend on at a communication point.
    pub output_dependencies: Dependencies,
    /// For initial unknowns: the inputs and exact-initial variables they depend on.
    pub initial_dependencies: Dependencies,
}

impl<M> Variable<M> {
    /// Whether the standard lists this variable in `<InitialUnknowns>`: outputs with
    /// `initial` approx or calculated, and calculated parameters (this layer has no
    /// continuous-time states or derivatives in its Co-Simulation descriptions).
    pub fn is_initial_unknown(&self) -> bool {
        (self.causality == Causality::Output
            && matches!(self.initial, Some(Initial::Approx | Initial::Calculated)))
            || self.causality == Causality::CalculatedParameter
    }

    /// Whether `fmi2Set*` may change this variable in `state`, per notes 1, 3 and 6 of the
    /// standard's state table. Inputs may also be set in the instantiated state: masters
    /// commonly set all start values, inputs included, before `fmi2SetupExperiment`.
    pub fn settable_in(&self, state: crate::State) -> bool {
        use crate::State;
        let input = self.causality == Causality::Input;
        let not_constant = self.variability != Variability::Constant;
        match state {
            State::Instantiated => {
                input
                    || (not_constant
                        && matches!(self.initial, Some(Initial::Exact | Initial::Approx)))
            }
            State::InitializationMode => {
                input || (not_constant && self.initial == Some(Initial::Exact))
            }
            State::StepComplete => {
                input
                    || (self.causality == Causality::Parameter
                        && self.variability == Variability::Tunable)
            }
            _ => false,
        }
    }
}

/// A value type of FMI 2.0 that a variable can have.
pub trait ScalarValue: Sized + PartialOrd + std::fmt::Debug + 'static {
    fn binding<M>(access: Access<M, Self>) -> Binding<M>;
    fn access<M>(binding: &Binding<M>) -> Option<&Access<M, Self>>;
    fn access_mut<M>(binding: &mut Binding<M>) -> Option<&mut Access<M, Self>>;
    /// Real variables are continuous-time where the causality allows; the others can only
    /// be discrete.
    const CONTINUOUS: bool;
    /// Why the value can never be accepted, whatever the variable (NaN and infinities).
    fn never_valid(&self) -> Option<&'static str> {
        None
    }
}

/// Value types that have `min` and `max` attributes.
pub trait Ordered: ScalarValue {}
impl Ordered for f64 {}
impl Ordered for i32 {}

macro_rules! scalar_value {
    ($t:ty, $variant:ident) => {
        impl ScalarValue for $t {
            fn binding<M>(access: Access<M, Self>) -> Binding<M> {
                Binding::$variant(access)
            }
            fn access<M>(binding: &Binding<M>) -> Option<&Access<M, Self>> {
                match binding {
                    Binding::$variant(a) => Some(a),
                    _ => None,
                }
            }
            fn access_mut<M>(binding: &mut Binding<M>) -> Option<&mut Access<M, Self>> {
                match binding {
                    Binding::$variant(a) => Some(a),
                    _ => None,
                }
            }
            const CONTINUOUS: bool = false;
        }
    };
}
scalar_value!(i32, Integer);
scalar_value!(bool, Boolean);
scalar_value!(String, String);

impl ScalarValue for f64 {
    fn binding<M>(access: Access<M, Self>) -> Binding<M> {
        Binding::Real {
            access,
            unit: None,
            nominal: None,
        }
    }
    fn access<M>(binding: &Binding<M>) -> Option<&Access<M, Self>> {
        match binding {
            Binding::Real { access, .. } => Some(access),
            _ => None,
        }
    }
    fn access_mut<M>(binding: &mut Binding<M>) -> Option<&mut Access<M, Self>> {
        match binding {
            Binding::Real { access, .. } => Some(access),
            _ => None,
        }
    }
    const CONTINUOUS: bool = true;
    fn never_valid(&self) -> Option<&'static str> {
        if self.is_nan() {
            Some("NaN is not a value")
        } else if self.is_infinite() {
            Some("an infinite value is not accepted")
        } else {
            None
        }
    }
}

/// The variable table of a model, in declaration order (index = value reference).
pub struct Variables<M> {
    pub(crate) list: Vec<Variable<M>>,
}

impl<M> Default for Variables<M> {
    fn default() -> Self {
        Self { list: Vec::new() }
    }
}

impl<M: 'static> Variables<M> {
    pub fn iter(&self) -> impl Iterator<Item = &Variable<M>> {
        self.list.iter()
    }

    pub fn len(&self) -> usize {
        self.list.len()
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    pub fn get(&self, value_reference: u32) -> Option<&Variable<M>> {
        self.list.get(value_reference as usize)
    }

    pub fn by_name(&self, name: &str) -> Option<(u32, &Variable<M>)> {
        self.list
            .iter()
            .enumerate()
            .find(|(_, v)| v.name == name)
            .map(|(i, v)| (i as u32, v))
    }

    fn push<T: ScalarValue>(
        &mut self,
        name: String,
        get: impl Fn(&M) -> T + 'static,
    ) -> VariableBuilder<'_, M, T> {
        self.list.push(Variable {
            name,
            description: String::new(),
            causality: Causality::Local,
            variability: if T::CONTINUOUS {
                Variability::Continuous
            } else {
                Variability::Discrete
            },
            initial: Some(Initial::Calculated),
            binding: T::binding(Access {
                get: Box::new(get),
                set: None,
                check: None,
                min: None,
                max: None,
            }),
            output_dependencies: None,
            initial_dependencies: None,
        });
        let index = self.list.len() - 1;
        VariableBuilder {
            table: self,
            index,
            _type: std::marker::PhantomData,
        }
    }

    pub fn real(
        &mut self,
        name: impl Into<String>,
        get: impl Fn(&M) -> f64 + 'static,
    ) -> VariableBuilder<'_, M, f64> {
        self.push(name.into(), get)
    }

    pub fn integer(
        &mut self,
        name: impl Into<String>,
        get: impl Fn(&M) -> i32 + 'static,
    ) -> VariableBuilder<'_, M, i32> {
        self.push(name.into(), get)
    }

    pub fn boolean(
        &mut self,
        name: impl Into<String>,
        get: impl Fn(&M) -> bool + 'static,
    ) -> VariableBuilder<'_, M, bool> {
        self.push(name.into(), get)
    }

    pub fn string(
        &mut self,
        name: impl Into<String>,
        get: impl Fn(&M) -> String + 'static,
    ) -> VariableBuilder<'_, M, String> {
        self.push(name.into(), get)
    }

    /// Checks what the standard requires of a table and what the layer relies on: unique
    /// names, a setter exactly where the causality allows setting, descriptions everywhere,
    /// dependencies that name existing knowns of the right kind.
    pub fn validate(&self) -> Result<(), String> {
        for (i, v) in self.list.iter().enumerate() {
            if v.name.is_empty() {
                return Err(format!("variable {i} has no name"));
            }
            if self.list[..i].iter().any(|w| w.name == v.name) {
                return Err(format!("variable '{}' is declared twice", v.name));
            }
            if v.description.is_empty() {
                return Err(format!("variable '{}' has no description", v.name));
            }
            let settable = matches!(v.causality, Causality::Input | Causality::Parameter);
            let has_setter = match &v.binding {
                Binding::Real { access, .. } => access.set.is_some(),
                Binding::Integer(a) => a.set.is_some(),
                Binding::Boolean(a) => a.set.is_some(),
                Binding::String(a) => a.set.is_some(),
            };
            if settable != has_setter {
                return Err(format!(
                    "variable '{}': a {} must {}have a setter",
                    v.name,
                    v.causality.as_str(),
                    if settable { "" } else { "not " }
                ));
            }
            let deps = [
                (&v.output_dependencies, false),
                (&v.initial_dependencies, true),
            ];
            for (list, initialization) in deps {
                for dep in list.iter().flatten() {
                    let Some((_, known)) = self.by_name(dep) else {
                        return Err(format!(
                            "variable '{}' depends on unknown variable '{}'",
                            v.name, dep
                        ));
                    };
                    let ok = known.causality == Causality::Input
                        || (initialization && known.initial == Some(Initial::Exact));
                    if !ok {
                        return Err(format!(
                            "variable '{}' depends on '{}', which is not a known {}",
                            v.name,
                            dep,
                            if initialization {
                                "in initialization mode"
                            } else {
                                "at a communication point"
                            }
                        ));
                    }
                }
            }
            let output = v.causality == Causality::Output;
            require_declared(
                &v.name,
                output,
                &v.output_dependencies,
                "an output",
                "depends_on",
            )?;
            require_declared(
                &v.name,
                v.is_initial_unknown(),
                &v.initial_dependencies,
                "an initial unknown",
                "initially_depends_on",
            )?;
        }
        Ok(())
    }
}

/// Returned by [`Variables::real`] and friends; sets the attributes of the variable just
/// declared.
pub struct VariableBuilder<'a, M, T> {
    table: &'a mut Variables<M>,
    index: usize,
    _type: std::marker::PhantomData<T>,
}

impl<'a, M, T: ScalarValue> VariableBuilder<'a, M, T> {
    /// The builder of the variable at `index` of `table` (a helper that declares several
    /// variables returns the builder of one of them).
    pub(crate) fn at(table: &'a mut Variables<M>, index: usize) -> Self {
        Self {
            table,
            index,
            _type: std::marker::PhantomData,
        }
    }
}

impl<M, T: ScalarValue> VariableBuilder<'_, M, T> {
    fn var(&mut self) -> &mut Variable<M> {
        &mut self.table.list[self.index]
    }

    fn access(&mut self) -> &mut Access<M, T> {
        T::access_mut(&mut self.table.list[self.index].binding)
            .expect("a builder holds a variable of its own type")
    }

    pub fn description(&mut self, text: impl Into<String>) -> &mut Self {
        self.var().description = text.into();
        self
    }

    fn settable(
        &mut self,
        causality: Causality,
        variability: Variability,
        initial: Option<Initial>,
        set: impl Fn(&mut M, T) + 'static,
    ) -> &mut Self {
        let v = self.var();
        v.causality = causality;
        v.variability = variability;
        v.initial = initial;
        self.access().set = Some(Box::new(set));
        self
    }

    /// A parameter fixed after initialization (`causality="parameter"`,
    /// `variability="fixed"`, `initial="exact"`).
    pub fn parameter(&mut self, set: impl Fn(&mut M, T) + 'static) -> &mut Self {
        self.settable(
            Causality::Parameter,
            Variability::Fixed,
            Some(Initial::Exact),
            set,
        )
    }

    /// A parameter that may also change between communication steps.
    pub fn tunable_parameter(&mut self, set: impl Fn(&mut M, T) + 'static) -> &mut Self {
        self.settable(
            Causality::Parameter,
            Variability::Tunable,
            Some(Initial::Exact),
            set,
        )
    }

    /// An input; its start value is the getter's value on a freshly instantiated model.
    pub fn input(&mut self, set: impl Fn(&mut M, T) + 'static) -> &mut Self {
        let variability = if T::CONTINUOUS {
            Variability::Continuous
        } else {
            Variability::Discrete
        };
        self.settable(Causality::Input, variability, None, set)
    }

    /// An output computed by the model (`initial="calculated"`).
    pub fn output(&mut self) -> &mut Self {
        self.var().causality = Causality::Output;
        self
    }

    /// Makes a Real output discrete (it changes only at communication points by design).
    pub fn discrete(&mut self) -> &mut Self {
        self.var().variability = Variability::Discrete;
        self
    }

    /// Rejects values for which `check` returns an error; the message names the reason and
    /// the layer adds the variable's name.
    pub fn check(&mut self, check: impl Fn(&T) -> Result<(), String> + 'static) -> &mut Self {
        self.access().check = Some(Box::new(check));
        self
    }

    /// Inputs this output depends on at a communication point (direct feedthrough); an
    /// empty list declares none.
    pub fn depends_on(&mut self, inputs: &[&str]) -> &mut Self {
        self.var().output_dependencies = Some(inputs.iter().map(|s| s.to_string()).collect());
        self
    }

    /// Inputs and exact-initial variables this output depends on in initialization mode.
    pub fn initially_depends_on<S: AsRef<str>>(&mut self, knowns: &[S]) -> &mut Self {
        self.var().initial_dependencies =
            Some(knowns.iter().map(|s| s.as_ref().to_string()).collect());
        self
    }
}

impl<M, T: Ordered> VariableBuilder<'_, M, T> {
    /// Smallest accepted value (inclusive), written as `min` to the modelDescription.
    pub fn min(&mut self, min: T) -> &mut Self {
        self.access().min = Some(min);
        self
    }

    /// Largest accepted value (inclusive), written as `max` to the modelDescription.
    pub fn max(&mut self, max: T) -> &mut Self {
        self.access().max = Some(max);
        self
    }
}

impl<M> VariableBuilder<'_, M, f64> {
    /// The unit, in the FMI/Modelica syntax (`N.m`, `m/s2`, `rad/s`).
    pub fn unit(&mut self, unit: &'static str) -> &mut Self {
        if let Binding::Real { unit: u, .. } = &mut self.var().binding {
            *u = Some(unit);
        }
        self
    }

    pub fn nominal(&mut self, nominal: f64) -> &mut Self {
        if let Binding::Real { nominal: n, .. } = &mut self.var().binding {
            *n = Some(nominal);
        }
        self
    }
}

/// Validates a candidate value against the variable's declared range and check; the error
/// says why, without the variable's name (the caller adds it).
pub(crate) fn accepts<M, T: ScalarValue>(access: &Access<M, T>, value: &T) -> Result<(), String> {
    if let Some(reason) = value.never_valid() {
        return Err(reason.to_string());
    }
    if let Some(min) = &access.min {
        if value < min {
            return Err(format!("{value:?} is below the minimum {min:?}"));
        }
    }
    if let Some(max) = &access.max {
        if value > max {
            return Err(format!("{value:?} is above the maximum {max:?}"));
        }
    }
    if let Some(check) = &access.check {
        check(value)?;
    }
    Ok(())
}

/// A variable that is `kind` must declare its dependencies through `method` (an empty list
/// for none), and one that is not must not.
fn require_declared(
    name: &str,
    is_kind: bool,
    dependencies: &Dependencies,
    kind: &str,
    method: &str,
) -> Result<(), String> {
    match (is_kind, dependencies.is_some()) {
        (true, false) => Err(format!(
            "{kind} '{name}' declares no dependencies ({method}; an empty list for none)"
        )),
        (false, true) => Err(format!(
            "variable '{name}' is not {kind} but declares {method}"
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Plant {
        gain: f64,
        input: f64,
        output: f64,
    }

    fn table() -> Variables<Plant> {
        let mut v = Variables::default();
        v.real("gain", |m: &Plant| m.gain)
            .parameter(|m, x| m.gain = x)
            .min(0.0)
            .description("gain");
        v.real("u", |m: &Plant| m.input)
            .input(|m, x| m.input = x)
            .description("input");
        v.real("y", |m: &Plant| m.output)
            .output()
            .depends_on(&["u"])
            .initially_depends_on(&["u", "gain"])
            .description("output");
        v
    }

    #[test]
    fn a_consistent_table_validates() {
        table().validate().unwrap();
        let t = table();
        assert_eq!(t.by_name("y").unwrap().0, 2);
        assert!(t.get(3).is_none());
    }

    #[test]
    fn duplicate_names_and_missing_descriptions_are_refused() {
        let mut t = table();
        t.real("u", |m: &Plant| m.input)
            .output()
            .description("again");
        assert!(t.validate().unwrap_err().contains("declared twice"));
        let mut t = table();
        t.real("z", |m: &Plant| m.output).output();
        assert!(t.validate().unwrap_err().contains("no description"));
    }

    #[test]
    fn dependencies_must_name_knowns() {
        let mut t = table();
        t.real("w", |m: &Plant| m.output)
            .output()
            .depends_on(&["gain"])
            .description("depends on a parameter at a communication point");
        assert!(t.validate().unwrap_err().contains("not a known"));
        let mut t = table();
        t.real("w", |m: &Plant| m.output)
            .output()
            .depends_on(&["nothing"])
            .description("d");
        assert!(t.validate().unwrap_err().contains("unknown variable"));
    }

    #[test]
    fn every_listed_unknown_must_declare_its_dependencies() {
        // The standard (ModelStructure, attribute dependencies): "If not present, it must be
        // assumed that the Unknown depends on all Knowns" -- so a forgotten list is refused
        // rather than written as a feedthrough the model does not have.
        let mut t = table();
        t.real("w", |m: &Plant| m.output)
            .output()
            .initially_depends_on::<&str>(&[])
            .description("no depends_on");
        let e = t.validate().unwrap_err();
        assert!(e.contains("output 'w' declares no dependencies"), "{e}");
        let mut t = table();
        t.real("w", |m: &Plant| m.output)
            .output()
            .depends_on(&[])
            .description("no initially_depends_on");
        let e = t.validate().unwrap_err();
        assert!(
            e.contains("initial unknown 'w' declares no dependencies"),
            "{e}"
        );
        // Empty lists are a declaration: "depends on none of the Knowns".
        let mut t = table();
        t.real("w", |m: &Plant| m.output)
            .output()
            .depends_on(&[])
            .initially_depends_on::<&str>(&[])
            .description("no feedthrough");
        t.validate().unwrap();
    }

    #[test]
    fn dependencies_only_where_the_model_structure_lists_the_variable() {
        let mut t = table();
        t.real("p", |m: &Plant| m.gain)
            .parameter(|m, x| m.gain = x)
            .initially_depends_on(&["u"])
            .description("a parameter is a known, not an initial unknown");
        let e = t.validate().unwrap_err();
        assert!(e.contains("'p' is not an initial unknown"), "{e}");
        let mut t = table();
        t.real("v", |m: &Plant| m.input)
            .input(|m, x| m.input = x)
            .depends_on(&[])
            .description("an input is not an output");
        let e = t.validate().unwrap_err();
        assert!(e.contains("'v' is not an output"), "{e}");
    }

    #[test]
    fn settable_follows_the_standard_notes() {
        use crate::State;
        let t = table();
        let gain = t.get(0).unwrap();
        let input = t.get(1).unwrap();
        let output = t.get(2).unwrap();
        assert!(gain.settable_in(State::Instantiated));
        assert!(gain.settable_in(State::InitializationMode));
        assert!(!gain.settable_in(State::StepComplete));
        assert!(input.settable_in(State::Instantiated));
        assert!(input.settable_in(State::StepComplete));
        assert!(!output.settable_in(State::InitializationMode));
        let access = f64::access(&gain.binding).unwrap();
        assert!(accepts(access, &1.0).is_ok());
        assert!(accepts(access, &-1.0)
            .unwrap_err()
            .contains("below the minimum"));
        assert!(accepts(access, &f64::NAN).unwrap_err().contains("NaN"));
    }
}
