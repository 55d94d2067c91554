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

pub fn index_html(md: &ModelDescription) -> String {
    let id = &md.co_simulation.model_identifier;
    let mut rows = String::new();
    for v in &md.model_variables {
        rows.push_str(&format!(
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            escape(&v.name),
            v.value_reference,
            v.kind.type_name(),
            v.causality.as_str(),
            v.variability.as_str(),
            escape(v.kind.unit().unwrap_or("")),
            escape(&format!("{} {}", start_text(&v.kind), range_text(&v.kind))),
            escape(&v.description),
        ));
    }
    let experiment = md
        .default_experiment
        .as_ref()
        .map(|e| {
            format!(
                "stop_time={:?}, output_interval={:?}",
                e.stop_time, e.step_size
            )
        })
        .unwrap_or_default();
    format!(
        r#"<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{id}</title>
<style>body{{font-family:sans-serif;max-width:70em;margin:2em auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 6px;text-align:left}}</style>
</head>
<body>
<h1>{id}</h1>
<p>{description}</p>
<p>FMI 2.0 Co-Simulation, version {version}, GUID <code>{guid}</code>. Variable communication
step sizes are supported; FMU states can be saved, restored and serialized.</p>
<h2>Using it with fmpy</h2>
<pre>from fmpy import simulate_fmu
result = simulate_fmu("{id}.fmu", fmi_type="CoSimulation", {experiment})
print(result.dtype.names)</pre>
<h2>Variables</h2>
<table>
<tr><th>name</th><th>vr</th><th>type</th><th>causality</th><th>variability</th><th>unit</th><th>start [range]</th><th>description</th></tr>
{rows}</table>
</body>
</html>
"#,
        description = escape(&md.description),
        version = escape(&md.version),
        guid = escape(&md.guid),
    )
}
