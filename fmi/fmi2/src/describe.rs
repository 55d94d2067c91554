//! The modelDescription of a model, derived from its variable table.

use crate::logger::{layer_category_description, LAYER_CATEGORIES};
use crate::model::{Data, Model};
use crate::variables::{Binding, Causality, Dependencies, Initial, Variables};
use model_description as md;

/// Capabilities of every FMU made with this layer; the C API implements exactly these.
fn capabilities(model_identifier: &str) -> md::CoSimulation {
    md::CoSimulation {
        model_identifier: model_identifier.to_string(),
        can_handle_variable_communication_step_size: true,
        can_interpolate_inputs: false,
        max_output_derivative_order: 0,
        can_run_asynchronuously: false,
        can_be_instantiated_only_once_per_process: false,
        // Rust manages its own memory; the host's allocator callbacks are not used.
        can_not_use_memory_management_functions: true,
        can_get_and_set_fmu_state: true,
        can_serialize_fmu_state: true,
        provides_directional_derivative: false,
        needs_execution_tool: false,
    }
}

/// The variables named in `deps` as `reference` makes of their value references, sorted
/// and each once (FMI 2.0: 1-based indices; FMI 3.0: the value references of their arrays).
pub fn dependency_references<M: 'static, T: Ord>(
    table: &Variables<M>,
    deps: &Dependencies,
    reference: impl Fn(u32) -> T,
) -> Option<Vec<T>> {
    deps.as_ref().map(|names| {
        let mut references: Vec<T> = names
            .iter()
            .map(|n| reference(table.by_name(n).expect("validated table").0))
            .collect();
        references.sort_unstable();
        references.dedup();
        references
    })
}

fn dependency_indices<M: 'static>(table: &Variables<M>, deps: &Dependencies) -> Option<Vec<usize>> {
    dependency_references(table, deps, |vr| vr as usize + 1)
}

/// Builds the description. `start_model` supplies the start values (a freshly instantiated
/// model); without it the start values are left out, which is enough for the GUID.
pub fn describe<M: Model>(
    table: &Variables<Data<M>>,
    start_model: Option<&Data<M>>,
) -> md::ModelDescription {
    let info = M::info();
    let mut variables = Vec::with_capacity(table.len());
    let mut outputs = Vec::new();
    let mut initial_unknowns = Vec::new();
    for (i, v) in table.iter().enumerate() {
        // The standard: start is required for inputs and for initial exact/approx, and
        // forbidden for initial calculated.
        let has_start = v.causality == Causality::Input
            || matches!(v.initial, Some(Initial::Exact | Initial::Approx));
        let start = start_model.filter(|_| has_start);
        let kind = match &v.binding {
            Binding::Real {
                access,
                unit,
                nominal,
            } => md::VariableType::Real {
                unit: unit.map(str::to_string),
                min: access.min,
                max: access.max,
                nominal: *nominal,
                start: start.map(|m| (access.get)(m)),
            },
            Binding::Integer(a) => md::VariableType::Integer {
                min: a.min,
                max: a.max,
                start: start.map(|m| (a.get)(m)),
            },
            Binding::Boolean(a) => md::VariableType::Boolean {
                start: start.map(|m| (a.get)(m)),
            },
            Binding::String(a) => md::VariableType::String {
                start: start.map(|m| (a.get)(m)),
            },
        };
        variables.push(md::ScalarVariable {
            name: v.name.clone(),
            value_reference: i as u32,
            description: v.description.clone(),
            causality: v.causality,
            variability: v.variability,
            initial: v.initial.filter(|_| v.causality != Causality::Input),
            kind,
        });
        if v.causality == Causality::Output {
            outputs.push(md::Unknown {
                index: i + 1,
                dependencies: dependency_indices(table, &v.output_dependencies),
            });
        }
        if v.is_initial_unknown() {
            initial_unknowns.push(md::Unknown {
                index: i + 1,
                dependencies: dependency_indices(table, &v.initial_dependencies),
            });
        }
    }
    let mut description = md::ModelDescription {
        model_name: info.model_identifier.to_string(),
        guid: String::new(),
        description: info.description.to_string(),
        author: "flexarm-fmu developers".to_string(),
        version: info.version.to_string(),
        license: "MIT OR Apache-2.0".to_string(),
        generation_tool: format!("flexarm-fmu fmi2 layer {}", env!("CARGO_PKG_VERSION")),
        co_simulation: capabilities(info.model_identifier),
        unit_definitions: Vec::new(),
        log_categories: log_categories::<M>("fmi2"),
        default_experiment: Some(default_experiment::<M>()),
        model_variables: variables,
        model_structure: md::ModelStructure {
            outputs,
            initial_unknowns,
        },
    };
    description.guid = description.interface_guid();
    description
}

/// The log categories of `M`'s modelDescription: the layer's, their statuses named with
/// `status_prefix` ("fmi2", "fmi3"), then the model's.
pub fn log_categories<M: Model>(status_prefix: &str) -> Vec<md::LogCategory> {
    let layer = LAYER_CATEGORIES
        .iter()
        .map(|&(name, category)| (name, layer_category_description(category, status_prefix)));
    let model = M::info()
        .log_categories
        .iter()
        .map(|&(name, description)| (name, description.to_string()));
    layer
        .chain(model)
        .map(|(name, description)| md::LogCategory {
            name: name.to_string(),
            description,
        })
        .collect()
}

/// `M`'s default experiment as the modelDescription writes it (both standards' is the
/// same element).
pub fn default_experiment<M: Model>() -> md::DefaultExperiment {
    let e = M::info().default_experiment;
    md::DefaultExperiment {
        start_time: e.start_time,
        stop_time: e.stop_time,
        tolerance: e.tolerance,
        step_size: e.step_size,
    }
}

/// The table of `M`, validated.
pub fn table<M: Model>() -> Result<Variables<Data<M>>, String> {
    let mut table = Variables::default();
    M::declare(&mut table);
    table.validate()?;
    Ok(table)
}

/// The complete modelDescription.xml of `M`, with start values from `start_model`.
pub fn model_description_xml<M: Model>(start_model: &Data<M>) -> Result<String, String> {
    let table = table::<M>()?;
    let mut description = describe(&table, Some(start_model));
    description.derive_unit_definitions()?;
    Ok(description.to_xml())
}

/// The GUID of `M`'s interface.
pub fn guid<M: Model>() -> Result<String, String> {
    Ok(describe(&table::<M>()?, None).guid)
}
