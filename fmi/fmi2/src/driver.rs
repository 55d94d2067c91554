//! A model driven from Rust through the layer's `Instance` (what `fmi2Instantiate` makes,
//! without the C API): for tests and benchmarks of the models in Rust, calls by variable
//! name, and FMU states as the bytes a master would store.

use crate::instance::{Instance, Outcome, Refusal};
use crate::logger::Logger;
use crate::model::{Environment, Model};
use crate::snapshot;
use crate::state::Function;
use crate::variables::{Binding, Causality, Variables};
use std::path::PathBuf;

pub mod counting;
pub mod crafted;

pub struct Driver<M: Model> {
    pub instance: Instance<M>,
    table: Variables<crate::Data<M>>,
}

fn message<T>(outcome: Outcome<T>) -> Result<T, String> {
    outcome.map_err(|r| match r {
        Refusal::Refused(why) | Refusal::Error(why) | Refusal::Discard(why) => why,
    })
}

impl<M: Model> Driver<M> {
    /// An instantiated model with `resource_dir` as its resources folder.
    pub fn new(resource_dir: PathBuf) -> Result<Self, String> {
        let env = Environment {
            instance_name: "driver".into(),
            resource_dir: Some(resource_dir),
        };
        let logger = Logger::new(None, std::ptr::null_mut(), "driver", &[], false);
        let guid = crate::guid::<M>()?;
        let instance = Instance::new(logger, crate::types::CO_SIMULATION, &guid, &env)?;
        Ok(Self {
            instance,
            table: crate::table::<M>()?,
        })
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

    /// `fmi2SetReal` of `values` on the value references `vrs`, in one call.
    pub fn set_real_values(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), String> {
        message(self.instance.set(Function::SetReal, vrs, values)).map(|_| ())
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

    /// Every Real output's name and value.
    pub fn real_outputs(&mut self) -> Result<Vec<(String, f64)>, String> {
        let outputs: Vec<(u32, String)> = self
            .table
            .iter()
            .enumerate()
            .filter(|(_, v)| {
                v.causality == Causality::Output && matches!(v.binding, Binding::Real { .. })
            })
            .map(|(vr, v)| (vr as u32, v.name.clone()))
            .collect();
        let vrs: Vec<u32> = outputs.iter().map(|(vr, _)| *vr).collect();
        let mut values = vec![0.0; vrs.len()];
        self.get_reals(&vrs, &mut values)?;
        Ok(outputs.into_iter().map(|(_, n)| n).zip(values).collect())
    }

    /// The instance's FMU state, serialized as `fmi2SerializeFMUstate` writes it.
    pub fn save(&mut self) -> Result<Vec<u8>, String> {
        let p = message(self.instance.get_fmu_state(std::ptr::null_mut()))?;
        let size = message(self.instance.serialized_size(p));
        let bytes = size.and_then(|n| {
            let mut bytes = vec![0; n];
            message(self.instance.serialize(p, &mut bytes)).map(|_| bytes)
        });
        message(self.instance.free_fmu_state(p))?;
        bytes
    }

    /// Restores serialized bytes, as `fmi2DeSerializeFMUstate` and `fmi2SetFMUstate` do.
    pub fn load(&mut self, bytes: &[u8]) -> Result<(), String> {
        let p = message(self.instance.deserialize(bytes, std::ptr::null_mut()))?;
        let restored = message(self.instance.set_fmu_state(p)).map(|_| ());
        message(self.instance.free_fmu_state(p))?;
        restored
    }

    /// `bytes` (a serialized state of this model) edited as a generic tree of values (the
    /// layer's fields and `model`, struct fields by name), encoded again with a valid checksum: a state
    /// that is well-formed but says what the edit says. `None` if the edited tree is not a
    /// value of the model's type at all (a fixed-size array of another length).
    pub fn craft(
        &self,
        bytes: &[u8],
        edit: impl FnOnce(&mut serde_value::Value),
    ) -> Result<Option<Vec<u8>>, String> {
        let guid = self.instance.guid();
        let core: snapshot::Core<crate::Data<M>> = snapshot::decode(guid, "GUID", bytes)?;
        let mut tree = serde_value::to_value(&core).map_err(|e| e.to_string())?;
        edit(&mut tree);
        let Ok(core) = tree.deserialize_into::<snapshot::Core<crate::Data<M>>>() else {
            return Ok(None);
        };
        snapshot::encode(guid, &core).map(Some)
    }
}
