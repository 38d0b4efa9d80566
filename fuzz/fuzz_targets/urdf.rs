//! URDF text: parsing never panics, and an accepted model evaluates finitely (see common.rs).
#![no_main]

use armctl_dynamics::model::urdf::{parse_with, MimicMode, UrdfOptions};
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for mimic in [MimicMode::Coupled, MimicMode::Independent] {
        let opts = UrdfOptions {
            strict_inertia: false,
            mimic,
        };
        if let Ok(model) = parse_with(text, nalgebra::Vector3::new(0.0, 0.0, -9.81), &opts) {
            common::check_model(&model);
        }
    }
});
