//! The Co-Simulation `modelDescription.xml` of FMI 2.0 (the crate root) and of FMI 3.0
//! ([`fmi3`]) as typed data, each written to XML.
//!
//! This crate knows nothing about any model: the `fmi2` crate fills a [`ModelDescription`]
//! from a model's variable table, and [`ModelDescription::to_xml`] writes it; an FMI 3.0
//! layer does the same with [`fmi3::ModelDescription`]. The types follow the schema of each
//! standard (FMI 2.0 section 2.2, FMI 3.0 sections 2.4 and 4.4, "FMI Description Schema")
//! closely enough that every attribute written here has the name and meaning the standard
//! gives it. What both versions define alike (`variability`, `initial`, log categories, the
//! default experiment, base units, number text) is defined once, here and in the shared
//! writer helpers, so the two outputs cannot drift apart.
//!
//! The `fmi-schema` crate was considered and not used: its FMI 2.0 types have no `unit`,
//! `min`, `max` or `nominal` on a Real variable, no `start` on a String variable, cannot
//! express an empty `dependencies` list (an output without direct feedthrough), and always
//! write empty `<Derivatives/>`/`<InitialUnknowns/>` elements that the schema forbids.

mod doc;
pub mod fmi3;
mod units;
mod xml;

pub use units::{base_unit_of, BaseUnit};

use sha2::{Digest, Sha256};

/// `causality` of a ScalarVariable (FMI 2.0, 2.2.7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

/// `variability` of a ScalarVariable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

/// `initial` of a ScalarVariable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Initial {
    Exact,
    Approx,
    Calculated,
}

impl Causality {
    pub fn as_str(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::CalculatedParameter => "calculatedParameter",
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Local => "local",
            Causality::Independent => "independent",
        }
    }
}

impl Variability {
    pub fn as_str(self) -> &'static str {
        match self {
            Variability::Constant => "constant",
            Variability::Fixed => "fixed",
            Variability::Tunable => "tunable",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        }
    }
}

impl Initial {
    pub fn as_str(self) -> &'static str {
        match self {
            Initial::Exact => "exact",
            Initial::Approx => "approx",
            Initial::Calculated => "calculated",
        }
    }
}

/// The type-specific element of a ScalarVariable with its attributes.
#[derive(Clone, Debug, PartialEq)]
pub enum VariableType {
    Real {
        unit: Option<String>,
        min: Option<f64>,
        max: Option<f64>,
        nominal: Option<f64>,
        start: Option<f64>,
    },
    Integer {
        min: Option<i32>,
        max: Option<i32>,
        start: Option<i32>,
    },
    Boolean {
        start: Option<bool>,
    },
    String {
        start: Option<String>,
    },
}

impl VariableType {
    pub fn type_name(&self) -> &'static str {
        match self {
            VariableType::Real { .. } => "Real",
            VariableType::Integer { .. } => "Integer",
            VariableType::Boolean { .. } => "Boolean",
            VariableType::String { .. } => "String",
        }
    }

    pub fn unit(&self) -> Option<&str> {
        match self {
            VariableType::Real { unit, .. } => unit.as_deref(),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct ScalarVariable {
    pub name: String,
    pub value_reference: u32,
    pub description: String,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
    pub kind: VariableType,
}

/// One `<Unknown>` of `<ModelStructure>`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unknown {
    /// 1-based index into `<ModelVariables>`.
    pub index: usize,
    /// `None`: the attribute is omitted (depends on all knowns). `Some(vec![])`: depends on
    /// none. Indices are 1-based and sorted.
    pub dependencies: Option<Vec<usize>>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelStructure {
    pub outputs: Vec<Unknown>,
    pub initial_unknowns: Vec<Unknown>,
}

/// Capability flags of `<CoSimulation>`; every flag is written explicitly so that a reader
/// never has to rely on the schema's defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct CoSimulation {
    pub model_identifier: String,
    pub can_handle_variable_communication_step_size: bool,
    pub can_interpolate_inputs: bool,
    pub max_output_derivative_order: u32,
    pub can_run_asynchronuously: bool,
    pub can_be_instantiated_only_once_per_process: bool,
    pub can_not_use_memory_management_functions: bool,
    pub can_get_and_set_fmu_state: bool,
    pub can_serialize_fmu_state: bool,
    pub provides_directional_derivative: bool,
    pub needs_execution_tool: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub tolerance: Option<f64>,
    pub step_size: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct LogCategory {
    pub name: String,
    pub description: String,
}

#[derive(Clone, Debug, PartialEq)]
pub struct UnitDefinition {
    pub name: String,
    pub base_unit: BaseUnit,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ModelDescription {
    pub model_name: String,
    pub guid: String,
    pub description: String,
    pub author: String,
    pub version: String,
    pub license: String,
    pub generation_tool: String,
    pub co_simulation: CoSimulation,
    pub unit_definitions: Vec<UnitDefinition>,
    pub log_categories: Vec<LogCategory>,
    pub default_experiment: Option<DefaultExperiment>,
    pub model_variables: Vec<ScalarVariable>,
    pub model_structure: ModelStructure,
}

impl ModelDescription {
    /// Writes the XML document (UTF-8, with declaration).
    pub fn to_xml(&self) -> String {
        xml::write(self)
    }

    /// The GUID derived from the interface: the model identifier and, for every variable, its
    /// name, value reference, type, causality, variability, initial and unit. Descriptions and
    /// start values are not part of it, so editing documentation does not invalidate saved
    /// states or SSP files, while any change a master could notice does.
    pub fn interface_guid(&self) -> String {
        let mut hasher = Sha256::new();
        hasher.update(b"fmi2-cs\0");
        hasher.update(self.co_simulation.model_identifier.as_bytes());
        hasher.update(b"\0");
        for v in &self.model_variables {
            let line = format!(
                "{}\0{}\0{}\0{}\0{}\0{}\0{}\n",
                v.name,
                v.value_reference,
                v.kind.type_name(),
                v.causality.as_str(),
                v.variability.as_str(),
                v.initial.map(Initial::as_str).unwrap_or("-"),
                v.kind.unit().unwrap_or("-"),
            );
            hasher.update(line.as_bytes());
        }
        let d = hasher.finalize();
        let hex: String = d.iter().take(16).map(|b| format!("{b:02x}")).collect();
        format!(
            "{{{}-{}-{}-{}-{}}}",
            &hex[0..8],
            &hex[8..12],
            &hex[12..16],
            &hex[16..20],
            &hex[20..32]
        )
    }

    /// Units used by the variables that are not yet in `unit_definitions`, each with its SI
    /// base-unit exponents. Fails on a unit name this crate does not know, so a typo in a
    /// model's table is caught when the description is generated.
    pub fn derive_unit_definitions(&mut self) -> Result<(), String> {
        let mut defs: Vec<UnitDefinition> = Vec::new();
        for v in &self.model_variables {
            if let Some(unit) = v.kind.unit() {
                if defs.iter().any(|d| d.name == unit) {
                    continue;
                }
                let base_unit = base_unit_of(unit)
                    .ok_or_else(|| format!("variable '{}': unknown unit '{}'", v.name, unit))?;
                defs.push(UnitDefinition {
                    name: unit.to_string(),
                    base_unit,
                });
            }
        }
        defs.sort_by(|a, b| a.name.cmp(&b.name));
        self.unit_definitions = defs;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ModelDescription {
        ModelDescription {
            model_name: "sample".into(),
            guid: String::new(),
            description: "a <sample> & \"test\"".into(),
            author: "a".into(),
            version: "1".into(),
            license: "MIT".into(),
            generation_tool: "t".into(),
            co_simulation: CoSimulation {
                model_identifier: "sample".into(),
                can_handle_variable_communication_step_size: true,
                can_interpolate_inputs: false,
                max_output_derivative_order: 0,
                can_run_asynchronuously: false,
                can_be_instantiated_only_once_per_process: false,
                can_not_use_memory_management_functions: true,
                can_get_and_set_fmu_state: true,
                can_serialize_fmu_state: true,
                provides_directional_derivative: false,
                needs_execution_tool: false,
            },
            unit_definitions: vec![],
            log_categories: vec![LogCategory {
                name: "logAll".into(),
                description: "all".into(),
            }],
            default_experiment: None,
            model_variables: vec![
                ScalarVariable {
                    name: "u".into(),
                    value_reference: 0,
                    description: "input".into(),
                    causality: Causality::Input,
                    variability: Variability::Continuous,
                    initial: None,
                    kind: VariableType::Real {
                        unit: Some("N.m".into()),
                        min: None,
                        max: None,
                        nominal: None,
                        start: Some(0.1),
                    },
                },
                ScalarVariable {
                    name: "y".into(),
                    value_reference: 1,
                    description: "output".into(),
                    causality: Causality::Output,
                    variability: Variability::Continuous,
                    initial: Some(Initial::Calculated),
                    kind: VariableType::Real {
                        unit: None,
                        min: None,
                        max: None,
                        nominal: None,
                        start: None,
                    },
                },
            ],
            model_structure: ModelStructure {
                outputs: vec![Unknown {
                    index: 2,
                    dependencies: Some(vec![]),
                }],
                initial_unknowns: vec![Unknown {
                    index: 2,
                    dependencies: None,
                }],
            },
        }
    }

    #[test]
    fn xml_escapes_and_writes_empty_dependency_list() {
        let xml = sample().to_xml();
        assert!(
            xml.contains("a &lt;sample&gt; &amp; &quot;test&quot;"),
            "{xml}"
        );
        assert!(
            xml.contains(r#"<Unknown index="2" dependencies=""/>"#),
            "{xml}"
        );
        assert!(xml.contains(r#"<Unknown index="2"/>"#), "{xml}");
        assert!(!xml.contains("<Derivatives"), "{xml}");
    }

    #[test]
    fn real_start_values_round_trip_exactly() {
        let xml = sample().to_xml();
        // 0.1 must be written with enough digits to parse back to the same double.
        let start = xml
            .split("start=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        assert_eq!(start.parse::<f64>().unwrap().to_bits(), 0.1f64.to_bits());
    }

    #[test]
    fn guid_changes_with_interface_only() {
        let a = sample();
        let mut b = sample();
        b.description = "other text".into();
        b.model_variables[0].description = "changed".into();
        assert_eq!(a.interface_guid(), b.interface_guid());
        b.model_variables[0].causality = Causality::Parameter;
        assert_ne!(a.interface_guid(), b.interface_guid());
        let g = a.interface_guid();
        assert_eq!(g.len(), 38);
        assert!(g.starts_with('{') && g.ends_with('}'));
    }

    #[test]
    fn unit_definitions_come_from_variables() {
        let mut md = sample();
        md.derive_unit_definitions().unwrap();
        assert_eq!(md.unit_definitions.len(), 1);
        assert_eq!(md.unit_definitions[0].name, "N.m");
        assert_eq!(md.unit_definitions[0].base_unit.kg, 1);
        assert_eq!(md.unit_definitions[0].base_unit.m, 2);
        assert_eq!(md.unit_definitions[0].base_unit.s, -2);
        md.model_variables[0].kind = VariableType::Real {
            unit: Some("furlong".into()),
            min: None,
            max: None,
            nominal: None,
            start: None,
        };
        assert!(md
            .derive_unit_definitions()
            .unwrap_err()
            .contains("furlong"));
    }
}
