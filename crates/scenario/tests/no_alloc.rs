//! A counting global allocator proves that a simulation run allocates nothing once its trajectory buffers are
//! sized (the step loop, the integrator, the controller and the reference table are allocation-free).

use armctl_scenario::Scenario;
use armctl_sim::Trajectory;

#[global_allocator]
static GLOBAL: armctl_testkit::CountingAllocator = armctl_testkit::CountingAllocator;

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
            let before = armctl_testkit::allocations();
            let stats = setup.simulate_into(&mut traj).unwrap();
            let after = armctl_testkit::allocations();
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
