//! `armctl compare`: several controllers on one scenario, one table, overlaid plots.

use super::output::{announce_report, open_in_browser, write_outputs, write_report, SolverInfo};
use crate::args::CompareArgs;
use crate::settings;
use crate::table::{num, opt_time, Table};
use anyhow::{bail, Context, Result};
use armctl_control::ControlLaw;
use armctl_report::files::{write_atomic, write_json};
use armctl_report::html::Kind;
use armctl_report::plots::compare_figures;
use armctl_scenario::RunInfo;
use armctl_sim::metrics::rank_by_steady_rms;
use armctl_sim::metrics::Metrics;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Serialize)]
struct Entry {
    controller: String,
    metrics: Metrics,
    run: RunInfo,
    solver: SolverInfo,
}

/// `armctl compare`.
pub fn compare(args: CompareArgs) -> Result<ExitCode> {
    if args.overrides.controller.is_some() {
        bail!("`--controller` does not apply to compare, which runs every law of `--controllers` (default: all seven)");
    }
    let base = settings::resolve(args.scenario.as_deref(), &args.overrides)?;
    let laws: Vec<ControlLaw> = match &args.controllers {
        None => ControlLaw::ALL.to_vec(),
        Some(list) => list
            .split(',')
            .map(|s| {
                s.trim()
                    .parse::<ControlLaw>()
                    .map_err(|e| anyhow::anyhow!("`--controllers`: {e}"))
            })
            .collect::<Result<_>>()?,
    };
    for (i, law) in laws.iter().enumerate() {
        if laws[..i].contains(law) {
            bail!("`--controllers`: `{law}` is listed twice; each law is one run and one folder");
        }
    }
    let dir = args
        .output
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&base.name).join("compare"));
    let _lock = super::output::lock_folder(&dir)?;
    // Staged: a compare killed while writing leaves the previous comparison as it was.
    let stage = armctl_report::run_folder::Staging::begin(&dir)?;
    let out_dir = stage.path().to_path_buf();
    let mut entries = Vec::new();
    let mut trajectories = Vec::new();
    for law in &laws {
        let mut sc = base.clone();
        sc.controller.law = *law;
        let setup = sc
            .build()
            .with_context(|| format!("scenario `{}` with `{law}` is invalid", sc.name))?;
        if Some(law) == laws.first() {
            super::output::warn_model(&setup, args.output.quiet);
        }
        let start = Instant::now();
        let out = setup
            .run()
            .with_context(|| format!("scenario `{}` with `{law}` failed", sc.name))?;
        let wall = start.elapsed().as_secs_f64();
        write_outputs(&setup, &out, wall, &out_dir.join(law.name()), false)?;
        entries.push(Entry {
            controller: law.name().to_string(),
            metrics: out.metrics.clone(),
            run: out.info.clone(),
            solver: SolverInfo::new(&out.stats, &out.info.integrator, wall),
        });
        trajectories.push((law.name().to_string(), setup, out));
    }
    // Rank by the steady-state rms error.
    let order = rank_by_steady_rms(entries.iter().map(|e| &e.metrics));
    let mut table = Table::new(&[
        "rank",
        "controller",
        "settle 0.05 rad",
        "settle 0.001 rad",
        "steady rms |e| (rad)",
        "steady max |e| (rad)",
        "max |tau| (N m)",
        "steps",
    ]);
    let mut csv = String::from(
        "rank,controller,settling_0.05_s,settling_0.001_s,steady_rms_error_norm_rad,steady_max_error_norm_rad,max_abs_torque_nm,steps\n",
    );
    for (rank, &k) in order.iter().enumerate() {
        let e = &entries[k];
        let m = &e.metrics;
        let tau = m.max_abs_torque_nm.iter().copied().fold(0.0, f64::max);
        table.row(vec![
            format!("{}", rank + 1),
            e.controller.clone(),
            opt_time(m.settling_time_s["0.05"]),
            opt_time(m.settling_time_s["0.001"]),
            num(m.steady.rms_error_norm_rad),
            num(m.steady.max_error_norm_rad),
            num(tau),
            format!("{}", e.solver.steps),
        ]);
        let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            rank + 1,
            e.controller,
            opt(m.settling_time_s["0.05"]),
            opt(m.settling_time_s["0.001"]),
            m.steady.rms_error_norm_rad,
            m.steady.max_error_norm_rad,
            tau,
            e.solver.steps
        );
    }
    write_atomic(&out_dir.join("compare.csv"), csv.as_bytes())?;
    write_json(&out_dir.join("compare.json"), &entries)?;
    if !args.output.no_figures {
        let runs: Vec<(String, &armctl_sim::Trajectory)> = trajectories
            .iter()
            .map(|(n, _, o)| (n.clone(), &o.trajectory))
            .collect();
        let planar = trajectories.iter().all(|(_, s, _)| s.planar2().is_some());
        compare_figures(&runs, &out_dir, planar)?;
    }
    let views: Vec<(&str, &armctl_scenario::Setup, &armctl_scenario::RunOutput)> = trajectories
        .iter()
        .map(|(n, s, o)| (n.as_str(), s, o))
        .collect();
    let report = stage.final_path(&write_report(Kind::Compare, &views, None, &out_dir)?);
    stage.commit()?;
    if !args.output.quiet {
        println!(
            "scenario {}: {} controllers, ranked by steady rms |e|\n",
            base.name,
            laws.len()
        );
        print!("{}", table.render());
        println!(
            "\nwrote compare.csv, compare.json, report.html, figures and one folder per controller to {}/",
            dir.display()
        );
        announce_report(&report, args.output.open);
    } else if args.output.open {
        open_in_browser(&report);
    }
    Ok(ExitCode::SUCCESS)
}
