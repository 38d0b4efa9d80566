//! `armctl run`: one scenario, written to `trajectory.csv`, `metrics.json` and figures.

use crate::args::RunArgs;
use crate::commands::output::{announce_report, open_in_browser, write_outputs, write_report};
use crate::settings;
use crate::table::{list, num, opt_time, paragraph, Table};
use anyhow::{Context, Result};
use armctl_report::html::Kind;
use armctl_report::run_folder::Staging;
use armctl_scenario::RunOutput;
use armctl_sim::metrics::{threshold_key, SETTLING_THRESHOLDS};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// A gain matrix for the terminal: `diag(a, b, ...)` when it is diagonal, else one bracketed row per line (each
/// entry to 4 significant digits, columns aligned), so that a 7 x 7 matrix does not become one wrapped line.
fn gain_lines(rows: &[Vec<f64>]) -> Vec<String> {
    let n = rows.len();
    let diagonal = (0..n).all(|r| (0..rows[r].len()).all(|c| r == c || rows[r][c] == 0.0));
    let text = |x: f64| armctl_sim::format::sig_trimmed(x, 4);
    if diagonal {
        let d: Vec<String> = (0..n)
            .map(|k| text(rows[k].get(k).copied().unwrap_or(0.0)))
            .collect();
        return vec![format!("diag({})", d.join(", "))];
    }
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| r.iter().map(|&x| text(x)).collect())
        .collect();
    let width = cells.iter().flatten().map(String::len).max().unwrap_or(1);
    cells
        .iter()
        .map(|r| {
            let r: Vec<String> = r.iter().map(|c| format!("{c:>width$}")).collect();
            format!("[{}]", r.join(" "))
        })
        .collect()
}

/// The `gains` lines of the run summary.
fn gains_text(kp: &[Vec<f64>], kd: &[Vec<f64>]) -> String {
    let mut s = String::new();
    for (k, (name, m)) in [("Kp", kp), ("Kd", kd)].into_iter().enumerate() {
        for (r, line) in gain_lines(m).iter().enumerate() {
            let head = if k == 0 && r == 0 { "gains" } else { "" };
            let label = if r == 0 {
                format!("{name} = ")
            } else {
                " ".repeat(name.len() + 3)
            };
            s.push_str(&format!("{head:<12}{label}{line}\n"));
        }
    }
    s
}

/// The terminal summary of one run.
pub fn summary(out: &RunOutput, wall: f64) -> String {
    let m = &out.metrics;
    let i = &out.info;
    let mut s = String::new();
    let pad = " ".repeat(12);
    let field = |s: &mut String, name: &str, text: &str| {
        s.push_str(&paragraph(&format!("{name:<12}"), &pad, text));
    };
    field(&mut s, "scenario", &i.scenario);
    field(&mut s, "robot", &i.robot);
    field(&mut s, "reference", &i.reference);
    field(
        &mut s,
        "controller",
        &format!("{}: {}", i.controller, i.law),
    );
    s.push_str(&gains_text(&i.kp, &i.kd));
    for (k, e) in i.effects.iter().enumerate() {
        field(&mut s, if k == 0 { "effects" } else { "" }, e);
    }
    field(
        &mut s,
        "solver",
        &format!(
            "{}, {} control; {} steps ({} rejected), {} samples, {:.3} ms",
            i.integrator,
            i.control,
            out.stats.ode.accepted,
            out.stats.ode.rejected,
            out.stats.samples,
            wall * 1e3
        ),
    );
    if let Some(a) = &out.stats.auto {
        field(&mut s, "", &a.describe());
    }
    s.push('\n');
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
    // Revolute coordinates in rad (torques in N m); a prismatic one in m (forces in N): the unit goes with each
    // value when the arm has both.
    let units = &i.joint_units;
    let mixed = units.iter().any(|u| *u != "rad");
    let (eu, tu) = if mixed {
        ("", "")
    } else {
        (" (rad)", " (N m)")
    };
    let per_joint = |xs: &[f64], force: bool| {
        if !mixed {
            return list(xs);
        }
        xs.iter()
            .zip(units)
            .map(|(x, u)| {
                let unit = match (force, *u) {
                    (false, u) => u,
                    (true, "m") => "N",
                    (true, _) => "N m",
                };
                format!("{} {unit}", num(*x))
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut t = Table::new(&["metric", "value"]);
    t.row(vec![
        format!("max |e_j| over the run{eu}"),
        per_joint(&m.max_abs_error_rad, false),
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
        format!("steady max |e_j|{eu}"),
        per_joint(&st.max_abs_error_rad, false),
    ]);
    t.row(vec![
        "steady max |e'| (rad/s)".into(),
        num(st.max_velocity_error_norm_rad_s),
    ]);
    t.row(vec![
        "steady max tip error (m)".into(),
        num(st.max_cartesian_error_m),
    ]);
    t.row(vec![
        format!("max |tau_j|{tu}"),
        per_joint(&m.max_abs_torque_nm, true),
    ]);
    t.row(vec!["final V".into(), num(m.final_lyapunov)]);
    s.push_str(&t.render());
    s
}

/// `armctl run`.
pub fn run(args: RunArgs) -> Result<ExitCode> {
    let sc = settings::resolve(args.scenario.as_deref(), &args.overrides)?;
    let mut setup = sc
        .build()
        .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
    // A lone run: it records on a second core where one is free (the same numbers to the bit).
    setup.set_parallel_recording(true);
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
        print!("{}", crate::table::fit_lines(&summary(&out, wall)));
        println!("\nwrote {} files to {}/", files.len(), dir.display());
    }
    if !args.output.quiet && !args.json {
        announce_report(&report, args.output.open);
    } else if args.output.open {
        open_in_browser(&report);
    }
    Ok(ExitCode::SUCCESS)
}
