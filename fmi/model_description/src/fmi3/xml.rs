//! Writing an FMI 3.0 [`ModelDescription`]; element order follows `fmi3ModelDescription.xsd`
//! (a sequence there, so an importer validating against it refuses any other order).

use super::{Causality, Dimension, ModelDescription, Unit, Unknown, Variable, VariableType};
use crate::doc::{base_unit, finish_document, flag, list, real, root, Doc};
use quick_xml::events::BytesStart;

fn unknowns(doc: &mut Doc, element: &str, items: &[Unknown]) {
    for u in items {
        let mut tag = BytesStart::new(element);
        tag.push_attribute(("valueReference", u.value_reference.to_string().as_str()));
        if let Some(deps) = &u.dependencies {
            tag.push_attribute(("dependencies", list(deps).as_str()));
        }
        doc.empty(tag);
    }
}

fn unit_definitions(doc: &mut Doc, units: &[Unit]) {
    // The schema requires at least one <Unit> inside <UnitDefinitions>.
    if units.is_empty() {
        return;
    }
    doc.open(BytesStart::new("UnitDefinitions"));
    for unit in units {
        let mut tag = BytesStart::new("Unit");
        tag.push_attribute(("name", unit.name.as_str()));
        doc.open(tag);
        base_unit(doc, unit.base_unit);
        for d in &unit.display_units {
            let mut tag = BytesStart::new("DisplayUnit");
            tag.push_attribute(("name", d.name.as_str()));
            tag.push_attribute(("factor", real(d.factor).as_str()));
            tag.push_attribute(("offset", real(d.offset).as_str()));
            doc.empty(tag);
        }
        doc.close("Unit");
    }
    doc.close("UnitDefinitions");
}

/// The type-specific attributes, in the order the schema declares them.
fn type_attributes(tag: &mut BytesStart<'_>, kind: &VariableType) {
    fn push<T: ToString>(tag: &mut BytesStart<'_>, name: &str, value: &Option<T>) {
        if let Some(x) = value {
            tag.push_attribute((name, x.to_string().as_str()));
        }
    }
    match kind {
        VariableType::Float64 {
            unit,
            display_unit,
            min,
            max,
            nominal,
            start,
        } => {
            push(tag, "unit", unit);
            push(tag, "displayUnit", display_unit);
            for (name, value) in [("min", min), ("max", max), ("nominal", nominal)] {
                push(tag, name, &value.map(real));
            }
            push(
                tag,
                "start",
                &start.as_ref().map(|s| list(s.iter().map(|x| real(*x)))),
            );
        }
        VariableType::Int32 { min, max, start } => {
            push(tag, "min", min);
            push(tag, "max", max);
            push(tag, "start", &start.as_ref().map(list));
        }
        VariableType::UInt64 { min, max, start } => {
            push(tag, "min", min);
            push(tag, "max", max);
            push(tag, "start", &start.as_ref().map(list));
        }
        VariableType::Boolean { start } => {
            push(
                tag,
                "start",
                &start.as_ref().map(|s| list(s.iter().map(|b| flag(*b)))),
            );
        }
        // Written as <Start> children.
        VariableType::String { .. } => {}
    }
}

fn variable(doc: &mut Doc, v: &Variable) {
    let name = v.kind.type_name();
    let mut tag = BytesStart::new(name);
    tag.push_attribute(("name", v.name.as_str()));
    tag.push_attribute(("valueReference", v.value_reference.to_string().as_str()));
    tag.push_attribute(("description", v.description.as_str()));
    tag.push_attribute(("causality", v.causality.as_str()));
    tag.push_attribute(("variability", v.variability.as_str()));
    // 2.4.7.5: the independent variable's start comes from fmi3EnterInitializationMode, so
    // `initial` must not be given for it.
    if let Some(initial) = v.initial.filter(|_| v.causality != Causality::Independent) {
        tag.push_attribute(("initial", initial.as_str()));
    }
    type_attributes(&mut tag, &v.kind);

    let strings = match &v.kind {
        VariableType::String { start: Some(s) } => s.as_slice(),
        _ => &[],
    };
    if v.dimensions.is_empty() && strings.is_empty() {
        doc.empty(tag);
        return;
    }
    doc.open(tag);
    // The schema's sequence: <Dimension>s before <Start>s.
    for d in &v.dimensions {
        let mut tag = BytesStart::new("Dimension");
        match d {
            Dimension::Fixed(n) => tag.push_attribute(("start", n.to_string().as_str())),
            Dimension::Variable(vr) => {
                tag.push_attribute(("valueReference", vr.to_string().as_str()))
            }
        }
        doc.empty(tag);
    }
    for s in strings {
        let mut tag = BytesStart::new("Start");
        tag.push_attribute(("value", s.as_str()));
        doc.empty(tag);
    }
    doc.close(name);
}

pub fn write(md: &ModelDescription) -> String {
    let mut doc = Doc::new();

    let root = root(
        "3.0",
        &md.model_name,
        ("instantiationToken", &md.instantiation_token),
        [
            &md.description,
            &md.author,
            &md.version,
            &md.license,
            &md.generation_tool,
        ],
    );
    doc.open(root);

    let cs = &md.co_simulation;
    let mut tag = BytesStart::new("CoSimulation");
    tag.push_attribute(("modelIdentifier", cs.model_identifier.as_str()));
    for (name, value) in [
        ("needsExecutionTool", cs.needs_execution_tool),
        (
            "canBeInstantiatedOnlyOncePerProcess",
            cs.can_be_instantiated_only_once_per_process,
        ),
        ("canGetAndSetFMUState", cs.can_get_and_set_fmu_state),
        ("canSerializeFMUState", cs.can_serialize_fmu_state),
        (
            "providesDirectionalDerivatives",
            cs.provides_directional_derivatives,
        ),
        (
            "providesAdjointDerivatives",
            cs.provides_adjoint_derivatives,
        ),
        (
            "providesPerElementDependencies",
            cs.provides_per_element_dependencies,
        ),
        (
            "canHandleVariableCommunicationStepSize",
            cs.can_handle_variable_communication_step_size,
        ),
    ] {
        tag.push_attribute((name, flag(value)));
    }
    tag.push_attribute((
        "maxOutputDerivativeOrder",
        cs.max_output_derivative_order.to_string().as_str(),
    ));
    for (name, value) in [
        (
            "providesIntermediateUpdate",
            cs.provides_intermediate_update,
        ),
        (
            "mightReturnEarlyFromDoStep",
            cs.might_return_early_from_do_step,
        ),
        (
            "canReturnEarlyAfterIntermediateUpdate",
            cs.can_return_early_after_intermediate_update,
        ),
        ("hasEventMode", cs.has_event_mode),
        (
            "providesEvaluateDiscreteStates",
            cs.provides_evaluate_discrete_states,
        ),
    ] {
        tag.push_attribute((name, flag(value)));
    }
    doc.empty(tag);

    unit_definitions(&mut doc, &md.unit_definitions);
    let ms = &md.model_structure;
    finish_document(
        doc,
        &md.log_categories,
        md.default_experiment.as_ref(),
        &md.model_variables,
        variable,
        |doc| {
            unknowns(doc, "Output", &ms.outputs);
            unknowns(doc, "InitialUnknown", &ms.initial_unknowns);
        },
    )
}
