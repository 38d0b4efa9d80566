//! Scenario files: parsing and building (every key validated, budgets checked before allocation) never panic,
//! and an accepted scenario's initial state is finite. Relative robot paths resolve against the repository's
//! `scenarios/` folder, so the seed corpus's URDF and DH robots load.
#![no_main]

use armctl_scenario::Scenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(mut sc) = Scenario::from_toml(text, "fuzz") else {
        return;
    };
    sc.base_dir = Some(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios"));
    // The product's own budgets, scaled down: a legitimate but long scenario (a 400 s Cartesian circle is 4e5 IK
    // solves) is then refused in microseconds instead of building for seconds; what this target looks for is a
    // panic, an abort or work that the budgets do not bound.
    sc.simulation.budget_scale = 1e-2;
    if let Ok(setup) = sc.build() {
        assert!(setup.dof() >= 1);
        assert!(setup.config().t_end.is_finite());
    }
});
