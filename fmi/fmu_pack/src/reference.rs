//! `docs/variables.md`: every parameter, input and output of every FMU with its unit, range,
//! start value and meaning, written from the same model descriptions as the
//! modelDescription.xml files, so the document cannot drift from the FMUs (`fmu_pack
//! --check-docs` fails when it has).

use crate::documentation::{range_text, start_text};
use model_description::{Causality, ModelDescription, ScalarVariable, Variability};

/// The name without a trailing `[k]`, and k.
fn element(name: &str) -> (&str, Option<usize>) {
    if let Some(open) = name.rfind('[') {
        if let Some(index) = name[open + 1..]
            .strip_suffix(']')
            .and_then(|k| k.parse().ok())
        {
            return (&name[..open], Some(index));
        }
    }
    (name, None)
}

/// `text` with the number `k` written as `n` where it stands alone (not part of a longer
/// number): "joint 3's drive" for k = 3 becomes "joint n's drive".
fn generalise(text: &str, k: usize) -> String {
    let k = k.to_string();
    let bytes = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < text.len() {
        // Not part of a longer number or a name ("lab9"), nor an exponent ("N^2").
        let joined = |j: usize| bytes[j].is_ascii_alphanumeric() || b"._^".contains(&bytes[j]);
        let stands_alone = text[i..].starts_with(&k)
            && (i == 0 || !joined(i - 1))
            && (i + k.len() == text.len() || !joined(i + k.len()));
        if stands_alone {
            out.push('n');
            i += k.len();
        } else {
            let c = text[i..].chars().next().expect("in bounds");
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// What the rows of an array's elements share.
fn attributes(v: &ScalarVariable) -> (String, &'static str, &'static str, String, String) {
    (
        v.kind.type_name().to_string(),
        v.causality.as_str(),
        v.variability.as_str(),
        v.kind.unit().unwrap_or("").to_string(),
        range_text(&v.kind),
    )
}

/// One row of a table: a scalar, or the elements `[1..n]` of an array that share their
/// attributes (their start values listed if they differ).
struct Row<'a> {
    name: String,
    variables: Vec<&'a ScalarVariable>,
}

fn rows<'a>(variables: impl Iterator<Item = &'a ScalarVariable>) -> Vec<Row<'a>> {
    let mut rows: Vec<Row> = Vec::new();
    // The row each array's elements go on, by base name: the elements of joint_dob's
    // per-channel parameters come channel by channel, interleaved.
    let mut open: Vec<(&str, usize)> = Vec::new();
    for v in variables {
        let (base, index) = element(&v.name);
        let joins = index.and_then(|k| {
            let &(_, r) = open.iter().find(|(b, _)| *b == base)?;
            let previous = *rows[r].variables.last().expect("rows are not empty");
            let (_, j) = element(&previous.name);
            // Elements whose meanings differ other than by their index (Fx, Fy, Fz) keep
            // a row each.
            let same = j == Some(k - 1)
                && attributes(previous) == attributes(v)
                && generalise(&previous.description, k - 1) == generalise(&v.description, k);
            same.then_some(r)
        });
        match joins {
            Some(r) => rows[r].variables.push(v),
            None => {
                open.retain(|(b, _)| *b != base);
                if index.is_some() {
                    open.push((base, rows.len()));
                }
                rows.push(Row {
                    name: v.name.clone(),
                    variables: vec![v],
                });
            }
        }
    }
    for row in &mut rows {
        if let [first, .., last] = row.variables[..] {
            let (base, from) = element(&first.name);
            let (_, to) = element(&last.name);
            row.name = format!("{base}[{}..{}]", from.unwrap_or(0), to.unwrap_or(0));
        }
    }
    rows
}

fn escape(text: &str) -> String {
    text.replace('|', "\\|")
}

fn row_text(row: &Row) -> String {
    let first = row.variables[0];
    let starts: Vec<String> = row.variables.iter().map(|v| start_text(&v.kind)).collect();
    let start_text = if starts.iter().all(|s| s == &starts[0]) {
        starts[0].clone()
    } else {
        starts.join(", ")
    };
    // The elements of a row share their meaning but for the index (see `rows`).
    let description = match element(&first.name) {
        (_, Some(k)) if row.variables.len() > 1 => generalise(&first.description, k),
        _ => first.description.clone(),
    };
    let tunable = if first.variability == Variability::Tunable {
        " (tunable)"
    } else {
        ""
    };
    format!(
        "| `{}` | {} | {} | {} | {} | {}{} |\n",
        row.name,
        first.kind.type_name(),
        escape(first.kind.unit().unwrap_or("")),
        range_text(&first.kind),
        escape(&start_text),
        escape(&description),
        tunable
    )
}

fn section(out: &mut String, title: &str, md: &ModelDescription, causality: Causality) {
    let mut selected = md
        .model_variables
        .iter()
        .filter(|v| v.causality == causality)
        .peekable();
    if selected.peek().is_none() {
        return;
    }
    out.push_str(&format!(
        "\n### {title}\n\n| name | type | unit | range | start | meaning |\n| --- | --- | --- | --- | --- | --- |\n"
    ));
    for row in rows(selected) {
        out.push_str(&row_text(&row));
    }
}

/// The reference of the FMUs `descriptions`, in the order given.
pub fn variables_markdown(descriptions: &[ModelDescription]) -> String {
    let mut out = String::from(
        "# The FMUs' variables\n\n\
         Generated by `scripts/package --docs` from the FMUs' variable tables (the source of \
         their modelDescription.xml); `scripts/test` fails when this file is not what the \
         code gives. Ranges are inclusive and enforced: a value outside is refused with \
         `fmi2Error` naming the variable and the bound. `[1..n]` rows are arrays whose \
         elements share their attributes and meaning; `n` in the meaning is the element's index.\n",
    );
    for md in descriptions {
        out.push_str(&format!(
            "\n## `{}`\n\n{}\n",
            md.co_simulation.model_identifier, md.description
        ));
        section(&mut out, "Parameters", md, Causality::Parameter);
        section(
            &mut out,
            "Calculated parameters",
            md,
            Causality::CalculatedParameter,
        );
        section(&mut out, "Inputs", md, Causality::Input);
        section(&mut out, "Outputs", md, Causality::Output);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_elements_index_becomes_n_where_it_stands_alone() {
        assert_eq!(
            generalise("joint 3's drive, 13 A", 3),
            "joint n's drive, 13 A"
        );
        assert_eq!(generalise("q0[2] of 2.5 rad", 2), "q0[n] of 2.5 rad");
        assert_eq!(generalise("no index", 7), "no index");
        assert_eq!(generalise("joint 2's N^2 b", 2), "joint n's N^2 b");
        assert_eq!(generalise("joint 9 (lab9's)", 9), "joint n (lab9's)");
        assert_eq!(element("i_cmd[12]"), ("i_cmd", Some(12)));
        assert_eq!(element("energy"), ("energy", None));
    }
}
