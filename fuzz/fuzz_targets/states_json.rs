//! States files of `armctl dynamics` (JSON): reading and evaluating them with the command's own code never panics
//! on the bundled UR5 (6 joints) and the mimic-coupled UR5 with gripper; what is accepted is finite.
#![no_main]

// The command's own module, compiled in directly: depending on the whole CLI would build its web server, figures
// and analyses with fuzzing instrumentation for the sake of these three functions.
#[allow(dead_code)]
#[path = "../../crates/cli/src/states.rs"]
mod states;

use armctl_dynamics::model::urdf::{parse_with, UrdfOptions};
use armctl_dynamics::model::Model;
use libfuzzer_sys::fuzz_target;
use states::{evaluate_samples, gravity_of, joint_order};
use std::sync::OnceLock;

fn models() -> &'static [Model] {
    static MODELS: OnceLock<Vec<Model>> = OnceLock::new();
    MODELS.get_or_init(|| {
        ["ur5.urdf", "ur5_gripper.urdf"]
            .iter()
            .map(|f| {
                let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../assets/urdf")
                    .join(f);
                let text = std::fs::read_to_string(path).unwrap();
                parse_with(
                    &text,
                    nalgebra::Vector3::new(0.0, 0.0, -9.81),
                    &UrdfOptions::default(),
                )
                .unwrap()
            })
            .collect()
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(states) = serde_json::from_slice::<serde_json::Value>(data) else {
        return;
    };
    if let Ok(g) = gravity_of(&states, None) {
        assert!(g.iter().all(|x| x.is_finite()));
    }
    let Some(samples) = states.get("samples").and_then(|s| s.as_array()) else {
        return;
    };
    for model in models() {
        let Ok(perm) = joint_order(&states, model, std::path::Path::new("fuzz.json")) else {
            continue;
        };
        let tip = model.default_tip().unwrap_or("tool0").to_string();
        if let Ok(out) = evaluate_samples(
            samples,
            model,
            &perm,
            &tip,
            model.massless_coordinates().is_empty(),
        ) {
            assert_eq!(out.len(), samples.len());
        }
    }
});
