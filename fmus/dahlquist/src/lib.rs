//! A test model for the FMI layer, built only for the tests and benchmarks: ten independent
//! Dahlquist equations `dx_i/dt = -k x_i + u_i`, whose exact solution over a step with the
//! input held is `x(t+h) = u/k + (x(t) - u/k) exp(-k h)`. It uses every variable type and
//! every path of the layer:
//! - the default decay rate comes from `resources/default_decay_rate.txt`, so a wrong
//!   resource folder fails at instantiation;
//! - `integrator` (String) selects the exact update or explicit Euler with
//!   `euler_substeps` (Integer) substeps, to show the layer's String and Integer paths;
//! - `hold` (Boolean input) freezes the states;
//! - a step that would drive any |x_i| above `x_max` is discarded (`fmi2Discard`), the
//!   model unchanged, so the master's recovery path can be tested;
//! - `panic_on_step` (Boolean input) makes the next step panic, so that the tests can see
//!   the layer turn a panic into `fmi2Fatal` instead of unwinding into the host.

use fmi2::checks::positive;
use fmi2::{
    get, set, Data, DefaultExperiment, Environment, Initialize, Model, ModelInfo, Start, Step,
    StepError, Variables,
};
use serde::{Deserialize, Serialize};

pub const CHANNELS: usize = 10;
pub const RATE_FILE: &str = "default_decay_rate.txt";

pub struct Dahlquist;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameters {
    decay_rate: f64,
    x0: [f64; CHANNELS],
    /// Tunable: read at each step, not built in.
    x_max: f64,
    integrator: String,
    euler_substeps: i32,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Inputs {
    u: [f64; CHANNELS],
    hold: bool,
    panic_on_step: bool,
}

/// The outputs are the whole state of the equations: the model has no State of its own.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Outputs {
    x: [f64; CHANNELS],
    steps_taken: i32,
}

/// The update formula the parameters select.
pub enum Update {
    Exact { decay_rate: f64 },
    Euler { decay_rate: f64, substeps: u32 },
}

fn read_rate(env: &Environment) -> Result<f64, String> {
    let dir = env.resource_dir.as_ref().ok_or(
        "no resource location was given; the model needs resources/default_decay_rate.txt",
    )?;
    let path = dir.join(RATE_FILE);
    let text = regular_file::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let rate: f64 = text
        .trim()
        .parse()
        .map_err(|e| format!("{}: '{}' is not a number: {e}", path.display(), text.trim()))?;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(format!(
            "{}: the decay rate must be positive",
            path.display()
        ));
    }
    Ok(rate)
}

impl Update {
    fn advance(&self, x: &[f64; CHANNELS], u: &[f64; CHANNELS], step: f64) -> [f64; CHANNELS] {
        let mut next = *x;
        for (x, &u) in next.iter_mut().zip(u) {
            match *self {
                Update::Exact { decay_rate: k } => {
                    let equilibrium = u / k;
                    *x = equilibrium + (*x - equilibrium) * (-k * step).exp();
                }
                Update::Euler {
                    decay_rate: k,
                    substeps,
                } => {
                    let h = step / f64::from(substeps);
                    for _ in 0..substeps {
                        *x += h * (-k * *x + u);
                    }
                }
            }
        }
        next
    }
}

impl Model for Dahlquist {
    type Parameters = Parameters;
    type Inputs = Inputs;
    type Outputs = Outputs;
    type State = ();
    type Built = Update;
    type Workspace = ();

    fn info() -> ModelInfo {
        ModelInfo {
            model_identifier: "dahlquist",
            description:
                "Ten Dahlquist test equations dx/dt = -k x + u (test model of the FMI layer)",
            version: env!("CARGO_PKG_VERSION"),
            default_experiment: DefaultExperiment::fixed_step(2.0, 0.01),
            log_categories: &[],
        }
    }

    fn declare(v: &mut Variables<Data<Self>>) {
        v.real("k", get!(parameters.decay_rate))
            .parameter(set!(parameters.decay_rate))
            .unit("1/s")
            .check(positive)
            .description("Decay rate k");
        for i in 0..CHANNELS {
            v.real(format!("x0[{}]", i + 1), get!(parameters.x0[i]))
                .parameter(set!(parameters.x0[i]))
                .description(format!("Initial value of x[{}]", i + 1));
        }
        v.real("x_max", get!(parameters.x_max))
            .tunable_parameter(set!(parameters.x_max))
            .check(positive)
            .description("A step that would drive any |x| above this is discarded");
        v.string("integrator", get!(parameters.integrator))
            .parameter(set!(parameters.integrator))
            .check(|s: &String| match s.as_str() {
                "exact" | "euler" => Ok(()),
                other => Err(format!("'{other}' is not one of: exact, euler")),
            })
            .description("Update formula: exact | euler");
        v.integer("euler_substeps", get!(parameters.euler_substeps))
            .parameter(set!(parameters.euler_substeps))
            .min(1)
            .max(1_000_000)
            .description("Explicit Euler substeps per communication step");
        for i in 0..CHANNELS {
            v.real(format!("u[{}]", i + 1), get!(inputs.u[i]))
                .input(set!(inputs.u[i]))
                .description(format!("Input of equation {}", i + 1));
        }
        v.boolean("hold", get!(inputs.hold))
            .input(set!(inputs.hold))
            .description("While true, the states do not change");
        v.boolean("panic_on_step", get!(inputs.panic_on_step))
            .input(set!(inputs.panic_on_step))
            .description("Test hook: while true, a step panics inside the model");
        for i in 0..CHANNELS {
            v.real(format!("x[{}]", i + 1), get!(outputs.x[i]))
                .output()
                .depends_on(&[])
                .initially_depends_on(&[format!("x0[{}]", i + 1)])
                .description(format!("State of equation {}", i + 1));
        }
        v.integer("steps_taken", get!(outputs.steps_taken))
            .output()
            .depends_on(&[])
            .initially_depends_on::<&str>(&[])
            .description("Number of completed communication steps");
    }

    fn start(env: &Environment) -> Result<Start<Self>, String> {
        let decay_rate = read_rate(env)?;
        let x0 = std::array::from_fn(|i| (i + 1) as f64);
        Ok(Start {
            parameters: Parameters {
                decay_rate,
                x0,
                x_max: 1e6,
                integrator: "exact".into(),
                euler_substeps: 1,
            },
            inputs: Inputs {
                u: [0.0; CHANNELS],
                hold: false,
                panic_on_step: false,
            },
            outputs: Outputs {
                x: x0,
                steps_taken: 0,
            },
        })
    }

    fn build(p: &Parameters, _env: &Environment) -> Result<Update, String> {
        let decay_rate = p.decay_rate;
        match p.integrator.as_str() {
            "exact" => Ok(Update::Exact { decay_rate }),
            "euler" => Ok(Update::Euler {
                decay_rate,
                substeps: u32::try_from(p.euler_substeps)
                    .map_err(|_| format!("euler_substeps = {}", p.euler_substeps))?,
            }),
            other => Err(format!(
                "parameter 'integrator': '{other}' is not one of: exact, euler"
            )),
        }
    }

    fn workspace(_: &Update) {}

    fn initialize(init: Initialize<'_, Self>) -> Result<(), String> {
        init.outputs.x = init.parameters.x0;
        init.outputs.steps_taken = 0;
        init.log.info(
            "logEvents",
            &format!(
                "initialized with k = {} 1/s, integrator {}",
                init.parameters.decay_rate, init.parameters.integrator
            ),
        );
        Ok(())
    }

    fn do_step(s: Step<'_, Self>) -> Result<(), StepError> {
        if s.inputs.panic_on_step {
            panic!("panic_on_step is set");
        }
        let next = if s.inputs.hold {
            s.outputs.x
        } else {
            s.built.advance(&s.outputs.x, &s.inputs.u, s.step)
        };
        let x_max = s.parameters.x_max;
        if let Some(i) = next.iter().position(|x| x.is_nan() || x.abs() > x_max) {
            return Err(StepError::Discard(format!(
                "x[{}] would reach {} beyond x_max = {x_max}",
                i + 1,
                next[i],
            )));
        }
        s.outputs.x = next;
        s.outputs.steps_taken += 1;
        Ok(())
    }
}
