//! The FMI 3.0 modelDescription of a model, derived from the same variable table as the
//! FMI 2.0 one (through [`Arrays`]), so that the two FMUs of a model cannot disagree.

use crate::arrays::{ArrayVariable, Arrays, Kind};
use fmi2::{Binding, Causality, Data, Initial, Model, Variables};
use model_description::fmi3 as md;

/// Capabilities of every FMI 3.0 FMU made with this layer; the C API implements exactly
/// these.
fn capabilities(model_identifier: &str) -> md::CoSimulation {
    md::CoSimulation {
        model_identifier: model_identifier.to_string(),
        can_handle_variable_communication_step_size: true,
        max_output_derivative_order: 0,
        provides_intermediate_update: false,
        might_return_early_from_do_step: false,
        can_return_early_after_intermediate_update: false,
        has_event_mode: false,
        provides_evaluate_discrete_states: false,
        can_get_and_set_fmu_state: true,
        can_serialize_fmu_state: true,
        provides_directional_derivatives: false,
        provides_adjoint_derivatives: false,
        provides_per_element_dependencies: false,
        can_be_instantiated_only_once_per_process: false,
        needs_execution_tool: false,
    }
}

fn causality(c: Causality) -> md::Causality {
    match c {
        Causality::Parameter => md::Causality::Parameter,
        Causality::CalculatedParameter => md::Causality::CalculatedParameter,
        Causality::Input => md::Causality::Input,
        Causality::Output => md::Causality::Output,
        Causality::Local => md::Causality::Local,
        Causality::Independent => md::Causality::Independent,
    }
}

/// The description of an array: what its elements' descriptions share ("Link-side angle
/// of joint" of "... joint 1" to "... joint 9").
fn shared_description(texts: &[&str]) -> String {
    let Some((first, rest)) = texts.split_first() else {
        return String::new();
    };
    if rest.is_empty() {
        return first.to_string();
    }
    let mut len = first.len();
    for t in rest {
        len = len.min(
            first
                .char_indices()
                .zip(t.chars())
                .take_while(|((_, a), b)| a == b)
                .last()
                .map_or(0, |((i, a), _)| i + a.len_utf8()),
        );
    }
    first[..len]
        .trim_end_matches(|c: char| c.is_ascii_digit() || " ([".contains(c))
        .trim_end_matches(',')
        .to_string()
}

/// Elements 1-3 in m/s, 4-6 in rad/s: the units of an array whose elements differ.
fn unit_ranges(units: &[Option<&str>]) -> String {
    let mut parts = Vec::new();
    let mut start = 0;
    for i in 1..=units.len() {
        if i == units.len() || units[i] != units[start] {
            let unit = units[start].unwrap_or("no unit");
            parts.push(if i - start == 1 {
                format!("{} in {unit}", start + 1)
            } else {
                format!("{}-{} in {unit}", start + 1, i)
            });
            start = i;
        }
    }
    format!("elements {}", parts.join(", "))
}

/// The unit a user reads angles in: degrees where the model computes in radians.
fn display_unit(unit: &str) -> Option<&'static str> {
    ["deg", "deg/s", "deg/s2"]
        .into_iter()
        .find(|&d| md::display_unit_of(d).is_some_and(|(u, _)| u == unit))
}

/// One value per element, or the common one; `None` if any element has none.
fn common<T: PartialEq + Clone>(values: &[Option<T>]) -> Option<T> {
    let first = values.first()?.clone()?;
    values
        .iter()
        .all(|v| v.as_ref() == Some(&first))
        .then_some(first)
}

/// The loosest bound of the elements: `pick` chooses between two (each element's own
/// bound is still what a set is checked against).
fn loosest(values: &[Option<f64>], pick: fn(f64, f64) -> f64) -> Option<f64> {
    values
        .iter()
        .copied()
        .collect::<Option<Vec<f64>>>()?
        .into_iter()
        .reduce(pick)
}

fn variable<M: Model>(
    table: &Variables<Data<M>>,
    vr: u32,
    a: &ArrayVariable,
    start_model: Option<&Data<M>>,
) -> md::Variable {
    let dimensions = a
        .dimension
        .map(|n| vec![md::Dimension::Fixed(n as u64)])
        .unwrap_or_default();
    if a.is_time() {
        return md::Variable {
            name: a.name.clone(),
            value_reference: vr,
            description: "Simulation time".into(),
            causality: md::Causality::Independent,
            variability: a.variability,
            initial: None,
            kind: md::VariableType::Float64 {
                unit: Some("s".into()),
                display_unit: None,
                min: None,
                max: None,
                nominal: None,
                start: None,
            },
            dimensions,
        };
    }
    let elements: Vec<_> = a
        .elements
        .iter()
        .map(|&e| table.get(e).expect("element of the table"))
        .collect();
    let has_start = a.causality == Causality::Input
        || matches!(a.initial, Some(Initial::Exact | Initial::Approx));
    let start = start_model.filter(|_| has_start);
    let mut description = shared_description(
        &elements
            .iter()
            .map(|v| v.description.as_str())
            .collect::<Vec<_>>(),
    );
    let kind = match a.kind {
        Kind::Float64 => {
            let mut units = Vec::new();
            let (mut mins, mut maxs, mut nominals, mut starts) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for v in &elements {
                let Binding::Real {
                    access,
                    unit,
                    nominal,
                } = &v.binding
                else {
                    unreachable!("a Float64 array has Real elements")
                };
                units.push(*unit);
                mins.push(access.min());
                maxs.push(access.max());
                nominals.push(*nominal);
                if let Some(m) = start {
                    starts.push(access.value(m));
                }
            }
            let unit = common(&units);
            if unit.is_none() && units.iter().any(Option::is_some) {
                description = format!("{description} ({})", unit_ranges(&units));
            }
            md::VariableType::Float64 {
                display_unit: unit.and_then(display_unit).map(str::to_string),
                unit: unit.map(str::to_string),
                min: loosest(&mins, f64::min),
                max: loosest(&maxs, f64::max),
                nominal: common(&nominals),
                start: start.map(|_| starts),
            }
        }
        Kind::Int32 => {
            let (mut mins, mut maxs, mut starts) = (Vec::new(), Vec::new(), Vec::new());
            for v in &elements {
                let Binding::Integer(access) = &v.binding else {
                    unreachable!("an Int32 array has Integer elements")
                };
                mins.push(access.min().map(f64::from));
                maxs.push(access.max().map(f64::from));
                if let Some(m) = start {
                    starts.push(access.value(m));
                }
            }
            md::VariableType::Int32 {
                min: loosest(&mins, f64::min).map(|x| x as i32),
                max: loosest(&maxs, f64::max).map(|x| x as i32),
                start: start.map(|_| starts),
            }
        }
        Kind::Boolean => md::VariableType::Boolean {
            start: start.map(|m| {
                elements
                    .iter()
                    .map(|v| match &v.binding {
                        Binding::Boolean(access) => access.value(m),
                        _ => unreachable!("a Boolean array has Boolean elements"),
                    })
                    .collect()
            }),
        },
        Kind::String => md::VariableType::String {
            start: start.map(|m| {
                elements
                    .iter()
                    .map(|v| match &v.binding {
                        Binding::String(access) => access.value(m),
                        _ => unreachable!("a String array has String elements"),
                    })
                    .collect()
            }),
        },
    };
    md::Variable {
        name: a.name.clone(),
        value_reference: vr,
        description,
        causality: causality(a.causality),
        variability: a.variability,
        initial: a.initial.filter(|_| a.causality != Causality::Input),
        kind,
        dimensions,
    }
}

/// Builds the description; `start_model` supplies the start values (a freshly instantiated
/// model).
pub fn describe<M: Model>(
    table: &Variables<Data<M>>,
    start_model: Option<&Data<M>>,
) -> Result<md::ModelDescription, String> {
    let info = M::info();
    let arrays = Arrays::of(table)?;
    let mut outputs = Vec::new();
    let mut initial_unknowns = Vec::new();
    let mut variables = Vec::with_capacity(arrays.variables.len());
    for (vr, a) in arrays.variables.iter().enumerate() {
        let vr = vr as u32;
        variables.push(variable(table, vr, a, start_model));
        let Some(&first) = a.elements.first() else {
            continue;
        };
        // The elements of one array share causality and initial, so the first speaks for
        // all; their dependencies are the union of the elements'.
        let element = table.get(first).expect("element of the table");
        let union = |pick: fn(&fmi2::Variable<Data<M>>) -> &Option<Vec<String>>| {
            let mut all: Option<Vec<String>> = Some(Vec::new());
            for &e in &a.elements {
                match (pick(table.get(e).expect("element")), all.as_mut()) {
                    (Some(names), Some(all)) => all.extend(names.iter().cloned()),
                    _ => all = None,
                }
            }
            fmi2::dependency_references(table, &all, |vr| arrays.of_element[vr as usize])
        };
        if element.causality == Causality::Output {
            outputs.push(md::Unknown {
                value_reference: vr,
                dependencies: union(|v| &v.output_dependencies),
            });
        }
        if element.is_initial_unknown() {
            initial_unknowns.push(md::Unknown {
                value_reference: vr,
                dependencies: union(|v| &v.initial_dependencies),
            });
        }
    }
    let mut description = md::ModelDescription {
        model_name: info.model_identifier.to_string(),
        instantiation_token: fmi2::describe(table, None).guid,
        description: info.description.to_string(),
        author: "flexarm-fmu developers".to_string(),
        version: info.version.to_string(),
        license: "MIT OR Apache-2.0".to_string(),
        generation_tool: format!("flexarm-fmu fmi3 layer {}", env!("CARGO_PKG_VERSION")),
        co_simulation: capabilities(info.model_identifier),
        unit_definitions: Vec::new(),
        log_categories: fmi2::log_categories::<M>("fmi3"),
        default_experiment: Some(fmi2::default_experiment::<M>()),
        model_variables: variables,
        model_structure: md::ModelStructure {
            outputs,
            initial_unknowns,
        },
    };
    description.derive_unit_definitions()?;
    description.validate()?;
    Ok(description)
}

/// The complete FMI 3.0 modelDescription.xml of `M`, with start values from `start_model`.
pub fn model_description_xml<M: Model>(start_model: &Data<M>) -> Result<String, String> {
    let table = fmi2::table::<M>()?;
    Ok(describe(&table, Some(start_model))?.to_xml())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_array_is_described_by_what_its_elements_share() {
        assert_eq!(
            shared_description(&["Link-side angle of joint 1", "Link-side angle of joint 2"]),
            "Link-side angle of joint"
        );
        let ten: Vec<String> = (1..=10).map(|i| format!("Weight {i}")).collect();
        let ten: Vec<&str> = ten.iter().map(String::as_str).collect();
        assert_eq!(shared_description(&ten), "Weight");
        assert_eq!(shared_description(&["Alone 1"]), "Alone 1");
        assert_eq!(
            shared_description(&["Initial value of x[1]", "Initial value of x[2]"]),
            "Initial value of x"
        );
    }

    #[test]
    fn differing_units_are_named_by_element_ranges() {
        let units = [Some("m/s"), Some("m/s"), Some("m/s"), Some("rad/s"), None];
        assert_eq!(
            unit_ranges(&units),
            "elements 1-3 in m/s, 4 in rad/s, 5 in no unit"
        );
    }
}
