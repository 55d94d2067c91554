//! `documentation/index.html` of an FMU, generated from its model description: what the
//! model is, every variable with its attributes, and how to run it with fmpy.

use model_description::{ModelDescription, VariableType};

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

pub(crate) fn start_text(kind: &VariableType) -> String {
    match kind {
        VariableType::Real { start, .. } => start.map(|x| format!("{x:?}")),
        VariableType::Integer { start, .. } => start.map(|x| x.to_string()),
        VariableType::Boolean { start } => start.map(|x| x.to_string()),
        VariableType::String { start } => start.clone().map(|s| format!("\"{s}\"")),
    }
    .unwrap_or_default()
}

pub(crate) fn range_text(kind: &VariableType) -> String {
    let (min, max) = match kind {
        VariableType::Real { min, max, .. } => {
            (min.map(|x| format!("{x:?}")), max.map(|x| format!("{x:?}")))
        }
        VariableType::Integer { min, max, .. } => {
            (min.map(|x| x.to_string()), max.map(|x| x.to_string()))
        }
        _ => (None, None),
    };
    match (min, max) {
        (None, None) => String::new(),
        (min, max) => format!(
            "[{}, {}]",
            min.unwrap_or_else(|| "-inf".into()),
            max.unwrap_or_else(|| "inf".into())
        ),
    }
}

/// Both standards' pages: what is said of the interface, the variables' rows.
struct Page<'a> {
    id: &'a str,
    description: &'a str,
    version: &'a str,
    interface: String,
    experiment: String,
    header: &'a str,
    rows: String,
}

fn experiment_text(e: Option<&model_description::DefaultExperiment>) -> String {
    e.map(|e| {
        format!(
            "stop_time={:?}, output_interval={:?}",
            e.stop_time, e.step_size
        )
    })
    .unwrap_or_default()
}

fn row(cells: &[String]) -> String {
    let cells: String = cells.iter().map(|c| format!("<td>{c}</td>")).collect();
    format!("<tr>{cells}</tr>\n")
}

pub fn index_html(md: &ModelDescription) -> String {
    let mut rows = String::new();
    for v in &md.model_variables {
        rows.push_str(&row(&[
            format!("<code>{}</code>", escape(&v.name)),
            v.value_reference.to_string(),
            v.kind.type_name().into(),
            v.causality.as_str().into(),
            v.variability.as_str().into(),
            escape(v.kind.unit().unwrap_or("")),
            escape(&format!("{} {}", start_text(&v.kind), range_text(&v.kind))),
            escape(&v.description),
        ]));
    }
    page(Page {
        id: &md.co_simulation.model_identifier,
        description: &md.description,
        version: &md.version,
        interface: format!(
            "FMI 2.0 Co-Simulation, GUID <code>{}</code>. The same model as an FMI 3.0 FMU, \
             with arrays for the <code>name[k]</code> variables, is in <code>fmi3/</code> beside \
             this file.",
            escape(&md.guid)
        ),
        experiment: experiment_text(md.default_experiment.as_ref()),
        header: "<th>name</th><th>vr</th><th>type</th><th>causality</th><th>variability</th><th>unit</th><th>start [range]</th><th>description</th>",
        rows,
    })
}

/// The page of the FMI 3.0 twin, from its own description (its value references and arrays).
pub fn index_html3(md: &model_description::fmi3::ModelDescription) -> String {
    use model_description::fmi3::{Dimension, VariableType as T};
    fn list<X: std::fmt::Display>(xs: &Option<Vec<X>>) -> String {
        xs.as_ref()
            .map(|xs| {
                xs.iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .unwrap_or_default()
    }
    let mut rows = String::new();
    for v in &md.model_variables {
        let size = v
            .dimensions
            .iter()
            .map(|d| match d {
                Dimension::Fixed(n) => n.to_string(),
                Dimension::Variable(vr) => format!("vr {vr}"),
            })
            .collect::<Vec<_>>()
            .join(" x ");
        let start = match &v.kind {
            T::Float64 { start, .. } => list(start),
            T::Int32 { start, .. } => list(start),
            T::UInt64 { start, .. } => list(start),
            T::Boolean { start } => list(start),
            T::String { start } => list(start),
        };
        rows.push_str(&row(&[
            format!("<code>{}</code>", escape(&v.name)),
            v.value_reference.to_string(),
            format!(
                "{}{}",
                v.kind.type_name(),
                if size.is_empty() {
                    String::new()
                } else {
                    format!("[{size}]")
                }
            ),
            v.causality.as_str().into(),
            v.variability.as_str().into(),
            escape(&format!(
                "{} {}",
                v.kind.unit().unwrap_or(""),
                v.kind
                    .display_unit()
                    .map(|d| format!("(shown in {d})"))
                    .unwrap_or_default()
            )),
            escape(&start),
            escape(&v.description),
        ]));
    }
    page(Page {
        id: &md.co_simulation.model_identifier,
        description: &md.description,
        version: &md.version,
        interface: format!(
            "FMI 3.0 Co-Simulation, instantiationToken <code>{}</code> (that of its FMI 2.0 twin, \
             whose serialized FMU states it reads). Not supported: Model Exchange, Scheduled \
             Execution, Event Mode, intermediate update and early return, derivatives, \
             structural parameters.",
            escape(&md.instantiation_token)
        ),
        experiment: experiment_text(md.default_experiment.as_ref()),
        header: "<th>name</th><th>vr</th><th>type</th><th>causality</th><th>variability</th><th>unit</th><th>start</th><th>description</th>",
        rows,
    })
}

fn page(p: Page) -> String {
    let Page {
        id,
        interface,
        experiment,
        header,
        rows,
        ..
    } = &p;
    format!(
        r#"<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{id}</title>
<style>body{{font-family:sans-serif;max-width:70em;margin:2em auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 6px;text-align:left}}</style>
</head>
<body>
<h1>{id}</h1>
<p>{description}</p>
<p>{interface} Version {version}. Variable communication step sizes are supported; FMU
states can be saved, restored and serialized.</p>
<h2>Using it with fmpy</h2>
<pre>from fmpy import simulate_fmu
result = simulate_fmu("{id}.fmu", fmi_type="CoSimulation", {experiment})
print(result.dtype.names)</pre>
<h2>Variables</h2>
<table>
<tr>{header}</tr>
{rows}</table>
</body>
</html>
"#,
        description = escape(p.description),
        version = escape(p.version),
    )
}
