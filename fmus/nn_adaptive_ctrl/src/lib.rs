//! The outer controller of the paper's section III (Part B, the dynamics control
//! strategy, and the distributed PID baseline of Fig. 11), in plain Rust over the
//! controller's rigid model of the arm (`rigid_arm`). The FMU wrapper and the RBF-BP
//! network (Part A) build on this.

pub mod adaptive;
pub mod pid;

pub use adaptive::{AdaptiveController, AdaptiveGains, AdaptiveOutput, JointReference};
pub use pid::{JointPid, PidGains};
