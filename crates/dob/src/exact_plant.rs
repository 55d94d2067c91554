//! Test support: a discrete plant simulated exactly, for closing the loop around a channel or
//! a servo in the unit tests.

use crate::filter::{Filter, FilterState};
use crate::poly::{Poly, Zpk};
use crate::zoh::DiscretePlant;

/// The exact discrete plant `B/A` as a filter fed with `u(k-1)`.
pub(crate) struct ExactPlant {
    filter: Filter,
    state: FilterState,
    previous_input: f64,
}

impl ExactPlant {
    pub(crate) fn new(plant: &DiscretePlant) -> Self {
        // B has one sample of delay: realise B z / A and feed u(k-1).
        let advanced = Poly::new(plant.num.coeffs[1..].to_vec());
        let delay = advanced.leading_delay();
        let filter = Filter::from_zpk(&Zpk {
            zeros: advanced.roots().unwrap(),
            poles: plant.poles.clone(),
            gain: advanced.coeffs[delay],
            delay,
        })
        .unwrap();
        Self {
            state: filter.rest(),
            filter,
            previous_input: 0.0,
        }
    }

    /// The output at this sample; the input given to `apply` acts after it.
    pub(crate) fn output(&mut self) -> f64 {
        self.filter.step(&mut self.state, self.previous_input)
    }

    pub(crate) fn apply(&mut self, input: f64) {
        self.previous_input = input;
    }
}
