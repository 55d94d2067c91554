//! What a state read from bytes must satisfy before it is restored. The checksum only says
//! that the bytes are what some writer meant; a crafted or foreign writer can mean a state
//! no run of the model could reach (a NaN rate, a time before the last successful one, a
//! vector of the wrong length). The layer checks what it can know of every model here: its
//! own fields, and that every number anywhere in the model is finite; the model checks the
//! rest in [`crate::Model::check_restored`], against the Built part the layer makes from the
//! restored parameters.

use crate::snapshot::Core;
use crate::state::State;
use serde::Serialize;
use serde_value::Value;

/// How far a restored model has come, as the state machine's state of the same bytes says:
/// what the model's own data must then hold (an initialised model has its runtime state).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Instantiated or in initialization mode: not initialised.
    Configuring,
    /// Stepping, failed a step or terminated: initialised.
    Running,
    /// The error state, entered from any of them: either.
    Failed,
}

impl Phase {
    pub fn of(state: State) -> Self {
        match state {
            State::Instantiated | State::InitializationMode => Phase::Configuring,
            State::StepComplete | State::StepFailed | State::Terminated => Phase::Running,
            State::Error | State::Fatal => Phase::Failed,
        }
    }

    /// Whether the model must be initialised, may be, or must not be: `Some(true)`,
    /// `None`, `Some(false)`.
    pub fn initialised(self) -> Option<bool> {
        match self {
            Phase::Configuring => Some(false),
            Phase::Running => Some(true),
            Phase::Failed => None,
        }
    }

    /// That the model's `field`, which exactly an initialised model has, is there
    /// (`present`) if and only if this phase says the model is initialised.
    pub fn check_initialised(self, present: bool, field: &str) -> Result<(), String> {
        match self.initialised() {
            Some(true) if !present => Err(format!(
                "field '{field}' is missing: the state machine's state says initialised"
            )),
            Some(false) if present => Err(format!(
                "field '{field}' is present: the state machine's state says not yet initialised"
            )),
            _ => Ok(()),
        }
    }
}

/// The layer's own fields of a restored state.
pub fn check_core<M>(core: &Core<M>) -> Result<(), String> {
    // fmi2GetFMUstate is refused in the fatal state, so no FMU wrote these bytes.
    if core.state == State::Fatal {
        return Err("the state machine's state is 'fatal', which no FMU state can hold".into());
    }
    if !core.time.is_finite() {
        return Err(format!("the time {:?} is not finite", core.time));
    }
    if !core.last_successful_time.is_finite() || core.last_successful_time > core.time {
        return Err(format!(
            "the last successful time {:?} is not a finite time at or before the time {:?}",
            core.last_successful_time, core.time
        ));
    }
    if let Some(stop) = core.stop_time {
        if !stop.is_finite() {
            return Err(format!("the stop time {stop:?} is not finite"));
        }
    }
    Ok(())
}

/// The first number in `model` that is NaN or infinite, as `Err` naming its field (a path of
/// Rust field names and 0-based indices, such as `state.velocity[3]`). `may_be_infinite`
/// lists the paths whose value may be +inf (a bound that is "none"); NaN is never accepted.
pub fn check_finite<M: Serialize>(model: &M, may_be_infinite: &[&str]) -> Result<(), String> {
    let tree =
        serde_value::to_value(model).map_err(|e| format!("the state cannot be inspected: {e}"))?;
    let mut path = String::new();
    first_non_finite(&tree, &mut path, may_be_infinite)
}

fn first_non_finite(
    value: &Value,
    path: &mut String,
    may_be_infinite: &[&str],
) -> Result<(), String> {
    let number = match value {
        Value::F64(x) => *x,
        Value::F32(x) => f64::from(*x),
        Value::Option(Some(inner)) | Value::Newtype(inner) => {
            return first_non_finite(inner, path, may_be_infinite)
        }
        Value::Seq(items) => {
            for (i, item) in items.iter().enumerate() {
                let len = path.len();
                path.push_str(&format!("[{i}]"));
                first_non_finite(item, path, may_be_infinite)?;
                path.truncate(len);
            }
            return Ok(());
        }
        Value::Map(entries) => {
            for (key, item) in entries {
                let len = path.len();
                if !path.is_empty() {
                    path.push('.');
                }
                match key {
                    Value::String(name) => path.push_str(name),
                    other => path.push_str(&format!("{other:?}")),
                }
                first_non_finite(item, path, may_be_infinite)?;
                path.truncate(len);
            }
            return Ok(());
        }
        _ => return Ok(()),
    };
    if number.is_finite() || (number == f64::INFINITY && may_be_infinite.contains(&path.as_str())) {
        Ok(())
    } else {
        Err(format!("field '{path}' is {number:?}, not a finite number"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Serialize;

    #[derive(Serialize)]
    enum Law {
        Pid { gains: Vec<f64> },
        Off,
    }

    #[derive(Serialize)]
    struct Model {
        rate: f64,
        law: Option<Law>,
        other: Law,
        bound: f64,
        pair: (f64, bool),
    }

    fn model() -> Model {
        Model {
            rate: 1.0,
            law: Some(Law::Pid {
                gains: vec![1.0, 2.0],
            }),
            other: Law::Off,
            bound: f64::INFINITY,
            pair: (0.5, true),
        }
    }

    #[test]
    fn names_the_field_of_the_first_non_finite_number() {
        assert!(check_finite(&model(), &["bound"]).is_ok());
        let err = check_finite(&model(), &[]).unwrap_err();
        assert_eq!(err, "field 'bound' is inf, not a finite number");
        let mut m = model();
        m.law = Some(Law::Pid {
            gains: vec![1.0, f64::NAN],
        });
        let err = check_finite(&m, &["bound"]).unwrap_err();
        assert_eq!(err, "field 'law.Pid.gains[1]' is NaN, not a finite number");
        let mut m = model();
        m.bound = f64::NEG_INFINITY;
        assert!(
            check_finite(&m, &["bound"]).is_err(),
            "only +inf may be allowed"
        );
        let mut m = model();
        m.bound = f64::NAN;
        assert!(
            check_finite(&m, &["bound"]).is_err(),
            "NaN is never allowed"
        );
        let mut m = model();
        m.pair.0 = f64::INFINITY;
        let err = check_finite(&m, &["bound"]).unwrap_err();
        assert!(err.contains("'pair[0]'"), "{err}");
    }

    #[test]
    fn the_layers_fields_are_checked() {
        let core = |state, time, last: f64, stop| Core {
            state,
            time,
            stop_time: stop,
            last_successful_time: last,
            data: (),
        };
        assert!(check_core(&core(State::StepComplete, 1.0, 1.0, Some(2.0))).is_ok());
        assert!(check_core(&core(State::StepFailed, 1.0, 0.5, None)).is_ok());
        for (bad, what) in [
            (core(State::Fatal, 1.0, 1.0, None), "fatal"),
            (core(State::StepComplete, f64::NAN, 0.0, None), "time"),
            (core(State::StepComplete, 1.0, 1.5, None), "last successful"),
            (
                core(State::StepComplete, 1.0, f64::NAN, None),
                "last successful",
            ),
            (
                core(State::StepComplete, 1.0, 1.0, Some(f64::INFINITY)),
                "stop",
            ),
        ] {
            let err = check_core(&bad).unwrap_err();
            assert!(err.contains(what), "{err} should name {what}");
        }
    }
}
