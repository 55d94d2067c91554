//! The assumed modes of the arm's flexible links: clamped-free Euler-Bernoulli beams from
//! `arm::modes`, turned into the modal data the dynamics uses.

use crate::model::{coriolis_products, Attachment, ModalBody, ModeProvider};
use arm::modes::LinkModes;
use nalgebra::DMatrix;

/// Clamped-free beam modes in both bending directions (2), (3).
pub struct BeamModes;

impl ModeProvider for BeamModes {
    fn modal_body(
        &self,
        flexible: &arm::Flexible,
        per_direction: usize,
        damping_ratio: f64,
    ) -> Result<ModalBody, String> {
        let modes = LinkModes::new(flexible, per_direction)?;
        let n = modes.coordinates();
        let first = modes.modal_first_moment();
        Ok(ModalBody {
            count: n,
            first_moment: DMatrix::from_fn(3, n, |r, c| first[(r, c)]),
            shape_products: modes.shape_products().clone(),
            coriolis_products: coriolis_products(modes.shape_products()),
            position_shape: std::array::from_fn(|k| {
                std::array::from_fn(|l| modes.reference_shape_products()[k][l].transpose())
            }),
            stiffness: modes.modal_stiffness().clone(),
            damping: modes.modal_damping(damping_ratio)?,
        })
    }

    fn attachment(
        &self,
        flexible: &arm::Flexible,
        per_direction: usize,
        x: f64,
    ) -> Result<Attachment, String> {
        let modes = LinkModes::new(flexible, per_direction)?;
        let a = modes.attachment(x)?;
        let n = modes.coordinates();
        Ok(Attachment {
            shape: DMatrix::from_fn(3, n, |r, c| a.shape()[(r, c)]),
            slope: DMatrix::from_fn(3, n, |r, c| a.slope()[(r, c)]),
        })
    }
}
