//! The system of DESIGN.md section 7 as an SSP 1.0 file: `SystemStructure.ssd` (the three
//! FMUs, their connectors and connections, and the configuration's parameter set, from
//! `systems/flexarm.toml`) and the FMUs under `resources/`. One file per arm configuration,
//! so that masters without a parameter-set selector (libcosim) run each configuration as it is,
//! and one per other communication step of the couplings: a master takes the step from the
//! file, and at 2 ms the joint layer needs another tuning than at 1 ms.

use crate::system_config::{self, Parameters, StepVariant, SystemConfig, Value};
use std::collections::BTreeMap;

use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;
use std::io::Write;
use std::path::{Path, PathBuf};
use zip::write::SimpleFileOptions;

/// (element, FMU file) of the system.
const COMPONENTS: [(&str, &str); 3] = [
    ("controller", "nn_adaptive_ctrl.fmu"),
    ("dob", "joint_dob.fmu"),
    ("plant", "flex_arm_plant.fmu"),
];

/// The connections of DESIGN.md section 7: (from element, variable, to element, variable).
pub fn connections() -> Vec<(&'static str, String, &'static str, String)> {
    let mut c = Vec::new();
    let joints = 1..=9;
    for i in joints.clone() {
        c.push(("plant", format!("q[{i}]"), "controller", format!("q[{i}]")));
        c.push((
            "plant",
            format!("dq[{i}]"),
            "controller",
            format!("dq[{i}]"),
        ));
    }
    for i in 1..=3 {
        c.push((
            "plant",
            format!("ee_pos[{i}]"),
            "controller",
            format!("ee_pos[{i}]"),
        ));
    }
    for name in ["q_ref", "dq_ref", "tau_ff"] {
        for i in joints.clone() {
            c.push((
                "controller",
                format!("{name}[{i}]"),
                "dob",
                format!("{name}[{i}]"),
            ));
        }
    }
    for i in joints.clone() {
        c.push((
            "plant",
            format!("theta_m[{i}]"),
            "dob",
            format!("q_meas[{i}]"),
        ));
        c.push(("dob", format!("i_cmd[{i}]"), "plant", format!("i_cmd[{i}]")));
    }
    c
}

struct Doc(Writer<Vec<u8>>);

impl Doc {
    fn emit(&mut self, e: Event<'_>) {
        self.0.write_event(e).expect("write to memory");
    }
    fn open(&mut self, tag: BytesStart<'_>) {
        self.emit(Event::Start(tag));
    }
    fn empty(&mut self, tag: BytesStart<'_>) {
        self.emit(Event::Empty(tag));
    }
    fn close(&mut self, name: &str) {
        self.emit(Event::End(BytesEnd::new(name)));
    }
}

fn tag<'a>(name: &'a str, attrs: &[(&str, &str)]) -> BytesStart<'a> {
    let mut t = BytesStart::new(name);
    for a in attrs {
        t.push_attribute(*a);
    }
    t
}

/// OMSimulator's vendor annotation, the last child of the root `ssd:System`: without it
/// OMSimulator 3.0 cannot import the file (`[NewSystem] internal error`, its issues #751,
/// #872, #1094, #1318). It names the master of the system, a fixed-step one at the system's
/// communication step; the tolerance attributes are those of the annotation OMSimulator was
/// measured to accept (../shared/tools/README.md). The standard allows any tool's annotation
/// there (`ssc:Annotation`, whose content the SSP schema does not constrain).
fn omsimulator_annotation(d: &mut Doc, step: f64) {
    d.open(tag("ssd:Annotations", &[]));
    d.open(tag("ssc:Annotation", &[("type", "org.openmodelica")]));
    d.open(tag(
        "oms:Annotations",
        &[("xmlns:oms", "https://www.openmodelica.org/OMSimulator")],
    ));
    d.open(tag("oms:SimulationInformation", &[]));
    d.empty(tag(
        "oms:FixedStepMaster",
        &[
            ("description", "oms-ma"),
            // `{:?}` writes the shortest string that reads back to the same f64.
            ("stepSize", &format!("{step:?}")),
            ("absoluteTolerance", "0.0001"),
            ("relativeTolerance", "0.0001"),
        ],
    ));
    d.close("oms:SimulationInformation");
    d.close("oms:Annotations");
    d.close("ssc:Annotation");
    d.close("ssd:Annotations");
}

/// The SystemStructure.ssd for `arm`, each element with its start values, for a master
/// stepping at `step` seconds.
pub fn system_structure(
    arm: &str,
    parameters: &BTreeMap<&'static str, Parameters>,
    step: f64,
) -> String {
    let mut d = Doc(Writer::new_with_indent(Vec::new(), b' ', 2));
    d.emit(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));
    d.open(tag(
        "ssd:SystemStructureDescription",
        &[
            (
                "xmlns:ssd",
                "http://ssp-standard.org/SSP1/SystemStructureDescription",
            ),
            (
                "xmlns:ssc",
                "http://ssp-standard.org/SSP1/SystemStructureCommon",
            ),
            (
                "xmlns:ssv",
                "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
            ),
            ("version", "1.0"),
            ("name", &format!("flexarm_{arm}")),
        ],
    ));
    d.open(tag("ssd:System", &[("name", &format!("flexarm_{arm}"))]));
    d.open(tag("ssd:Elements", &[]));
    let wiring = connections();
    for (element, file) in COMPONENTS {
        d.open(tag(
            "ssd:Component",
            &[
                ("name", element),
                ("type", "application/x-fmu-sharedlibrary"),
                ("source", &format!("resources/{file}")),
            ],
        ));
        d.open(tag("ssd:Connectors", &[]));
        let mut seen: Vec<(String, &str)> = Vec::new();
        for (from, fv, to, tv) in &wiring {
            if *to == element && !seen.iter().any(|(n, _)| n == tv) {
                seen.push((tv.clone(), "input"));
            }
            if *from == element && !seen.iter().any(|(n, _)| n == fv) {
                seen.push((fv.clone(), "output"));
            }
        }
        for (name, kind) in &seen {
            d.open(tag("ssd:Connector", &[("name", name), ("kind", kind)]));
            d.empty(tag("ssc:Real", &[]));
            d.close("ssd:Connector");
        }
        d.close("ssd:Connectors");
        d.open(tag("ssd:ParameterBindings", &[]));
        d.open(tag("ssd:ParameterBinding", &[]));
        d.open(tag("ssd:ParameterValues", &[]));
        d.open(tag(
            "ssv:ParameterSet",
            &[("version", "1.0"), ("name", arm)],
        ));
        d.open(tag("ssv:Parameters", &[]));
        for (name, value) in parameters.get(element).into_iter().flatten() {
            d.open(tag("ssv:Parameter", &[("name", name)]));
            let (kind, text) = match value {
                // `{:?}` writes the shortest string that reads back to the same f64.
                Value::Real(x) => ("ssv:Real", format!("{x:?}")),
                Value::Integer(k) => ("ssv:Integer", k.to_string()),
                Value::Boolean(b) => ("ssv:Boolean", b.to_string()),
                Value::String(text) => ("ssv:String", text.clone()),
            };
            d.empty(tag(kind, &[("value", &text)]));
            d.close("ssv:Parameter");
        }
        d.close("ssv:Parameters");
        d.close("ssv:ParameterSet");
        d.close("ssd:ParameterValues");
        d.close("ssd:ParameterBinding");
        d.close("ssd:ParameterBindings");
        d.close("ssd:Component");
    }
    d.close("ssd:Elements");
    d.open(tag("ssd:Connections", &[]));
    for (from, fv, to, tv) in &wiring {
        d.empty(tag(
            "ssd:Connection",
            &[
                ("startElement", from),
                ("startConnector", fv),
                ("endElement", to),
                ("endConnector", tv),
            ],
        ));
    }
    d.close("ssd:Connections");
    omsimulator_annotation(&mut d, step);
    d.close("ssd:System");
    d.empty(tag(
        "ssd:DefaultExperiment",
        &[("startTime", "0.0"), ("stopTime", "10.0")],
    ));
    d.close("ssd:SystemStructureDescription");
    let mut bytes = d.0.into_inner();
    bytes.push(b'\n');
    String::from_utf8(bytes).expect("quick-xml writes UTF-8")
}

/// Writes `flexarm_<arm>.ssp` (at `[run] step`) or, for a `variant`, `flexarm_<arm>_<step>ms.ssp`
/// (at the variant's step, the DOB at its T_s with its joint layer) into `out_dir`, with the
/// FMUs from `fmu_dir` and the start values of `config`.
pub fn write_ssp(
    arm: &str,
    config: &SystemConfig,
    variant: Option<&StepVariant>,
    fmu_dir: &Path,
    out_dir: &Path,
) -> Result<PathBuf, String> {
    let parameters = system_config::parameters(config, arm, variant)?;
    let step = variant.map_or(config.run.step, |v| v.step);
    if !(step.is_finite() && step > 0.0) {
        return Err(format!(
            "[run] step = {step} of the system configuration must be positive"
        ));
    }
    let suffix = variant.map_or(String::new(), |v| format!("_{}", v.label()));
    std::fs::create_dir_all(out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    let path = out_dir.join(format!("flexarm_{arm}{suffix}.ssp"));
    let file = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default());
    zip.start_file("SystemStructure.ssd", options)
        .map_err(|e| e.to_string())?;
    zip.write_all(system_structure(arm, &parameters, step).as_bytes())
        .map_err(|e| e.to_string())?;
    for (_, file) in COMPONENTS {
        let fmu = fmu_dir.join(file);
        let bytes = std::fs::read(&fmu).map_err(|e| format!("{}: {e}", fmu.display()))?;
        // The FMUs are already compressed archives.
        zip.start_file(
            format!("resources/{file}"),
            options.compression_method(zip::CompressionMethod::Stored),
        )
        .map_err(|e| e.to_string())?;
        zip.write_all(&bytes).map_err(|e| e.to_string())?;
    }
    zip.finish().map_err(|e| e.to_string())?;
    Ok(path)
}
