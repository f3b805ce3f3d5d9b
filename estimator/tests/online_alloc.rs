//! The filters' step allocates nothing (a counting global allocator watches 2000 steps of each).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::online::{
    FilterKind, FilterParams, FilterSettings, Measurement, OnlineFilter, SensorSet,
};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every method forwards to the system allocator with the caller's arguments unchanged, so
// the allocator contract is `System`'s; the counting touches only atomics and never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_does_not_allocate() {
    let rig = RigConfig::default();
    let rows = simulate_session(&rig, 2.0, 1, true).expect("sim");
    let meas: Vec<Measurement> = rows.iter().map(Measurement::from_row).collect();
    let params = FilterParams::nominal(&rig);
    for kind in FilterKind::ALL {
        for sensors in SensorSet::ALL {
            let settings = FilterSettings::new(kind, sensors, &rig);
            let mut f = OnlineFilter::new(&params, &settings).expect("filter");
            let mut acc = 0.0;
            let before = ALLOCS.load(Ordering::SeqCst);
            for (r, m) in rows.iter().zip(&meas) {
                acc += f.step(r.tau2, m).q[0];
            }
            let after = ALLOCS.load(Ordering::SeqCst);
            assert!(acc.is_finite());
            assert_eq!(
                after - before,
                0,
                "{} {}: {} allocations in {} steps",
                kind.id(),
                sensors.id(),
                after - before,
                rows.len()
            );
        }
    }
    // The counter works: a Vec allocates.
    let before = ALLOCS.load(Ordering::SeqCst);
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(ALLOCS.load(Ordering::SeqCst) > before && v.len() == 16);
}
