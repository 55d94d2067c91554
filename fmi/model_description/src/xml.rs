//! Writing a [`ModelDescription`] with `quick-xml`, which escapes attribute values.

use crate::{ModelDescription, ScalarVariable, Unknown, VariableType};
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;

/// Shortest decimal text that parses back to the same `f64` (Rust's `Display` for floats
/// guarantees the round trip); infinities are written the way the XML Schema `double` type
/// spells them.
fn real(x: f64) -> String {
    if x == f64::INFINITY {
        "INF".into()
    } else if x == f64::NEG_INFINITY {
        "-INF".into()
    } else {
        format!("{x:?}")
    }
}

fn flag(b: bool) -> &'static str {
    if b {
        "true"
    } else {
        "false"
    }
}

struct Doc {
    w: Writer<Vec<u8>>,
}

impl Doc {
    fn emit(&mut self, event: Event<'_>) {
        // Writing into a Vec<u8> cannot fail.
        self.w.write_event(event).expect("write to memory");
    }

    fn empty(&mut self, tag: BytesStart<'_>) {
        self.emit(Event::Empty(tag));
    }

    fn open(&mut self, tag: BytesStart<'_>) {
        self.emit(Event::Start(tag));
    }

    fn close(&mut self, name: &str) {
        self.emit(Event::End(BytesEnd::new(name)));
    }
}

fn unknowns(doc: &mut Doc, element: &str, list: &[Unknown]) {
    // The schema requires at least one <Unknown> in each list that is present.
    if list.is_empty() {
        return;
    }
    doc.open(BytesStart::new(element));
    for u in list {
        let mut tag = BytesStart::new("Unknown");
        tag.push_attribute(("index", u.index.to_string().as_str()));
        if let Some(deps) = &u.dependencies {
            let text: Vec<String> = deps.iter().map(|d| d.to_string()).collect();
            tag.push_attribute(("dependencies", text.join(" ").as_str()));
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
    let mut doc = Doc {
        w: Writer::new_with_indent(Vec::new(), b' ', 2),
    };
    doc.emit(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));

    let mut root = BytesStart::new("fmiModelDescription");
    root.push_attribute(("fmiVersion", "2.0"));
    root.push_attribute(("modelName", md.model_name.as_str()));
    root.push_attribute(("guid", md.guid.as_str()));
    root.push_attribute(("description", md.description.as_str()));
    root.push_attribute(("author", md.author.as_str()));
    root.push_attribute(("version", md.version.as_str()));
    root.push_attribute(("license", md.license.as_str()));
    root.push_attribute(("generationTool", md.generation_tool.as_str()));
    root.push_attribute(("variableNamingConvention", "structured"));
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
            let b = unit.base_unit;
            let mut base = BytesStart::new("BaseUnit");
            for (name, exponent) in [
                ("kg", b.kg),
                ("m", b.m),
                ("s", b.s),
                ("A", b.a),
                ("K", b.k),
                ("mol", b.mol),
                ("cd", b.cd),
                ("rad", b.rad),
            ] {
                if exponent != 0 {
                    base.push_attribute((name, exponent.to_string().as_str()));
                }
            }
            doc.empty(base);
            doc.close("Unit");
        }
        doc.close("UnitDefinitions");
    }

    if !md.log_categories.is_empty() {
        doc.open(BytesStart::new("LogCategories"));
        for c in &md.log_categories {
            let mut tag = BytesStart::new("Category");
            tag.push_attribute(("name", c.name.as_str()));
            tag.push_attribute(("description", c.description.as_str()));
            doc.empty(tag);
        }
        doc.close("LogCategories");
    }

    if let Some(e) = &md.default_experiment {
        let mut tag = BytesStart::new("DefaultExperiment");
        tag.push_attribute(("startTime", real(e.start_time).as_str()));
        tag.push_attribute(("stopTime", real(e.stop_time).as_str()));
        if let Some(tol) = e.tolerance {
            tag.push_attribute(("tolerance", real(tol).as_str()));
        }
        tag.push_attribute(("stepSize", real(e.step_size).as_str()));
        doc.empty(tag);
    }

    doc.open(BytesStart::new("ModelVariables"));
    for v in &md.model_variables {
        variable(&mut doc, v);
    }
    doc.close("ModelVariables");

    doc.open(BytesStart::new("ModelStructure"));
    unknowns(&mut doc, "Outputs", &md.model_structure.outputs);
    unknowns(
        &mut doc,
        "InitialUnknowns",
        &md.model_structure.initial_unknowns,
    );
    doc.close("ModelStructure");

    doc.close("fmiModelDescription");
    let mut bytes = doc.w.into_inner();
    bytes.push(b'\n');
    String::from_utf8(bytes).expect("quick-xml writes UTF-8")
}
