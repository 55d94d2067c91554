//! Design and runtime of one disturbance-observer (DOB) channel with a
//! pole-placement (RST) joint servo, after section IV of the paper
//! (equations (45)-(57)) and DESIGN.md section 5. Plain Rust, no FMI.
//!
//! - [`zoh`]: the nominal joint model `K_t N / (s (J s + b))` (or any strictly
//!   proper `num(s)/den(s)`) discretised exactly with a zero-order hold into
//!   `G_n = B_n / A_n` (46), (55).
//! - [`design`]: `B_n = z^-d b_d B+ B-` (49)-(50), the low-pass `Q_f`, the
//!   observer filter `Q_d` (51)-(53), and `F_y = Q_d A_n`, `F_u = Q_d B_n` so
//!   that `d_hat = F_y y - F_u u`.
//! - [`servo`]: `K = S / R` with `R = (1 - z^-1) R'` (56) from
//!   `A R + B S = A_c A_o` (57), run in Åström's anti-windup form.
//! - [`channel`]: parameters -> [`channel::ChannelDesign`], which runs the
//!   signals of a [`channel::ChannelState`] with `step(state, inputs) -> outputs`.
//! - [`poly`], [`roots`], [`filter`]: polynomials in `z^-1`, their roots, and
//!   an allocation-free second-order-section filter.
//!
//! The runtime types come in pairs: the design (coefficients, made once from
//! the parameters) and its state (the signal memory, made at rest by the
//! design), so that a state can be copied, saved and restored on its own, and
//! checked against its design ([`StateMismatch`]).
//!
//! Every design function validates its inputs and returns
//! [`DesignError`] naming the parameter; the runtime `step` methods neither
//! allocate nor panic.
//!
//! ```
//! use dob::channel::{ChannelDesign, ChannelInputs, ChannelParams};
//!
//! let design = ChannelDesign::new(ChannelParams::default())?;
//! let mut channel = design.rest();
//! let out = design.step(&mut channel, &ChannelInputs {
//!     q_ref: 0.1,
//!     q_meas: 0.0,
//!     i_ff: 0.0,
//!     enable_dob: true,
//!     enable_servo: true,
//! });
//! assert!(out.i_cmd.abs() <= design.params().i_max);
//! # Ok::<(), dob::DesignError>(())
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod channel;
pub mod design;
mod error;
#[cfg(test)]
mod exact_plant;
pub mod filter;
pub mod margins;
pub mod poly;
pub mod roots;
pub mod servo;
pub mod zoh;

pub use error::{DesignError, StateMismatch};
/// Complex numbers of frequency responses and roots.
pub use nalgebra::Complex;
