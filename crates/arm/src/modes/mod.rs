//! Assumed modes of the flexible links (clamped-free Euler-Bernoulli beams).
//!
//! A flexible link (see [`crate::Flexible`]) is a uniform beam whose neutral axis runs along
//! the body x-axis from the joint (x = 0, clamped) to x = `length` (free). Its deformation
//! is the assumed-mode expansion of the paper's (2): `u_f(x) = S(x) q_f`, so that a point of
//! the beam sits at `u(x) = u0(x) + S(x) q_f` in the body frame with `u0 = [x, 0, 0]`, the
//! paper's (1), (3).
//!
//! # Conventions
//!
//! * **Mode shapes** are the clamped-free beam's eigenfunctions
//!   `φ_n(x) = cosh βx − cos βx − σ_n (sinh βx − sin βx)` ([`ClampedFreeMode`]), scaled so
//!   that `φ_n(L) = 1`: a modal coordinate is that mode's tip deflection in metres. With
//!   [`ModeBasis::TipCorrected`] the last two are replaced by the static deflections under a
//!   tip force and a tip moment, and the m functions are the Ritz modes of the beam in that
//!   span, again each with unit tip deflection.
//! * **Modal coordinates**: with `m` modes per direction, `q_f` has `n = 2m` entries
//!   `[y-mode 1, ..., y-mode m, z-mode 1, ..., z-mode m]`, each that mode's tip deflection
//!   in metres.
//! * **Shape matrix** `S(x)` (3 × n): row 0 (axial) is zero, row 1 holds `φ_j(x)` in the
//!   y columns, row 2 holds `φ_j(x)` in the z columns.
//! * **Slope matrix** `Θ(x)` (3 × n, rad per m of modal coordinate): the small rotation of
//!   the cross-section at x is `θ(x) = Θ(x) q_f`, a rotation vector in body axes. A
//!   y-deflection v turns the cross-section about +z by `dv/dx` (row 2, y columns:
//!   `+φ_j'`); a z-deflection w turns it about +y by `−dw/dx` (row 1, z columns: `−φ_j'`);
//!   there is no torsion (row 0 zero).
//!
//! # Mass matrix and inertial forces
//!
//! With the body's angular velocity `ω` in body axes as the rotational velocity and `A` the
//! body-to-inertial rotation, the kinetic energy (5), (6) of the beam is
//! `½ [Ṙ; ω; q̇_f]ᵀ M [Ṙ; ω; q̇_f]` with the blocks of (7), (8):
//!
//! ```text
//! M_RR = m_b I         M_Rθ = −A s̃_t(q_f)           M_Rf = A S̄
//!                      M_θθ = I_θθ(q_f)             M_θf = ∫ρ ũ S dx   (3 × n)
//!                                                   M_ff = ∫ρ Sᵀ S dx
//! ```
//!
//! where `s_t = s0 + S̄ q_f` is the deformed first moment and `I_θθ = ∫ρ ũᵀũ dx` the inertia
//! about the body origin. All of them follow from the constant shape integrals
//! `S̄_kl = ∫ρ S_kᵀ S_l dx` and `s̄_kl = ∫ρ u0_k S_l dx` (Shabana, *Dynamics of Multibody
//! Systems*, ch. 5), computed once in [`LinkModes::new`]; the strain energy of (9), (10)
//! gives the modal stiffness `K_ff` (the paper's `S_ff`). The deformation-dependent blocks
//! and the velocity-product terms of (18), (19) are evaluated from these integrals at run
//! time in one place, `multibody::terms` (for the whole body, the beam with the rigid
//! masses it carries), which tests them against direct integration over the deformed beam.
//!
//! # Modules
//!
//! * [`quadrature`]: the Gauss-Legendre rule the integrals are computed with;
//! * [`beam`]: the clamped-free beam modes ([`beta_l`], [`ClampedFreeMode`]);
//! * [`link`]: one link's modes in both directions and its constant modal integrals
//!   ([`LinkModes`], [`Attachment`]).

pub mod beam;
pub mod link;
pub mod quadrature;
#[cfg(test)]
mod tests;

pub use beam::{beta_l, ClampedFreeMode};
pub use link::{Attachment, LinkModes, ModeBasis};
pub use quadrature::GaussLegendre;

/// Most modes per bending direction a link accepts. Euler-Bernoulli theory stops describing a
/// real boom well before this (shear and rotary inertia matter once a half-wave nears a few
/// section depths); the cap keeps every accepted mode inside the range the tests check.
pub const MAX_MODES_PER_DIRECTION: usize = 20;
