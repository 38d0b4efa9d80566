//! The fuzz seeds (the bundled robots, DH tables, scenarios and sweeps, plus fuzz/seeds/: the inputs that once hung
//! or aborted) through the checks of the fuzz targets, on stable in every `cargo test`: no panic, and what is
//! accepted is usable.

use armctl_dynamics::model::urdf::{parse_with, MimicMode, UrdfOptions};
use armctl_dynamics::model::Data;
use armctl_scenario::sweep::Sweep;
use armctl_scenario::Scenario;
use std::path::{Path, PathBuf};

/// The seed files of a fuzz target: `fuzz/seeds/<target>/` and the bundled folder `bundled` (files ending in `ext`).
fn seeds(target: &str, bundled: &str, ext: &str) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut out = Vec::new();
    for dir in [root.join("fuzz/seeds").join(target), root.join(bundled)] {
        if let Ok(entries) = std::fs::read_dir(&dir) {
            out.extend(
                entries
                    .map(|e| e.unwrap().path())
                    .filter(|p| p.is_file() && p.extension().is_some_and(|e| e == ext)),
            );
        }
    }
    out.sort();
    assert!(!out.is_empty(), "no seeds for {target}");
    out
}

fn finite_model(model: &armctl_dynamics::model::Model) {
    let n = model.nv();
    let mut data = Data::new(model);
    let q: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
    let tau = armctl_dynamics::algorithms::rnea::rnea(model, &mut data, &q, &q, &q).unwrap();
    assert!(tau.iter().all(|x| x.is_finite()));
}

#[test]
fn model_seeds_parse_and_evaluate() {
    for p in seeds("urdf", "assets/urdf", "urdf") {
        let text = std::fs::read_to_string(&p).unwrap();
        for mimic in [MimicMode::Coupled, MimicMode::Independent] {
            let opts = UrdfOptions {
                strict_inertia: false,
                mimic,
            };
            let model = parse_with(&text, nalgebra::Vector3::new(0.0, 0.0, -9.81), &opts)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            finite_model(&model);
        }
    }
    for p in seeds("dh", "assets/dh", "toml") {
        let text = std::fs::read_to_string(&p).unwrap();
        let model =
            armctl_dynamics::model::dh::parse(&text, nalgebra::Vector3::new(0.0, 0.0, -9.81))
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        finite_model(&model);
    }
}

#[test]
fn scenario_and_sweep_seeds_never_panic_and_issue_cases_are_refused() {
    let scenarios = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    for p in seeds("scenario_toml", "scenarios", "toml") {
        let text = std::fs::read_to_string(&p).unwrap();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let built = Scenario::from_toml(&text, &name).and_then(|mut sc| {
            sc.base_dir = Some(scenarios.clone());
            sc.build()
        });
        // The bundled scenarios build; the inputs of the hardening issue are refused with an error (`issue-*`) or,
        // where the value is legal but once hung (`hang-*`), answered at once either way.
        if !name.starts_with("hang-") {
            assert_eq!(
                built.is_ok(),
                !name.starts_with("issue-"),
                "{name}: {:?}",
                built.err()
            );
        }
    }
    for p in seeds("sweep_toml", "scenarios/sweeps", "toml") {
        let text = std::fs::read_to_string(&p).unwrap();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let sweep = Sweep::from_toml(&text, &name, Some(&scenarios.join("sweeps")), "seed");
        if !name.starts_with("issue-") {
            let sweep = sweep.unwrap_or_else(|e| panic!("{name}: {e}"));
            let point = sweep.point(0).unwrap();
            sweep.scenario(&point).unwrap();
        } else if let Ok(sweep) = sweep {
            // accepted as a file: then its first run is refused when it is built
            let sc = sweep.scenario(&sweep.point(0).unwrap());
            assert!(sc.and_then(|sc| sc.build()).is_err(), "{name} was accepted");
        }
    }
}
