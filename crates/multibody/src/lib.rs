//! Constrained flexible multibody dynamics of the 9-joint arm (the paper's section II):
//! body coordinates with assumed modes, revolute joints as position and attitude
//! constraints, and the acceleration-level KKT system with a null-space fallback. Plain
//! Rust: the plant FMU, the controller's trainer, the tests and the benchmarks use this
//! very code.

// The formulas are written in index notation (ε_abc, ∫ρ u_k S_l); loops over index ranges
// keep them recognisable.
#![allow(clippy::needless_range_loop)]

pub mod beam;
pub mod constraints;
pub mod dynamics;
pub mod integrate;
pub mod invariants;
pub mod kinematics;
pub mod layout;
pub mod linalg;
pub mod model;
pub mod state;
pub mod statics;
pub mod terms;

pub use dynamics::{Evaluation, Loads, Solver, Stabilization, Workspace};
pub use layout::{BodyLayout, CoordinateLayout};
pub use model::{ArmModel, ModelOptions};
pub use state::Coordinates;
