//! The checks of [`ModelDescription::validate`](super::ModelDescription::validate).

use super::{Causality, Dimension, ModelDescription, Unknown, Variable, VariableType};
use crate::{Initial, Variability};
use std::collections::HashMap;

/// The `initial` values table "Definition of initial" (2.4.7.5) allows; `None` where the
/// causality/variability combination itself is forbidden (table of allowed combinations in
/// 2.4.7.4), an empty list where it is allowed but takes no `initial`.
fn allowed_initial(c: Causality, v: Variability) -> Option<&'static [Initial]> {
    use Causality as C;
    use Initial::{Approx, Calculated, Exact};
    use Variability as V;
    Some(match (c, v) {
        (C::StructuralParameter | C::Parameter, V::Fixed | V::Tunable) => &[Exact],
        (C::CalculatedParameter, V::Fixed | V::Tunable) => &[Calculated, Approx],
        (C::Input, V::Discrete | V::Continuous) => &[Exact],
        (C::Output | C::Local, V::Constant) => &[Exact],
        (C::Local, V::Fixed | V::Tunable) => &[Calculated, Approx],
        (C::Output | C::Local, V::Discrete | V::Continuous) => &[Calculated, Exact, Approx],
        (C::Independent, V::Continuous) => &[],
        _ => return None,
    })
}

/// The single start value of a UInt64 variable, which is what a `<Dimension valueReference>`
/// pointing at it resolves to.
fn size_of(v: &Variable) -> Option<u64> {
    match &v.kind {
        VariableType::UInt64 {
            start: Some(start), ..
        } if start.len() == 1 => Some(start[0]),
        _ => None,
    }
}

fn check_variable(v: &Variable, by_vr: &HashMap<u32, &Variable>) -> Result<(), String> {
    let name = &v.name;
    let allowed = allowed_initial(v.causality, v.variability).ok_or_else(|| {
        format!(
            "variable '{name}': causality {} with variability {} is not allowed",
            v.causality.as_str(),
            v.variability.as_str()
        )
    })?;
    if let Some(initial) = v.initial {
        if !allowed.contains(&initial) {
            return Err(format!(
                "variable '{name}': initial {} is not allowed for causality {} with variability {}",
                initial.as_str(),
                v.causality.as_str(),
                v.variability.as_str()
            ));
        }
    }
    if v.causality == Causality::Independent {
        if !matches!(v.kind, VariableType::Float64 { .. }) {
            return Err(format!(
                "variable '{name}': the independent variable must be Float64"
            ));
        }
        if v.kind.start_len().is_some() {
            return Err(format!(
                "variable '{name}': the independent variable must not have a start value"
            ));
        }
    }
    if v.causality == Causality::StructuralParameter && !v.dimensions.is_empty() {
        return Err(format!(
            "variable '{name}': a structural parameter must not have dimensions"
        ));
    }
    // The array size, where every dimension's size is known from the description.
    let mut size = Some(1u64);
    for d in &v.dimensions {
        let n = match *d {
            Dimension::Fixed(n) => Some(n),
            Dimension::Variable(vr) => {
                let target = by_vr.get(&vr).ok_or_else(|| {
                    format!("variable '{name}': dimension refers to unknown value reference {vr}")
                })?;
                let sizes_arrays = target.causality == Causality::StructuralParameter
                    || target.variability == Variability::Constant;
                if !sizes_arrays || !matches!(target.kind, VariableType::UInt64 { .. }) {
                    return Err(format!(
                        "variable '{name}': dimension refers to '{}', which is not a UInt64 \
                         structural parameter or constant",
                        target.name
                    ));
                }
                let n = size_of(target);
                if n == Some(0) {
                    return Err(format!(
                        "variable '{name}': dimension refers to '{}', whose start is 0",
                        target.name
                    ));
                }
                n
            }
        };
        size = size.zip(n).map(|(a, b)| a.saturating_mul(b));
    }
    if v.dimensions.contains(&Dimension::Fixed(0)) {
        return Err(format!("variable '{name}': a dimension of size 0"));
    }
    if let (Some(size), Some(len)) = (size, v.kind.start_len()) {
        // 2.4.7.5: a single value stands for every element of an array.
        if len as u64 != size && len != 1 {
            return Err(format!(
                "variable '{name}': {len} start values for an array of {size} elements"
            ));
        }
    }
    Ok(())
}

fn check_unknowns(
    list: &[Unknown],
    element: &str,
    by_vr: &HashMap<u32, &Variable>,
) -> Result<(), String> {
    for u in list {
        let v = by_vr.get(&u.value_reference).ok_or_else(|| {
            format!(
                "<{element}>: no variable has value reference {}",
                u.value_reference
            )
        })?;
        if element == "Output" && v.causality != Causality::Output {
            return Err(format!(
                "variable '{}': listed as <Output> but its causality is {}",
                v.name,
                v.causality.as_str()
            ));
        }
        for d in u.dependencies.iter().flatten() {
            if !by_vr.contains_key(d) {
                return Err(format!(
                    "variable '{}': <{element}> depends on unknown value reference {d}",
                    v.name
                ));
            }
        }
    }
    Ok(())
}

pub(super) fn validate(md: &ModelDescription) -> Result<(), String> {
    let mut by_vr: HashMap<u32, &Variable> = HashMap::new();
    let mut by_name: HashMap<&str, &Variable> = HashMap::new();
    for v in &md.model_variables {
        if let Some(other) = by_vr.insert(v.value_reference, v) {
            return Err(format!(
                "variable '{}': value reference {} is also used by '{}'",
                v.name, v.value_reference, other.name
            ));
        }
        if by_name.insert(v.name.as_str(), v).is_some() {
            return Err(format!("variable '{}': name used twice", v.name));
        }
    }
    let independent: Vec<&str> = md
        .model_variables
        .iter()
        .filter(|v| v.causality == Causality::Independent)
        .map(|v| v.name.as_str())
        .collect();
    if independent.len() != 1 {
        return Err(format!(
            "exactly one variable must be independent, found {}: {independent:?}",
            independent.len()
        ));
    }
    for v in &md.model_variables {
        check_variable(v, &by_vr)?;
    }
    let ms = &md.model_structure;
    check_unknowns(&ms.outputs, "Output", &by_vr)?;
    check_unknowns(&ms.initial_unknowns, "InitialUnknown", &by_vr)?;
    // 2.4.8: <Output> lists every output.
    for v in &md.model_variables {
        if v.causality == Causality::Output
            && !ms
                .outputs
                .iter()
                .any(|u| u.value_reference == v.value_reference)
        {
            return Err(format!(
                "variable '{}': output not listed in <Output>",
                v.name
            ));
        }
    }
    let cs = &md.co_simulation;
    if cs.can_return_early_after_intermediate_update && !cs.provides_intermediate_update {
        return Err(
            "canReturnEarlyAfterIntermediateUpdate requires providesIntermediateUpdate".into(),
        );
    }
    Ok(())
}
