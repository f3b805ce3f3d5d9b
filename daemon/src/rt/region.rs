//! The control cycle, marked on its thread. `run_experiment` enters a [`CycleRegion`] for its
//! loop; [`in_cycle`] says whether the calling thread is inside one. Production code never asks:
//! the marker exists so that a test's counting allocator can prove that nothing the cycle calls
//! allocates (`daemon/tests/cycle_alloc.rs`), through the real drivers, sink and safety layer.

use std::cell::Cell;

thread_local! {
    static IN_CYCLE: Cell<bool> = const { Cell::new(false) };
}

/// Whether the calling thread is inside the control cycle (safe to call from an allocator: the
/// thread-local is constant-initialised and has no destructor).
pub fn in_cycle() -> bool {
    IN_CYCLE.try_with(Cell::get).unwrap_or(false)
}

/// The control cycle on this thread, from [`enter`](Self::enter) until the guard is dropped.
#[derive(Debug)]
pub struct CycleRegion(());

impl CycleRegion {
    /// Mark the calling thread as inside the cycle.
    pub fn enter() -> Self {
        IN_CYCLE.with(|c| c.set(true));
        Self(())
    }
}

impl Drop for CycleRegion {
    fn drop(&mut self) {
        IN_CYCLE.with(|c| c.set(false));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_region_covers_its_thread_only_and_ends_with_the_guard() {
        assert!(!in_cycle());
        {
            let _r = CycleRegion::enter();
            assert!(in_cycle());
            assert!(!std::thread::spawn(in_cycle).join().unwrap());
        }
        assert!(!in_cycle());
    }
}
