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
use fmi2::{get, set, DefaultExperiment, Environment, Log, Model, ModelInfo, StepError, Variables};
use serde::{Deserialize, Serialize};

pub const CHANNELS: usize = 10;
pub const RATE_FILE: &str = "default_decay_rate.txt";

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Dahlquist {
    decay_rate: f64,
    x0: [f64; CHANNELS],
    x_max: f64,
    integrator: String,
    euler_substeps: i32,
    u: [f64; CHANNELS],
    hold: bool,
    panic_on_step: bool,
    x: [f64; CHANNELS],
    steps_taken: i32,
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

impl Dahlquist {
    fn advance(&self, step: f64) -> [f64; CHANNELS] {
        if self.hold {
            return self.x;
        }
        let k = self.decay_rate;
        let mut next = self.x;
        for (x, u) in next.iter_mut().zip(self.u) {
            if self.integrator == "exact" {
                let equilibrium = u / k;
                *x = equilibrium + (*x - equilibrium) * (-k * step).exp();
            } else {
                let h = step / self.euler_substeps as f64;
                for _ in 0..self.euler_substeps {
                    *x += h * (-k * *x + u);
                }
            }
        }
        next
    }
}

impl Model for Dahlquist {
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

    fn declare(v: &mut Variables<Self>) {
        v.real("k", get!(decay_rate))
            .parameter(set!(decay_rate))
            .unit("1/s")
            .check(positive)
            .description("Decay rate k");
        for i in 0..CHANNELS {
            v.real(format!("x0[{}]", i + 1), get!(x0[i]))
                .parameter(set!(x0[i]))
                .description(format!("Initial value of x[{}]", i + 1));
        }
        v.real("x_max", get!(x_max))
            .tunable_parameter(set!(x_max))
            .check(positive)
            .description("A step that would drive any |x| above this is discarded");
        v.string("integrator", get!(integrator))
            .parameter(set!(integrator))
            .check(|s: &String| match s.as_str() {
                "exact" | "euler" => Ok(()),
                other => Err(format!("'{other}' is not one of: exact, euler")),
            })
            .description("Update formula: exact | euler");
        v.integer("euler_substeps", get!(euler_substeps))
            .parameter(set!(euler_substeps))
            .min(1)
            .max(1_000_000)
            .description("Explicit Euler substeps per communication step");
        for i in 0..CHANNELS {
            v.real(format!("u[{}]", i + 1), get!(u[i]))
                .input(set!(u[i]))
                .description(format!("Input of equation {}", i + 1));
        }
        v.boolean("hold", get!(hold))
            .input(set!(hold))
            .description("While true, the states do not change");
        v.boolean("panic_on_step", get!(panic_on_step))
            .input(set!(panic_on_step))
            .description("Test hook: while true, fmi2DoStep panics inside the model");
        for i in 0..CHANNELS {
            v.real(format!("x[{}]", i + 1), get!(x[i]))
                .output()
                .depends_on(&[])
                .initially_depends_on(&[format!("x0[{}]", i + 1)])
                .description(format!("State of equation {}", i + 1));
        }
        v.integer("steps_taken", get!(steps_taken))
            .output()
            .depends_on(&[])
            .initially_depends_on::<&str>(&[])
            .description("Number of completed communication steps");
    }

    fn new(env: &Environment) -> Result<Self, String> {
        let decay_rate = read_rate(env)?;
        let x0 = std::array::from_fn(|i| (i + 1) as f64);
        Ok(Self {
            decay_rate,
            x0,
            x_max: 1e6,
            integrator: "exact".into(),
            euler_substeps: 1,
            u: [0.0; CHANNELS],
            hold: false,
            panic_on_step: false,
            x: x0,
            steps_taken: 0,
        })
    }

    fn calculate_initial_outputs(&mut self, _log: &Log) -> Result<(), String> {
        self.x = self.x0;
        Ok(())
    }

    fn exit_initialization(&mut self, log: &Log) -> Result<(), String> {
        self.x = self.x0;
        log.info(
            "logEvents",
            &format!(
                "initialized with k = {} 1/s, integrator {}",
                self.decay_rate, self.integrator
            ),
        );
        Ok(())
    }

    fn do_step(&mut self, _time: f64, step: f64, _log: &Log) -> Result<(), StepError> {
        if self.panic_on_step {
            panic!("panic_on_step is set");
        }
        let next = self.advance(step);
        if let Some(i) = next.iter().position(|x| x.is_nan() || x.abs() > self.x_max) {
            return Err(StepError::Discard(format!(
                "x[{}] would reach {} beyond x_max = {}",
                i + 1,
                next[i],
                self.x_max
            )));
        }
        self.x = next;
        self.steps_taken += 1;
        Ok(())
    }
}
