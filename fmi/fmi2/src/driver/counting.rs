//! The system allocator, counting each thread's allocations, for the tests that a step
//! allocates nothing. A test binary installs it with
//! `#[global_allocator] static COUNTING: Counting = Counting;` and reads [`allocations`]
//! around the calls it measures.

use super::Driver;
use crate::model::Model;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Per thread, so that the test harness's own threads do not count.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

pub struct Counting;

// SAFETY: every call is forwarded unchanged to the system allocator; counting touches only
// a const-initialised thread-local cell without destructor, which does not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// The allocations (and reallocations) of this thread so far, when [`Counting`] is the
/// global allocator.
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

impl<M: Model> Driver<M> {
    /// The allocations of `count` steps of `step` s from the instance's time, each after
    /// `inputs(self, n)` has set the inputs of step n (not counted), when [`Counting`] is
    /// the global allocator.
    pub fn allocations_of_steps(
        &mut self,
        count: usize,
        step: f64,
        mut inputs: impl FnMut(&mut Self, usize) -> Result<(), String>,
    ) -> Result<usize, String> {
        let mut counted = 0;
        for n in 0..count {
            inputs(self, n)?;
            let time = self.instance.time();
            let before = allocations();
            self.step(time, step)?;
            counted += allocations() - before;
        }
        Ok(counted)
    }
}
