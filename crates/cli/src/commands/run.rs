//! `armctl run`: one scenario, written to `trajectory.csv`, `metrics.json` and figures.

use crate::args::RunArgs;
use crate::commands::output::{announce_report, open_in_browser, write_outputs, write_report};
use crate::settings;
use crate::table::{list, num, opt_time, Table};
use anyhow::{Context, Result};
use armctl_report::html::Kind;
use armctl_report::run_folder::Staging;
use armctl_scenario::RunOutput;
use armctl_sim::metrics::{threshold_key, SETTLING_THRESHOLDS};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// The terminal summary of one run.
pub fn summary(out: &RunOutput, wall: f64) -> String {
    let m = &out.metrics;
    let i = &out.info;
    let mut s = String::new();
    s.push_str(&format!("scenario    {}\n", i.scenario));
    s.push_str(&format!("robot       {}\n", i.robot));
    s.push_str(&format!("reference   {}\n", i.reference));
    s.push_str(&format!("controller  {}: {}\n", i.controller, i.law));
    s.push_str(&format!("gains       Kp = {:?}, Kd = {:?}\n", i.kp, i.kd));
    for (k, e) in i.effects.iter().enumerate() {
        let head = if k == 0 { "effects" } else { "" };
        s.push_str(&format!("{head:<12}{e}\n"));
    }
    s.push_str(&format!(
        "solver      {}, {} control; {} steps ({} rejected), {} samples, {:.3} ms\n\n",
        i.integrator,
        i.control,
        out.stats.ode.accepted,
        out.stats.ode.rejected,
        out.stats.samples,
        wall * 1e3
    ));
    let hold = format!("settling (then held >= {} s)", num(m.settling_hold_s));
    let mut t = Table::new(&["max_j |e_j| stays below", &hold, "last crossing"]);
    for h in SETTLING_THRESHOLDS {
        let key = threshold_key(h);
        t.row(vec![
            format!("{key} rad"),
            opt_time(m.settling_time_s[&key]),
            opt_time(m.last_crossing_s[&key]),
        ]);
    }
    s.push_str(&t.render());
    s.push('\n');
    let st = &m.steady;
    let mut t = Table::new(&["metric", "value"]);
    t.row(vec![
        "max |e_j| over the run (rad)".into(),
        list(&m.max_abs_error_rad),
    ]);
    t.row(vec![
        format!("steady window (s)"),
        format!("[{}, {}]", num(st.window_s[0]), num(st.window_s[1])),
    ]);
    t.row(vec![
        "steady rms |e| (rad)".into(),
        num(st.rms_error_norm_rad),
    ]);
    t.row(vec![
        "steady max |e| (rad)".into(),
        num(st.max_error_norm_rad),
    ]);
    t.row(vec![
        "steady max |e_j| (rad)".into(),
        list(&st.max_abs_error_rad),
    ]);
    t.row(vec![
        "steady max |e'| (rad/s)".into(),
        num(st.max_velocity_error_norm_rad_s),
    ]);
    t.row(vec![
        "steady max tip error (m)".into(),
        num(st.max_cartesian_error_m),
    ]);
    t.row(vec!["max |tau_j| (N m)".into(), list(&m.max_abs_torque_nm)]);
    t.row(vec!["final V".into(), num(m.final_lyapunov)]);
    s.push_str(&t.render());
    s
}

/// `armctl run`.
pub fn run(args: RunArgs) -> Result<ExitCode> {
    let sc = settings::resolve(args.scenario.as_deref(), &args.overrides)?;
    let setup = sc
        .build()
        .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
    super::output::warn_model(&setup, args.output.quiet);
    let start = Instant::now();
    let out = setup
        .run()
        .with_context(|| format!("scenario `{}` failed", sc.name))?;
    let wall = start.elapsed().as_secs_f64();
    let dir = args
        .output
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&sc.name));
    let _lock = super::output::lock_folder(&dir)?;
    // Staged: a run killed while writing leaves the previous run's files as they were.
    let stage = Staging::begin(&dir)?;
    write_outputs(&setup, &out, wall, stage.path(), !args.output.no_figures)?;
    let report = stage.final_path(&write_report(
        Kind::Run,
        &[("run", &setup, &out)],
        None,
        stage.path(),
    )?);
    let files = stage.commit()?;
    if !args.output.quiet {
        for w in super::output::run_health(&setup, &out) {
            eprintln!("warning: {w}");
        }
    }
    if args.json {
        let text = std::fs::read_to_string(dir.join("metrics.json"))?;
        print!("{text}");
    } else if !args.output.quiet {
        print!("{}", summary(&out, wall));
        println!("\nwrote {} files to {}/", files.len(), dir.display());
    }
    if !args.output.quiet && !args.json {
        announce_report(&report, args.output.open);
    } else if args.output.open {
        open_in_browser(&report);
    }
    Ok(ExitCode::SUCCESS)
}
