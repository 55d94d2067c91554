//! The model contract as the layer enforces it, on a small model whose State holds a vector:
//! a failed step is undone by the layer (the model does nothing to undo it), a step
//! allocates nothing when the State's `clone_from` reuses its storage, a restored state is
//! checked against the Built part made from its parameters, and the parameters of an
//! initialised state must be resolved.

use fmi2::driver::counting::{allocations, Counting};
use fmi2::driver::crafted::field_mut;
use fmi2::{
    get, set, Data, DefaultExperiment, Driver, Environment, Initialize, Model, ModelInfo, Start,
    Step, StepError, Variables,
};
use serde::{Deserialize, Serialize};
use serde_value::Value;

#[global_allocator]
static COUNTING: Counting = Counting;

/// `length` registers, each adding `gain` times its index at every step.
struct Registers;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Parameters {
    length: i32,
    /// Follows `length` unless set: what `resolve` fills in.
    scale: f64,
    scale_set: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Inputs {
    gain: f64,
    /// 1: the step fails with an error after changing the state; 2: it is discarded so.
    fail: i32,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Outputs {
    sum: f64,
    /// Steps since the workspace was made: shows whether a restore kept it.
    workspace_steps: i32,
}

#[derive(clone_from::CloneFrom, Debug, PartialEq, Serialize, Deserialize)]
struct State {
    values: Vec<f64>,
}

impl Model for Registers {
    type Parameters = Parameters;
    type Inputs = Inputs;
    type Outputs = Outputs;
    type State = State;
    type Built = usize;
    type Workspace = i32;

    fn info() -> ModelInfo {
        ModelInfo {
            model_identifier: "registers",
            description: "registers that add up their inputs",
            version: "0",
            default_experiment: DefaultExperiment::fixed_step(1.0, 1e-3),
            log_categories: &[],
        }
    }

    fn declare(v: &mut Variables<Data<Self>>) {
        v.integer("length", get!(parameters.length))
            .parameter(set!(parameters.length))
            .min(1)
            .max(100)
            .description("registers");
        v.real("scale", get!(parameters.scale))
            .parameter(|m: &mut Data<Self>, x| {
                m.parameters.scale = x;
                m.parameters.scale_set = true;
            })
            .description("scale of the sum; follows length unless set");
        v.real("gain", get!(inputs.gain))
            .input(set!(inputs.gain))
            .description("added per step");
        v.integer("fail", get!(inputs.fail))
            .input(set!(inputs.fail))
            .min(0)
            .max(2)
            .description("test hook: 1 error, 2 discard");
        v.real("sum", get!(outputs.sum))
            .output()
            .depends_on(&[])
            .initially_depends_on::<&str>(&[])
            .description("scaled sum of the registers");
        v.integer("workspace_steps", get!(outputs.workspace_steps))
            .output()
            .depends_on(&[])
            .initially_depends_on::<&str>(&[])
            .description("steps since the workspace was made");
    }

    fn start(_env: &Environment) -> Result<Start<Self>, String> {
        Ok(Start {
            parameters: Parameters {
                length: 4,
                scale: 0.0,
                scale_set: false,
            },
            inputs: Inputs { gain: 1.0, fail: 0 },
            outputs: Outputs {
                sum: 0.0,
                workspace_steps: 0,
            },
        })
    }

    fn resolve(p: &mut Parameters, _env: &Environment) -> Result<(), String> {
        if !p.scale_set {
            p.scale = 1.0 / f64::from(p.length);
        }
        Ok(())
    }

    fn build(p: &Parameters, _env: &Environment) -> Result<usize, String> {
        Ok(p.length as usize)
    }

    fn workspace(_: &usize) -> i32 {
        0
    }

    fn initialize(init: Initialize<'_, Self>) -> Result<State, String> {
        init.outputs.sum = 0.0;
        Ok(State {
            values: vec![0.0; *init.built],
        })
    }

    fn do_step(s: Step<'_, Self>) -> Result<(), StepError> {
        for (i, x) in s.state.values.iter_mut().enumerate() {
            *x += s.inputs.gain * i as f64;
        }
        s.outputs.sum = s.parameters.scale * s.state.values.iter().sum::<f64>();
        *s.workspace += 1;
        s.outputs.workspace_steps = *s.workspace;
        match s.inputs.fail {
            1 => Err(StepError::Error("asked to fail".into())),
            2 => Err(StepError::Discard("asked to discard".into())),
            _ => Ok(()),
        }
    }

    fn check_restored(_data: &Data<Self>, state: &State, built: &usize) -> Result<(), String> {
        if state.values.len() != *built {
            return Err(format!(
                "field 'state.values' has {} registers, the parameters make {built}",
                state.values.len()
            ));
        }
        Ok(())
    }
}

const STEP: f64 = 1e-3;

fn running(steps: usize) -> Driver<Registers> {
    let mut d = Driver::<Registers>::new(std::env::temp_dir()).unwrap();
    d.initialize().unwrap();
    for n in 0..steps {
        d.step(n as f64 * STEP, STEP).unwrap();
    }
    d
}

fn integer(d: &mut Driver<Registers>, name: &str, value: i32) {
    let vr = d.vr(name).unwrap();
    d.instance
        .set(fmi2::Function::SetInteger, &[vr], &[value])
        .map_err(|_| "refused")
        .unwrap();
}

#[test]
fn the_parameters_are_resolved_at_initialisation() {
    let d = running(0);
    assert_eq!(d.instance.data().parameters.scale, 0.25);
}

#[test]
fn a_failed_step_is_undone_by_the_layer() {
    for (fail, discarded) in [(1, false), (2, true)] {
        let mut d = running(3);
        let state = d.instance.data().state.clone().unwrap();
        let sum = d.instance.data().outputs.sum;
        integer(&mut d, "fail", fail);
        let why = d.step(3.0 * STEP, STEP).unwrap_err();
        assert!(why.contains("asked to"), "{why}");
        let data = d.instance.data();
        assert_eq!(data.state.as_ref().unwrap(), &state, "fail = {fail}");
        assert_eq!(data.outputs.sum.to_bits(), sum.to_bits());
        assert_eq!(d.instance.time(), 3.0 * STEP);
        assert_eq!(
            d.instance.state() == fmi2::State::StepFailed,
            discarded,
            "{:?}",
            d.instance.state()
        );
    }
}

#[test]
fn a_step_allocates_nothing() {
    let mut d = running(1);
    let before = allocations();
    for n in 1..101 {
        d.step(n as f64 * STEP, STEP).unwrap();
    }
    assert_eq!(allocations() - before, 0);
    // The undone step too: the copy is swapped back, not made again.
    integer(&mut d, "fail", 2);
    let before = allocations();
    let why = d.step(101.0 * STEP, STEP);
    let counted = allocations() - before;
    assert!(why.is_err());
    // The refusal's message is the only allocation (format! and the logger).
    assert!(counted < 10, "{counted}");
}

/// One register more in the state's tree.
fn one_more_register(tree: &mut Value) {
    if let Value::Seq(v) = field_mut(tree, &["data", "state", "values"]) {
        v.push(Value::F64(0.0));
    }
}

#[test]
fn a_restored_state_is_checked_against_what_its_parameters_build() {
    let mut d = running(5);
    let base = d.save().unwrap();
    let why = d.refusal_of(&base, one_more_register);
    assert!(
        why.contains("field 'state.values' has 5 registers, the parameters make 4"),
        "{why}"
    );
    // With the length too the state fits: the Built part is made for its parameters.
    let crafted = d
        .craft(&base, |t| {
            one_more_register(t);
            *field_mut(t, &["data", "parameters", "length"]) = Value::I32(5);
            *field_mut(t, &["data", "parameters", "scale"]) = Value::F64(0.2);
        })
        .unwrap()
        .unwrap();
    d.load(&crafted).unwrap();
    d.step(5.0 * STEP, STEP).unwrap();
    assert_eq!(d.instance.data().state.as_ref().unwrap().values.len(), 5);
}

#[test]
fn the_parameters_of_a_restored_state_must_be_resolved() {
    let mut d = running(2);
    let base = d.save().unwrap();
    let why = d.refusal_of(&base, |t| {
        *field_mut(t, &["data", "parameters", "scale"]) = Value::F64(3.0);
    });
    assert!(
        why.contains(
            "parameter 'scale' = 3.0 is not what initialisation makes of the parameters, 0.25"
        ),
        "{why}"
    );
}

#[test]
fn a_restore_keeps_the_workspace_of_the_same_parameters() {
    let mut d = running(0);
    d.step(0.0, STEP).unwrap();
    let saved = d.save().unwrap();
    for n in 1..4 {
        d.step(n as f64 * STEP, STEP).unwrap();
    }
    assert_eq!(d.instance.data().outputs.workspace_steps, 4);
    d.load(&saved).unwrap();
    d.step(STEP, STEP).unwrap();
    // The restored state runs on with the instance's workspace (same Built part): its
    // count goes on from 4, the data come from the state.
    assert_eq!(d.instance.data().outputs.workspace_steps, 5);
}
