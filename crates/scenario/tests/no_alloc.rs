//! A counting global allocator proves that a simulation run allocates nothing once its trajectory buffers are
//! sized (the step loop, the integrator, the controller and the reference table are allocation-free).

use armctl_scenario::Scenario;
use armctl_sim::Trajectory;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn repeated_runs_do_not_allocate() {
    for (integrator, rate) in [
        ("dopri5", None),
        ("rk4", None),
        ("dopri5", Some(2000.0)),
        ("rk4", Some(2000.0)),
    ] {
        let mut sc = Scenario::thesis();
        sc.simulation.integrator = integrator.into();
        sc.simulation.control_rate_hz = rate;
        // Cold runs (built without a cache) and warm ones (through a cache: the reference tip path of the first
        // run reused) alike.
        let mut cache = armctl_scenario::BuildCache::new();
        for (setup, warm) in [
            (sc.build().unwrap(), false),
            (sc.build_with(&mut cache).unwrap(), true),
        ] {
            let mut traj = Trajectory::default();
            setup.simulate_into(&mut traj).unwrap();
            let before = ALLOCATIONS.load(Ordering::SeqCst);
            let stats = setup.simulate_into(&mut traj).unwrap();
            let after = ALLOCATIONS.load(Ordering::SeqCst);
            assert!(stats.ode.accepted > 1000);
            assert_eq!(
                after - before,
                0,
                "{integrator} (control rate {rate:?}, warm {warm}): {} allocations in a run",
                after - before
            );
        }
    }
}
