//! Writing a [`ModelDescription`] with `quick-xml`, which escapes attribute values.

use crate::doc::{base_unit, finish_document, flag, list, real, root, Doc};
use crate::{ModelDescription, ScalarVariable, Unknown, VariableType};
use quick_xml::events::BytesStart;

fn unknowns(doc: &mut Doc, element: &str, items: &[Unknown]) {
    // The schema requires at least one <Unknown> in each list that is present.
    if items.is_empty() {
        return;
    }
    doc.open(BytesStart::new(element));
    for u in items {
        let mut tag = BytesStart::new("Unknown");
        tag.push_attribute(("index", u.index.to_string().as_str()));
        if let Some(deps) = &u.dependencies {
            tag.push_attribute(("dependencies", list(deps).as_str()));
        }
        doc.empty(tag);
    }
    doc.close(element);
}

fn variable(doc: &mut Doc, v: &ScalarVariable) {
    let mut tag = BytesStart::new("ScalarVariable");
    tag.push_attribute(("name", v.name.as_str()));
    tag.push_attribute(("valueReference", v.value_reference.to_string().as_str()));
    tag.push_attribute(("description", v.description.as_str()));
    tag.push_attribute(("causality", v.causality.as_str()));
    tag.push_attribute(("variability", v.variability.as_str()));
    if let Some(initial) = v.initial {
        tag.push_attribute(("initial", initial.as_str()));
    }
    doc.open(tag);
    let mut elem = BytesStart::new(v.kind.type_name());
    match &v.kind {
        VariableType::Real {
            unit,
            min,
            max,
            nominal,
            start,
        } => {
            if let Some(unit) = unit {
                elem.push_attribute(("unit", unit.as_str()));
            }
            for (name, value) in [("min", min), ("max", max), ("nominal", nominal)] {
                if let Some(x) = value {
                    elem.push_attribute((name, real(*x).as_str()));
                }
            }
            if let Some(x) = start {
                elem.push_attribute(("start", real(*x).as_str()));
            }
        }
        VariableType::Integer { min, max, start } => {
            for (name, value) in [("min", min), ("max", max), ("start", start)] {
                if let Some(x) = value {
                    elem.push_attribute((name, x.to_string().as_str()));
                }
            }
        }
        VariableType::Boolean { start } => {
            if let Some(b) = start {
                elem.push_attribute(("start", flag(*b)));
            }
        }
        VariableType::String { start } => {
            if let Some(s) = start {
                elem.push_attribute(("start", s.as_str()));
            }
        }
    }
    doc.empty(elem);
    doc.close("ScalarVariable");
}

pub fn write(md: &ModelDescription) -> String {
    let mut doc = Doc::new();

    let mut root = root(
        "2.0",
        &md.model_name,
        ("guid", &md.guid),
        [
            &md.description,
            &md.author,
            &md.version,
            &md.license,
            &md.generation_tool,
        ],
    );
    root.push_attribute(("numberOfEventIndicators", "0"));
    doc.open(root);

    let cs = &md.co_simulation;
    let mut tag = BytesStart::new("CoSimulation");
    tag.push_attribute(("modelIdentifier", cs.model_identifier.as_str()));
    tag.push_attribute(("needsExecutionTool", flag(cs.needs_execution_tool)));
    tag.push_attribute((
        "canHandleVariableCommunicationStepSize",
        flag(cs.can_handle_variable_communication_step_size),
    ));
    tag.push_attribute(("canInterpolateInputs", flag(cs.can_interpolate_inputs)));
    tag.push_attribute((
        "maxOutputDerivativeOrder",
        cs.max_output_derivative_order.to_string().as_str(),
    ));
    tag.push_attribute(("canRunAsynchronuously", flag(cs.can_run_asynchronuously)));
    tag.push_attribute((
        "canBeInstantiatedOnlyOncePerProcess",
        flag(cs.can_be_instantiated_only_once_per_process),
    ));
    tag.push_attribute((
        "canNotUseMemoryManagementFunctions",
        flag(cs.can_not_use_memory_management_functions),
    ));
    tag.push_attribute(("canGetAndSetFMUstate", flag(cs.can_get_and_set_fmu_state)));
    tag.push_attribute(("canSerializeFMUstate", flag(cs.can_serialize_fmu_state)));
    tag.push_attribute((
        "providesDirectionalDerivative",
        flag(cs.provides_directional_derivative),
    ));
    doc.empty(tag);

    if !md.unit_definitions.is_empty() {
        doc.open(BytesStart::new("UnitDefinitions"));
        for unit in &md.unit_definitions {
            let mut tag = BytesStart::new("Unit");
            tag.push_attribute(("name", unit.name.as_str()));
            doc.open(tag);
            base_unit(&mut doc, unit.base_unit);
            doc.close("Unit");
        }
        doc.close("UnitDefinitions");
    }

    let ms = &md.model_structure;
    finish_document(
        doc,
        &md.log_categories,
        md.default_experiment.as_ref(),
        &md.model_variables,
        variable,
        |doc| {
            unknowns(doc, "Outputs", &ms.outputs);
            unknowns(doc, "InitialUnknowns", &ms.initial_unknowns);
        },
    )
}
