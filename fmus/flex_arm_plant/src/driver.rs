//! The plant driven from Rust through the layer's `Instance` (what `fmi2Instantiate` makes,
//! without the C API): for the allocation test and the Rust side of the plant benchmark.

use crate::FlexArmPlant;
use fmi2::{Environment, Function, Instance, Logger, Outcome, Refusal, Variables};
use std::path::PathBuf;

pub struct Driver {
    pub instance: Instance<FlexArmPlant>,
    table: Variables<FlexArmPlant>,
}

fn message<T>(outcome: Outcome<T>) -> Result<T, String> {
    outcome.map_err(|r| match r {
        Refusal::Refused(why) | Refusal::Error(why) | Refusal::Discard(why) => why,
    })
}

impl Driver {
    /// An instantiated plant with its arm descriptions in `resource_dir`.
    pub fn new(resource_dir: PathBuf) -> Result<Self, String> {
        let env = Environment {
            instance_name: "driver".into(),
            resource_dir: Some(resource_dir),
        };
        let logger = Logger::new(None, std::ptr::null_mut(), "driver", &[], false);
        let guid = fmi2::guid::<FlexArmPlant>()?;
        let instance = Instance::new(logger, fmi2::types::CO_SIMULATION, &guid, &env)?;
        Ok(Self {
            instance,
            table: fmi2::table::<FlexArmPlant>()?,
        })
    }

    /// The shipped arms' folder of this source tree.
    pub fn with_shipped_arms() -> Result<Self, String> {
        Self::new(arm::shipped_dir().join(".."))
    }

    pub fn vr(&self, name: &str) -> Result<u32, String> {
        self.table
            .by_name(name)
            .map(|(vr, _)| vr)
            .ok_or_else(|| format!("no variable '{name}'"))
    }

    pub fn set_reals(&mut self, values: &[(&str, f64)]) -> Result<(), String> {
        for (name, value) in values {
            let vr = self.vr(name)?;
            message(self.instance.set(Function::SetReal, &[vr], &[*value]))?;
        }
        Ok(())
    }

    pub fn set_string(&mut self, name: &str, value: &str) -> Result<(), String> {
        let vr = self.vr(name)?;
        message(
            self.instance
                .set(Function::SetString, &[vr], &[value.to_string()]),
        )?;
        Ok(())
    }

    pub fn set_boolean(&mut self, name: &str, value: bool) -> Result<(), String> {
        let vr = self.vr(name)?;
        message(self.instance.set(Function::SetBoolean, &[vr], &[value]))?;
        Ok(())
    }

    /// Setup, initialization mode and its end, at time 0.
    pub fn initialize(&mut self) -> Result<(), String> {
        message(self.instance.setup_experiment(None, 0.0, None))?;
        message(self.instance.enter_initialization_mode())?;
        message(self.instance.exit_initialization_mode())?;
        Ok(())
    }

    /// `fmi2DoStep` from `time` by `step`.
    pub fn step(&mut self, time: f64, step: f64) -> Result<(), String> {
        message(self.instance.do_step(time, step)).map(|_| ())
    }

    pub fn get_reals(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        message(self.instance.get(Function::GetReal, vrs, out)).map(|_| ())
    }
}
