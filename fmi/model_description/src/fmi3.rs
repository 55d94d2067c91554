//! The FMI 3.0 Co-Simulation `modelDescription.xml` as typed data.
//!
//! Section numbers refer to the FMI 3.0.2 standard: 2.4 "FMI Description Schema" (common to
//! all interface types) and 4.4 "Description Schema" of Co-Simulation. The enums and records
//! that mean the same in both versions (`variability`, `initial`, log categories, the default
//! experiment, base-unit exponents) are the FMI 2.0 ones of the crate root, so a model's
//! variable table can feed both writers.
//!
//! What changed from FMI 2.0 and shapes these types: `instantiationToken` replaces `guid`
//! (2.4.1); variables are typed elements (`<Float64>`, `<Int32>`, ...) that may be arrays
//! through `<Dimension>` children, so `start` is a list (2.4.7.2, 2.4.7.5); `<ModelStructure>`
//! refers to variables by value reference instead of by index (2.4.8); a unit may carry
//! `<DisplayUnit>`s a variable can name as its `displayUnit` (2.4.3).

mod validate;
mod xml;

#[cfg(test)]
mod tests;

use crate::{base_unit_of, BaseUnit, DefaultExperiment, Initial, LogCategory, Variability};

/// `causality` of a variable (2.4.7.4); FMI 3.0 adds `structuralParameter`, the only kind of
/// variable (besides constants) an array's `<Dimension valueReference>` may refer to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Causality {
    StructuralParameter,
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

impl Causality {
    pub fn as_str(self) -> &'static str {
        match self {
            Causality::StructuralParameter => "structuralParameter",
            Causality::Parameter => "parameter",
            Causality::CalculatedParameter => "calculatedParameter",
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Local => "local",
            Causality::Independent => "independent",
        }
    }
}

/// One `<Dimension>` of an array variable (2.4.7.2): the schema allows either attribute but
/// not both, which an enum makes impossible to get wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dimension {
    /// `<Dimension start=".."/>`: a constant size.
    Fixed(u64),
    /// `<Dimension valueReference=".."/>`: the size is the value of that `<UInt64>`
    /// structural parameter (or constant).
    Variable(u32),
}

/// The type element of a variable with its attributes (2.4.7.5). `start` is a list because any
/// of these may be an array; a scalar has a one-element list.
#[derive(Clone, Debug, PartialEq)]
pub enum VariableType {
    Float64 {
        unit: Option<String>,
        /// Must name a `<DisplayUnit>` of `unit` (2.4.7.5), which
        /// [`ModelDescription::derive_unit_definitions`] adds.
        display_unit: Option<String>,
        min: Option<f64>,
        max: Option<f64>,
        nominal: Option<f64>,
        start: Option<Vec<f64>>,
    },
    Int32 {
        min: Option<i32>,
        max: Option<i32>,
        start: Option<Vec<i32>>,
    },
    /// The type of structural parameters that size arrays (2.4.7.2).
    UInt64 {
        min: Option<u64>,
        max: Option<u64>,
        start: Option<Vec<u64>>,
    },
    Boolean {
        start: Option<Vec<bool>>,
    },
    /// Written as `<Start value=".."/>` children, not as an attribute: a list of strings has
    /// no separator that a string could not contain (2.4.7.5, `start`).
    String {
        start: Option<Vec<String>>,
    },
}

impl VariableType {
    /// The element name, which is also the type name the standard uses.
    pub fn type_name(&self) -> &'static str {
        match self {
            VariableType::Float64 { .. } => "Float64",
            VariableType::Int32 { .. } => "Int32",
            VariableType::UInt64 { .. } => "UInt64",
            VariableType::Boolean { .. } => "Boolean",
            VariableType::String { .. } => "String",
        }
    }

    pub fn unit(&self) -> Option<&str> {
        match self {
            VariableType::Float64 { unit, .. } => unit.as_deref(),
            _ => None,
        }
    }

    pub fn display_unit(&self) -> Option<&str> {
        match self {
            VariableType::Float64 { display_unit, .. } => display_unit.as_deref(),
            _ => None,
        }
    }

    /// Number of start values, `None` without a `start`; lets the checks compare it with the
    /// array size without knowing the element type.
    pub fn start_len(&self) -> Option<usize> {
        match self {
            VariableType::Float64 { start, .. } => start.as_ref().map(Vec::len),
            VariableType::Int32 { start, .. } => start.as_ref().map(Vec::len),
            VariableType::UInt64 { start, .. } => start.as_ref().map(Vec::len),
            VariableType::Boolean { start } => start.as_ref().map(Vec::len),
            VariableType::String { start } => start.as_ref().map(Vec::len),
        }
    }
}

/// One variable of `<ModelVariables>` (2.4.7).
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub value_reference: u32,
    pub description: String,
    pub causality: Causality,
    pub variability: Variability,
    /// `None` leaves the default of table "Definition of initial" (2.4.7.5) in force; the
    /// writer never writes it for the independent variable, where the standard forbids it.
    pub initial: Option<Initial>,
    pub kind: VariableType,
    /// Empty for a scalar; one entry per array dimension, outermost first.
    pub dimensions: Vec<Dimension>,
}

/// One `<Output>` or `<InitialUnknown>` of `<ModelStructure>` (2.4.8).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unknown {
    pub value_reference: u32,
    /// `None`: the attribute is omitted (depends on all knowns). `Some(vec![])`:
    /// `dependencies=""`, depends on none. Value references, sorted. `dependenciesKind` is
    /// never written: it is optional even when `dependencies` is present (2.4.8).
    pub dependencies: Option<Vec<u32>>,
}

/// `<ModelStructure>`: only the lists a Co-Simulation FMU without clocks or event indicators
/// needs (`<ContinuousStateDerivative>` is for Model Exchange).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelStructure {
    pub outputs: Vec<Unknown>,
    pub initial_unknowns: Vec<Unknown>,
}

/// Capability flags of `<CoSimulation>` (2.4.2 common flags, 4.4 Co-Simulation flags); every
/// flag is written explicitly so that a reader never has to rely on the schema's defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct CoSimulation {
    pub model_identifier: String,
    pub can_handle_variable_communication_step_size: bool,
    pub max_output_derivative_order: u32,
    pub provides_intermediate_update: bool,
    pub might_return_early_from_do_step: bool,
    /// May only be true if `provides_intermediate_update` is (4.4).
    pub can_return_early_after_intermediate_update: bool,
    pub has_event_mode: bool,
    pub provides_evaluate_discrete_states: bool,
    pub can_get_and_set_fmu_state: bool,
    pub can_serialize_fmu_state: bool,
    pub provides_directional_derivatives: bool,
    pub provides_adjoint_derivatives: bool,
    pub provides_per_element_dependencies: bool,
    pub can_be_instantiated_only_once_per_process: bool,
    pub needs_execution_tool: bool,
}

/// `<DisplayUnit>` (2.4.3): `display = factor * value + offset`; `inverse` is not offered
/// because no unit here needs it.
#[derive(Clone, Debug, PartialEq)]
pub struct DisplayUnit {
    pub name: String,
    pub factor: f64,
    pub offset: f64,
}

/// `<Unit>` of `<UnitDefinitions>` (2.4.3).
#[derive(Clone, Debug, PartialEq)]
pub struct Unit {
    pub name: String,
    pub base_unit: BaseUnit,
    pub display_units: Vec<DisplayUnit>,
}

/// The whole `modelDescription.xml` of an FMI 3.0 Co-Simulation FMU (2.4.1).
#[derive(Clone, Debug, PartialEq)]
pub struct ModelDescription {
    pub model_name: String,
    /// Plays the role of FMI 2.0's `guid`: the importer passes it to `fmi3Instantiate...` so
    /// that the binary can refuse a description it was not built with (2.4.1).
    pub instantiation_token: String,
    pub description: String,
    pub author: String,
    pub version: String,
    pub license: String,
    pub generation_tool: String,
    pub co_simulation: CoSimulation,
    pub unit_definitions: Vec<Unit>,
    pub log_categories: Vec<LogCategory>,
    pub default_experiment: Option<DefaultExperiment>,
    pub model_variables: Vec<Variable>,
    pub model_structure: ModelStructure,
}

/// The display unit named `display_unit`, with the name of the unit it converts from; `None`
/// for a display unit the layer does not offer. Keyed by the display unit (not by the unit)
/// so that a caller can tell an unknown display unit from one used with the wrong unit.
/// Offered: `deg` for `rad`, `deg/s` for `rad/s`, `deg/s2` for `rad/s2`, all with factor
/// 180/pi.
pub fn display_unit_of(display_unit: &str) -> Option<(&'static str, DisplayUnit)> {
    let unit = match display_unit {
        "deg" => "rad",
        "deg/s" => "rad/s",
        "deg/s2" => "rad/s2",
        _ => return None,
    };
    Some((
        unit,
        DisplayUnit {
            name: display_unit.to_string(),
            factor: 180.0 / std::f64::consts::PI,
            offset: 0.0,
        },
    ))
}

impl ModelDescription {
    /// Writes the XML document (UTF-8, with declaration, `fmiVersion="3.0"`).
    pub fn to_xml(&self) -> String {
        xml::write(self)
    }

    /// Replaces `unit_definitions` by a `<Unit>` for every unit the variables use (exponents
    /// from [`base_unit_of`]) holding a `<DisplayUnit>` for every display unit a variable
    /// uses with it (from [`display_unit_of`]), so that every `unit`/`displayUnit` reference
    /// resolves as 2.4.7.5 requires. Fails, naming the variable, on an unknown unit, an
    /// unknown display unit, a display unit without a unit, or one of another unit, so a typo
    /// in a model's table is caught when the description is generated.
    pub fn derive_unit_definitions(&mut self) -> Result<(), String> {
        let mut defs: Vec<Unit> = Vec::new();
        for v in &self.model_variables {
            let display = v.kind.display_unit();
            let Some(unit) = v.kind.unit() else {
                if let Some(d) = display {
                    return Err(format!(
                        "variable '{}': display unit '{d}' without a unit",
                        v.name
                    ));
                }
                continue;
            };
            let index = match defs.iter().position(|d| d.name == unit) {
                Some(i) => i,
                None => {
                    let base_unit = base_unit_of(unit)
                        .ok_or_else(|| format!("variable '{}': unknown unit '{unit}'", v.name))?;
                    defs.push(Unit {
                        name: unit.to_string(),
                        base_unit,
                        display_units: Vec::new(),
                    });
                    defs.len() - 1
                }
            };
            if let Some(d) = display {
                let (of, du) = display_unit_of(d)
                    .ok_or_else(|| format!("variable '{}': unknown display unit '{d}'", v.name))?;
                if of != unit {
                    return Err(format!(
                        "variable '{}': display unit '{d}' is for unit '{of}', not '{unit}'",
                        v.name
                    ));
                }
                let units = &mut defs[index].display_units;
                if !units.iter().any(|x| x.name == du.name) {
                    units.push(du);
                }
            }
        }
        defs.sort_by(|a, b| a.name.cmp(&b.name));
        for d in &mut defs {
            d.display_units.sort_by(|a, b| a.name.cmp(&b.name));
        }
        self.unit_definitions = defs;
        Ok(())
    }

    /// Checks the rules of the standard that the schema cannot express, so that a broken
    /// description fails when it is generated rather than in an importer: value references
    /// and names unique (2.4.7.4, 2.4.7.5.1); exactly one independent variable, of type Float64
    /// without `start` or `initial` (2.4.7.4); each `Dimension::Variable` refers to a UInt64
    /// structural parameter or constant with a positive start, and structural parameters
    /// have no dimensions (2.4.7.2); `initial` allowed by table "Definition of initial"
    /// (2.4.7.5); each `Unknown` and each dependency refers to an existing variable, outputs
    /// to outputs, and every output is listed (2.4.8); the number of start values is 1 or the array size where that
    /// size is known (2.4.7.5, `start`); `canReturnEarlyAfterIntermediateUpdate` only with
    /// `providesIntermediateUpdate` (4.4). The message names the offending variable.
    pub fn validate(&self) -> Result<(), String> {
        validate::validate(self)
    }
}
