//! Sweep files: parsing (axes, grids, random draws, key paths, base scenario) never panics; for an accepted sweep
//! the run count is consistent and the first run's point and scenario are computed without a panic.
#![no_main]

use armctl_scenario::sweep::Sweep;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/sweeps");
    let Ok(sweep) = Sweep::from_toml(text, "fuzz", Some(&dir), "fuzz") else {
        return;
    };
    let total = sweep.total();
    assert!(total >= 1);
    for id in [0, total / 2, total - 1] {
        if let Ok(point) = sweep.point(id) {
            let _ = sweep.scenario(&point);
        }
    }
});
