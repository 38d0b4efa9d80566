//! Any URDF arm from Rust, with its joint count known only at run time: read the file, build a scenario for as
//! many joints as it has (a set point held by PD + gravity compensation), run it through the one dispatch point
//! ([`armctl_scenario::Setup`]) and print the result.
//!
//! `cargo run --release -p armctl-scenario --example any_urdf -- assets/urdf/ur5.urdf`

// An example is a program: it prints (the crate's library code never does).
#![allow(clippy::print_stdout)]

use armctl_control::ControlLaw;
use armctl_dynamics::model::urdf;
use armctl_scenario::{GainSpec, InitialSection, ReferenceSection, RobotSection, Scenario};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/urdf/ur5.urdf"),
        PathBuf::from,
    );
    let path = path.canonicalize()?;
    let model = urdf::parse_file(&path, armctl_dynamics::GRAVITY_Z_UP, &Default::default())?;
    let n = model.nv();
    let mut sc = Scenario::thesis();
    sc.name = "any-urdf".into();
    sc.description = format!("{}: hold q = 0.3 rad on every joint", model.name);
    sc.robot = RobotSection {
        urdf: Some(path.display().to_string()),
        ..Default::default()
    };
    sc.reference = ReferenceSection::SetPoint { q: vec![0.3; n] };
    sc.controller.law = ControlLaw::PdGravity;
    sc.controller.kp = GainSpec::Diagonal(vec![400.0; n]);
    sc.controller.kd = GainSpec::Diagonal(vec![40.0; n]);
    sc.initial = InitialSection {
        q: Some(vec![0.0; n]),
        ..Default::default()
    };
    sc.simulation.t_end = 3.0;
    let setup = sc.build()?;
    let out = setup.run()?;
    let settling = out.metrics.settling_time_s["0.05"];
    println!(
        "{} ({} joints): below 0.05 rad from {} on; final |e| {:.2e} rad",
        model.name,
        setup.dof(),
        settling.map_or("never".to_string(), |t| format!("{t:.3} s")),
        out.metrics.final_error_norm_rad
    );
    Ok(())
}
