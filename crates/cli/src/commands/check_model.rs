//! `armctl check-model`: the model properties the certificate needs, each with its worst residual.

use crate::args::CheckModelArgs;
use crate::settings;
use crate::table::{num, Table};
use anyhow::{Context, Result};
use armctl_analysis::check_model::check_model as run_checks;
use armctl_analysis::constants::{model_constants, planar2_constants};
use armctl_analysis::rigorous::RigorOptions;
use armctl_dynamics::Dynamics;
use armctl_sim::scenario::Setup;
use std::process::ExitCode;

/// `armctl check-model`.
pub fn check_model(args: CheckModelArgs) -> Result<ExitCode> {
    let sc = settings::load(args.scenario.as_deref())?;
    let setup = sc
        .build()
        .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
    macro_rules! checks {
        ($($v:ident),*) => {
            match &setup {
                $(Setup::$v(s) => (run_checks(&s.plant, args.samples, args.seed), s.plant.name().to_string()),)*
            }
        };
    }
    let (checks, robot) = checks!(Planar2, Urdf1, Urdf2, Urdf3, Urdf4, Urdf5, Urdf6, Urdf7);
    let rigor = RigorOptions {
        max_boxes: args.rigor_boxes,
        ..RigorOptions::default()
    };
    macro_rules! constants {
        ($($v:ident),*) => {
            match &setup {
                Setup::Planar2(s) => planar2_constants(&s.plant),
                $(Setup::$v(s) => model_constants(&s.plant, &rigor),)*
            }
        };
    }
    let constants = constants!(Urdf1, Urdf2, Urdf3, Urdf4, Urdf5, Urdf6, Urdf7);
    let all_pass = checks.iter().all(|c| c.pass);
    if args.json {
        let v = serde_json::json!({"robot": robot, "checks": checks, "constants": constants, "pass": all_pass});
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "robot {robot} (scenario {}), {} random states, seed {}\n",
            sc.name, args.samples, args.seed
        );
        let mut t = Table::new(&["property", "worst residual", "tolerance", "verdict"]);
        for c in &checks {
            t.row(vec![
                c.property.clone(),
                num(c.worst_residual),
                num(c.tolerance),
                if c.pass { "PASS".into() } else { "FAIL".into() },
            ]);
        }
        print!("{}", t.render());
        let mut t = Table::new(&["constant", "value", "label", "method"]);
        for (n, l) in [
            ("lambda_m", &constants.lambda_m),
            ("lambda_M", &constants.lambda_big_m),
            ("k_C", &constants.k_c),
            ("k_g", &constants.k_g),
            ("G-bar", &constants.g_bar),
        ] {
            t.row(vec![
                n.into(),
                num(l.value),
                l.label.name().into(),
                l.method.clone(),
            ]);
        }
        print!("\n{}", t.render());
    }
    Ok(if all_pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}
