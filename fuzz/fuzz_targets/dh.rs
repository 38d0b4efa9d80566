//! DH tables (TOML): parsing never panics, and an accepted model evaluates finitely (see common.rs).
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(model) =
        armctl_dynamics::model::dh::parse(text, nalgebra::Vector3::new(0.0, 0.0, -9.81))
    {
        common::check_model(&model);
    }
});
