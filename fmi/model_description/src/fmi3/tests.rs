use super::*;
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

fn float64(
    unit: Option<&str>,
    display_unit: Option<&str>,
    start: Option<Vec<f64>>,
) -> VariableType {
    VariableType::Float64 {
        unit: unit.map(str::to_string),
        display_unit: display_unit.map(str::to_string),
        min: None,
        max: None,
        nominal: None,
        start,
    }
}

fn var(
    name: &str,
    value_reference: u32,
    causality: Causality,
    variability: Variability,
    kind: VariableType,
) -> Variable {
    Variable {
        name: name.into(),
        value_reference,
        description: format!("the {name} variable"),
        causality,
        variability,
        initial: None,
        kind,
        dimensions: vec![],
    }
}

/// Every variable type, a 2 x n array, a String array, both kinds of dependency list and a
/// unit with a display unit.
fn sample() -> ModelDescription {
    let mut n = var(
        "n",
        1,
        Causality::StructuralParameter,
        Variability::Fixed,
        VariableType::UInt64 {
            min: Some(1),
            max: Some(10),
            start: Some(vec![3]),
        },
    );
    n.initial = Some(Initial::Exact);
    let mut q = var(
        "q",
        2,
        Causality::Input,
        Variability::Continuous,
        float64(
            Some("rad"),
            Some("deg"),
            Some(vec![0.1, -2.5, 1e-300, 3.0, 4.0, 5.0]),
        ),
    );
    q.dimensions = vec![Dimension::Fixed(2), Dimension::Variable(1)];
    let mut tau = var(
        "tau",
        3,
        Causality::Output,
        Variability::Continuous,
        VariableType::Float64 {
            unit: Some("N.m".into()),
            display_unit: None,
            min: Some(f64::NEG_INFINITY),
            max: Some(f64::INFINITY),
            nominal: Some(2.5),
            start: None,
        },
    );
    tau.initial = Some(Initial::Calculated);
    let mut labels = var(
        "labels",
        6,
        Causality::Parameter,
        Variability::Fixed,
        VariableType::String {
            start: Some(vec!["a b".into(), "<c> & \"d\"".into()]),
        },
    );
    labels.dimensions = vec![Dimension::Fixed(2)];
    ModelDescription {
        model_name: "sample".into(),
        instantiation_token: "{0000-token}".into(),
        description: "a <sample>".into(),
        author: "a".into(),
        version: "1".into(),
        license: "MIT".into(),
        generation_tool: "t".into(),
        co_simulation: CoSimulation {
            model_identifier: "sample".into(),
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
        },
        unit_definitions: vec![],
        log_categories: vec![LogCategory {
            name: "logAll".into(),
            description: "all".into(),
        }],
        default_experiment: Some(DefaultExperiment {
            start_time: 0.0,
            stop_time: 1.0,
            tolerance: None,
            step_size: 1e-3,
        }),
        model_variables: vec![
            var(
                "time",
                0,
                Causality::Independent,
                Variability::Continuous,
                float64(Some("s"), None, None),
            ),
            n,
            q,
            tau,
            var(
                "count",
                4,
                Causality::Parameter,
                Variability::Fixed,
                VariableType::Int32 {
                    min: Some(-10),
                    max: Some(10),
                    start: Some(vec![-4]),
                },
            ),
            var(
                "enabled",
                5,
                Causality::Input,
                Variability::Discrete,
                VariableType::Boolean {
                    start: Some(vec![true]),
                },
            ),
            labels,
            var(
                "mode",
                7,
                Causality::Output,
                Variability::Discrete,
                VariableType::Boolean { start: None },
            ),
        ],
        model_structure: ModelStructure {
            outputs: vec![
                Unknown {
                    value_reference: 3,
                    dependencies: Some(vec![2, 5]),
                },
                Unknown {
                    value_reference: 7,
                    dependencies: Some(vec![]),
                },
            ],
            initial_unknowns: vec![Unknown {
                value_reference: 3,
                dependencies: None,
            }],
        },
    }
}

fn derived() -> ModelDescription {
    let mut md = sample();
    md.derive_unit_definitions().unwrap();
    md
}

/// One element of a parsed document: its path from the root and its attributes.
#[derive(Debug)]
struct El {
    path: String,
    attrs: Vec<(String, String)>,
}

impl El {
    fn get(&self, name: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }

    fn attr(&self, name: &str) -> &str {
        self.get(name)
            .unwrap_or_else(|| panic!("{} has no attribute {name}: {:?}", self.path, self.attrs))
    }
}

fn element(stack: &[String], e: &BytesStart<'_>) -> (String, El) {
    let name = String::from_utf8(e.name().as_ref().to_vec()).unwrap();
    let mut path = stack.join("/");
    if !path.is_empty() {
        path.push('/');
    }
    path.push_str(&name);
    let attrs = e
        .attributes()
        .map(|a| {
            let a = a.unwrap();
            (
                String::from_utf8(a.key.as_ref().to_vec()).unwrap(),
                a.unescape_value().unwrap().into_owned(),
            )
        })
        .collect();
    (name, El { path, attrs })
}

/// The elements in document order, so that tests can check order as well as content.
fn parse(xml: &str) -> Vec<El> {
    let mut reader = Reader::from_str(xml);
    let mut stack: Vec<String> = Vec::new();
    let mut out = Vec::new();
    loop {
        match reader.read_event().expect("well-formed XML") {
            Event::Start(e) => {
                let (name, el) = element(&stack, &e);
                out.push(el);
                stack.push(name);
            }
            Event::Empty(e) => out.push(element(&stack, &e).1),
            Event::End(_) => {
                stack.pop();
            }
            Event::Eof => break,
            _ => {}
        }
    }
    out
}

fn find<'a>(els: &'a [El], path: &str, name: &str) -> &'a El {
    els.iter()
        .find(|e| e.path == path && e.get("name") == Some(name))
        .unwrap_or_else(|| panic!("no {path} named {name}"))
}

/// The elements directly below the element at `parent_index`.
fn children(els: &[El], parent_index: usize) -> Vec<&El> {
    let parent = &els[parent_index].path;
    let prefix = format!("{parent}/");
    els[parent_index + 1..]
        .iter()
        .take_while(|e| e.path.starts_with(&prefix))
        .filter(|e| !e.path[prefix.len()..].contains('/'))
        .collect()
}

fn index_of(els: &[El], path: &str, name: &str) -> usize {
    els.iter()
        .position(|e| e.path == path && e.get("name") == Some(name))
        .unwrap()
}

const VAR: &str = "fmiModelDescription/ModelVariables";

#[test]
fn root_and_element_order_follow_the_schema() {
    let els = parse(&derived().to_xml());
    let root = &els[0];
    assert_eq!(root.path, "fmiModelDescription");
    assert_eq!(root.attr("fmiVersion"), "3.0");
    assert_eq!(root.attr("instantiationToken"), "{0000-token}");
    assert_eq!(root.attr("description"), "a <sample>");
    assert!(root.get("guid").is_none());
    let top: Vec<&str> = children(&els, 0).iter().map(|e| e.path.as_str()).collect();
    let top: Vec<&str> = top
        .iter()
        .map(|p| &p["fmiModelDescription/".len()..])
        .collect();
    assert_eq!(
        top,
        [
            "CoSimulation",
            "UnitDefinitions",
            "LogCategories",
            "DefaultExperiment",
            "ModelVariables",
            "ModelStructure"
        ]
    );
    assert!(derived()
        .to_xml()
        .starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>"));
}

#[test]
fn every_co_simulation_flag_is_written() {
    let els = parse(&sample().to_xml());
    let cs = els
        .iter()
        .find(|e| e.path == "fmiModelDescription/CoSimulation")
        .unwrap();
    assert_eq!(cs.attr("modelIdentifier"), "sample");
    assert_eq!(cs.attr("canHandleVariableCommunicationStepSize"), "true");
    assert_eq!(cs.attr("maxOutputDerivativeOrder"), "0");
    assert_eq!(cs.attr("canGetAndSetFMUState"), "true");
    assert_eq!(cs.attr("canSerializeFMUState"), "true");
    for name in [
        "providesIntermediateUpdate",
        "mightReturnEarlyFromDoStep",
        "canReturnEarlyAfterIntermediateUpdate",
        "hasEventMode",
        "providesEvaluateDiscreteStates",
        "providesDirectionalDerivatives",
        "providesAdjointDerivatives",
        "providesPerElementDependencies",
        "canBeInstantiatedOnlyOncePerProcess",
        "needsExecutionTool",
    ] {
        assert_eq!(cs.attr(name), "false", "{name}");
    }
    assert_eq!(cs.attrs.len(), 15);
}

#[test]
fn variables_carry_their_type_attributes() {
    let els = parse(&sample().to_xml());
    let time = find(&els, &format!("{VAR}/Float64"), "time");
    assert_eq!(time.attr("causality"), "independent");
    assert_eq!(time.attr("unit"), "s");
    assert!(time.get("start").is_none());

    let tau = find(&els, &format!("{VAR}/Float64"), "tau");
    assert_eq!(tau.attr("valueReference"), "3");
    assert_eq!(tau.attr("initial"), "calculated");
    assert_eq!(tau.attr("min"), "-INF");
    assert_eq!(tau.attr("max"), "INF");
    assert_eq!(tau.attr("nominal"), "2.5");
    assert_eq!(tau.attr("unit"), "N.m");

    let n = find(&els, &format!("{VAR}/UInt64"), "n");
    assert_eq!(n.attr("causality"), "structuralParameter");
    assert_eq!(n.attr("variability"), "fixed");
    assert_eq!(
        (n.attr("min"), n.attr("max"), n.attr("start")),
        ("1", "10", "3")
    );

    let count = find(&els, &format!("{VAR}/Int32"), "count");
    assert_eq!(count.attr("start"), "-4");
    assert_eq!(count.attr("min"), "-10");

    let enabled = find(&els, &format!("{VAR}/Boolean"), "enabled");
    assert_eq!(enabled.attr("start"), "true");
    assert_eq!(enabled.attr("description"), "the enabled variable");
    let mode = find(&els, &format!("{VAR}/Boolean"), "mode");
    assert!(mode.get("start").is_none());
}

#[test]
fn arrays_write_dimensions_and_start_lists() {
    let md = sample();
    let els = parse(&md.to_xml());
    let q = find(&els, &format!("{VAR}/Float64"), "q");
    assert_eq!(q.attr("displayUnit"), "deg");
    let start: Vec<f64> = q
        .attr("start")
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    let VariableType::Float64 {
        start: Some(expected),
        ..
    } = &md.model_variables[2].kind
    else {
        unreachable!()
    };
    // Exact round trip of every element, including 0.1 and a subnormal-range value.
    assert_eq!(
        start.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        expected.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    let dims = children(&els, index_of(&els, &format!("{VAR}/Float64"), "q"));
    assert_eq!(dims.len(), 2);
    assert_eq!(dims[0].path, format!("{VAR}/Float64/Dimension"));
    assert_eq!(dims[0].attrs, [("start".to_string(), "2".to_string())]);
    assert_eq!(
        dims[1].attrs,
        [("valueReference".to_string(), "1".to_string())]
    );

    let labels = find(&els, &format!("{VAR}/String"), "labels");
    assert!(labels.get("start").is_none());
    let kids = children(&els, index_of(&els, &format!("{VAR}/String"), "labels"));
    let names: Vec<&str> = kids
        .iter()
        .map(|e| e.path.rsplit('/').next().unwrap())
        .collect();
    assert_eq!(names, ["Dimension", "Start", "Start"]);
    assert_eq!(kids[1].attr("value"), "a b");
    assert_eq!(kids[2].attr("value"), "<c> & \"d\"");
}

#[test]
fn model_structure_writes_empty_and_absent_dependencies() {
    let els = parse(&sample().to_xml());
    let ms = els
        .iter()
        .position(|e| e.path == "fmiModelDescription/ModelStructure")
        .unwrap();
    let kids = children(&els, ms);
    let summary: Vec<(&str, &str, Option<&str>)> = kids
        .iter()
        .map(|e| {
            (
                e.path.rsplit('/').next().unwrap(),
                e.attr("valueReference"),
                e.get("dependencies"),
            )
        })
        .collect();
    assert_eq!(
        summary,
        [
            ("Output", "3", Some("2 5")),
            ("Output", "7", Some("")),
            ("InitialUnknown", "3", None),
        ]
    );
    assert!(kids.iter().all(|e| e.get("dependenciesKind").is_none()));
}

#[test]
fn units_and_display_units_are_derived() {
    let md = derived();
    let names: Vec<&str> = md
        .unit_definitions
        .iter()
        .map(|u| u.name.as_str())
        .collect();
    assert_eq!(names, ["N.m", "rad", "s"]);
    let els = parse(&md.to_xml());
    let units = "fmiModelDescription/UnitDefinitions/Unit";
    let rad = index_of(&els, units, "rad");
    let kids = children(&els, rad);
    assert_eq!(kids[0].path, format!("{units}/BaseUnit"));
    assert_eq!(kids[0].attrs, [("rad".to_string(), "1".to_string())]);
    assert_eq!(kids[1].path, format!("{units}/DisplayUnit"));
    assert_eq!(kids[1].attr("name"), "deg");
    let factor: f64 = kids[1].attr("factor").parse().unwrap();
    assert_eq!(factor, 180.0 / std::f64::consts::PI);
    assert_eq!(kids[1].attr("offset"), "0.0");
    assert_eq!(children(&els, index_of(&els, units, "N.m")).len(), 1);
}

#[test]
fn unit_derivation_names_the_variable() {
    let cases = [
        (
            float64(Some("furlong"), None, None),
            "unknown unit 'furlong'",
        ),
        (
            float64(Some("rad"), Some("grad"), None),
            "unknown display unit 'grad'",
        ),
        (
            float64(Some("m"), Some("deg"), None),
            "is for unit 'rad', not 'm'",
        ),
        (float64(None, Some("deg"), None), "without a unit"),
    ];
    for (kind, expected) in cases {
        let mut md = sample();
        md.model_variables[3].kind = kind;
        let err = md.derive_unit_definitions().unwrap_err();
        assert!(err.contains("'tau'") && err.contains(expected), "{err}");
    }
}

#[test]
fn display_units_on_offer() {
    assert_eq!(display_unit_of("deg").unwrap().0, "rad");
    assert_eq!(display_unit_of("deg/s").unwrap().0, "rad/s");
    let (unit, d) = display_unit_of("deg/s2").unwrap();
    assert_eq!((unit, d.name.as_str(), d.offset), ("rad/s2", "deg/s2", 0.0));
    assert!(display_unit_of("rad").is_none());
}

#[test]
fn initial_is_never_written_for_the_independent_variable() {
    let mut md = sample();
    md.model_variables[0].initial = Some(Initial::Exact);
    let els = parse(&md.to_xml());
    assert!(find(&els, &format!("{VAR}/Float64"), "time")
        .get("initial")
        .is_none());
    assert!(md.validate().unwrap_err().contains("'time'"));
}

#[test]
fn schema_accepts_the_sample() {
    let Some(schemas) = std::env::var_os("FLEXARM_SCHEMAS") else {
        println!("skipped: FLEXARM_SCHEMAS is not set");
        return;
    };
    let xsd = std::path::Path::new(&schemas).join("fmi3/fmi3ModelDescription.xsd");
    let file = std::env::temp_dir().join(format!("fmi3-md-{}.xml", std::process::id()));
    std::fs::write(&file, derived().to_xml()).unwrap();
    let run = std::process::Command::new("xmllint")
        .arg("--noout")
        .arg("--schema")
        .arg(&xsd)
        .arg(&file)
        .output();
    let _ = std::fs::remove_file(&file);
    let out = match run {
        Ok(out) => out,
        Err(e) => {
            println!("skipped: cannot run xmllint: {e}");
            return;
        }
    };
    assert!(
        out.status.success(),
        "xmllint refused the sample:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_sample_is_valid() {
    assert_eq!(derived().validate(), Ok(()));
}

/// Applies `change` to the sample and expects `validate` to refuse it naming `culprit`.
fn refused(change: impl FnOnce(&mut ModelDescription), culprit: &str) {
    let mut md = sample();
    change(&mut md);
    let err = md.validate().unwrap_err();
    assert!(err.contains(culprit), "{err} does not name {culprit}");
}

#[test]
fn duplicate_value_reference_is_refused() {
    refused(|md| md.model_variables[6].value_reference = 4, "'labels'");
}

#[test]
fn duplicate_name_is_refused() {
    refused(|md| md.model_variables[6].name = "count".into(), "'count'");
}

#[test]
fn a_second_independent_variable_is_refused() {
    refused(
        |md| {
            md.model_variables.push(var(
                "t2",
                8,
                Causality::Independent,
                Variability::Continuous,
                float64(None, None, None),
            ))
        },
        "t2",
    );
}

#[test]
fn missing_independent_variable_is_refused() {
    refused(
        |md| md.model_variables[0].causality = Causality::Local,
        "independent",
    );
}

#[test]
fn dimension_must_refer_to_a_uint64_structural_parameter() {
    refused(
        |md| md.model_variables[2].dimensions[1] = Dimension::Variable(4),
        "'q'",
    );
    refused(
        |md| md.model_variables[2].dimensions[1] = Dimension::Variable(99),
        "'q'",
    );
    refused(
        |md| md.model_variables[1].causality = Causality::Parameter,
        "'q'",
    );
}

#[test]
fn unknowns_must_refer_to_outputs() {
    refused(
        |md| md.model_structure.outputs[0].value_reference = 4,
        "'count'",
    );
    refused(
        |md| md.model_structure.initial_unknowns[0].value_reference = 99,
        "99",
    );
    refused(
        |md| md.model_structure.outputs[1].dependencies = Some(vec![42]),
        "'mode'",
    );
    refused(
        |md| md.model_structure.outputs.pop().map(drop).unwrap(),
        "'mode'",
    );
}

#[test]
fn start_length_must_match_the_array_size() {
    refused(
        |md| {
            if let VariableType::Float64 { start, .. } = &mut md.model_variables[2].kind {
                start.as_mut().unwrap().pop();
            }
        },
        "'q'",
    );
    refused(
        |md| {
            md.model_variables[6].kind = VariableType::String {
                start: Some(vec!["a".into(), "b".into(), "c".into()]),
            }
        },
        "'labels'",
    );
}

#[test]
fn initial_outside_the_table_is_refused() {
    refused(
        |md| md.model_variables[4].initial = Some(Initial::Calculated),
        "'count'",
    );
}
