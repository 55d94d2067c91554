//! The plant driven from Rust through the layer (`fmi2::Driver`): for the allocation test,
//! the restored-state properties and the Rust side of the plant benchmark.

use crate::FlexArmPlant;

pub type Driver = fmi2::Driver<FlexArmPlant>;

/// An instantiated plant with the shipped arms of this source tree as its resources.
pub fn with_shipped_arms() -> Result<Driver, String> {
    Driver::new(arm::shipped_dir().join(".."))
}
