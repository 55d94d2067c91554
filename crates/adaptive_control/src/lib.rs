//! The laws of the outer controller of the paper's section III: Part B, the dynamics
//! control strategy (adaptive law and switching term), the distributed PID baseline of
//! Fig. 11, and the task-space reference generator of the experiments, in plain Rust over
//! the controller's rigid model of the arm (`rigid_arm`). The `nn_adaptive_ctrl` FMU binds
//! them to its variables.

pub mod adaptive;
pub mod model;
pub mod path_clock;
pub mod pid;
pub mod reference;
pub mod velocity_filter;

pub use adaptive::{AdaptiveController, AdaptiveGains, AdaptiveOutput, JointReference};
pub use model::{ArmModel, BasePose, EndEffector};
pub use path_clock::PathClock;
pub use pid::{JointPid, PidGains};
pub use velocity_filter::{CutoffError, FilterState, VelocityFilter};
