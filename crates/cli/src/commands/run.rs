//! `armctl run`: one scenario, written to `trajectory.csv`, `metrics.json` and figures.

use crate::args::RunArgs;
use crate::settings;
use crate::table::{list, num, opt_time, Table};
use anyhow::{Context, Result};
use armctl_report::files::{trajectory_csv, write_atomic, write_json, TipColumns};
use armctl_report::html::{
    frame_indices, run_report, CertificateView, Frames, Kind, RunView, MAX_FRAMES,
};
use armctl_report::plots::run_figures;
use armctl_scenario::{RunInfo, RunOutput, Setup};
use armctl_sim::metrics::threshold_key;
use armctl_sim::metrics::{Metrics, SETTLING_THRESHOLDS};
use armctl_sim::{SimStats, Trajectory};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Solver counters as written to `metrics.json`.
#[derive(Debug, Serialize)]
pub struct SolverInfo {
    /// Accepted integrator steps.
    pub steps: usize,
    /// Rejected steps.
    pub rejected_steps: usize,
    /// Right-hand-side evaluations.
    pub rhs_evals: usize,
    /// Recorded samples.
    pub samples: usize,
    /// Control updates (sampled control).
    pub control_updates: usize,
    /// Wall time of the simulation alone (s).
    pub wall_time_s: f64,
}

impl SolverInfo {
    /// From the run's counters and its measured time.
    pub fn new(s: &SimStats, wall: f64) -> Self {
        Self {
            steps: s.ode.accepted,
            rejected_steps: s.ode.rejected,
            rhs_evals: s.ode.rhs_evals,
            samples: s.samples,
            control_updates: s.control_updates,
            wall_time_s: wall,
        }
    }
}

/// The content of `metrics.json`.
#[derive(Debug, Serialize)]
pub struct MetricsFile<'a> {
    /// The metrics (top-level keys).
    #[serde(flatten)]
    pub metrics: &'a Metrics,
    /// What was run.
    pub run: &'a RunInfo,
    /// Solver counters.
    pub solver: SolverInfo,
}

/// Writes the files of one run into `dir`; returns the paths.
pub fn write_outputs(
    setup: &Setup,
    out: &RunOutput,
    wall: f64,
    dir: &Path,
    figures: bool,
) -> Result<Vec<PathBuf>> {
    let tip = if setup.planar2().is_some() {
        TipColumns::PlanarYz
    } else {
        TipColumns::Spatial
    };
    let mut files = Vec::new();
    let csv_path = dir.join("trajectory.csv");
    let csv = trajectory_csv(&out.trajectory, tip, &csv_path)?;
    write_atomic(&csv_path, csv.as_bytes())?;
    files.push(csv_path);
    let metrics_path = dir.join("metrics.json");
    write_json(
        &metrics_path,
        &MetricsFile {
            metrics: &out.metrics,
            run: &out.info,
            solver: SolverInfo::new(&out.stats, wall),
        },
    )?;
    files.push(metrics_path);
    if figures {
        files.extend(run_figures(
            &out.trajectory,
            dir,
            tip == TipColumns::PlanarYz,
        )?);
    }
    Ok(files)
}

/// The animation frames of a run: at most [`MAX_FRAMES`] evenly spaced samples, the arm's stick figure at each.
pub fn frames_of(setup: &Setup, traj: &Trajectory) -> Frames {
    let idx = frame_indices(traj.len(), MAX_FRAMES);
    let mut f = Frames::default();
    for &i in &idx {
        if let Some((pts, parents)) = setup.skeleton(traj.q_at(i)) {
            f.t.push(traj.t[i]);
            f.points.push(pts);
            f.parents = parents;
        }
    }
    f
}

/// Writes `report.html` (atomically) into `dir` and returns its path.
pub fn write_report(
    kind: Kind,
    runs: &[(&str, &Setup, &RunOutput)],
    cert: Option<&CertificateView>,
    dir: &Path,
) -> Result<PathBuf> {
    let frames: Vec<Frames> = runs
        .iter()
        .map(|(_, setup, out)| frames_of(setup, &out.trajectory))
        .collect();
    let views: Vec<RunView> = runs
        .iter()
        .zip(&frames)
        .map(|((label, _, out), f)| RunView {
            label,
            trajectory: &out.trajectory,
            metrics: &out.metrics,
            info: &out.info,
            frames: f,
        })
        .collect();
    let planar = runs.iter().all(|(_, s, _)| s.planar2().is_some());
    let html = run_report(kind, &views, planar, cert);
    let path = dir.join("report.html");
    write_atomic(&path, html.as_bytes())?;
    Ok(path)
}

/// Opens `path` in the user's browser when there is one (`$BROWSER`, else `xdg-open` with a display, `open` on
/// macOS, `start` on Windows); returns whether a browser was started.
pub fn open_in_browser(path: &Path) -> bool {
    use std::process::{Command, Stdio};
    let spawn = |prog: &str, args: &[&std::ffi::OsStr]| {
        Command::new(prog)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .is_ok()
    };
    let p = path.as_os_str();
    if let Ok(b) = std::env::var("BROWSER") {
        if !b.trim().is_empty() && spawn(b.trim(), &[p]) {
            return true;
        }
    }
    if cfg!(target_os = "macos") {
        return spawn("open", &[p]);
    }
    if cfg!(windows) {
        return spawn("cmd", &["/C".as_ref(), "start".as_ref(), "".as_ref(), p]);
    }
    let display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    display && spawn("xdg-open", &[p])
}

/// Tells the user where the report is, opening it first when asked.
pub fn announce_report(path: &Path, open: bool) {
    println!("report: {}", path.display());
    if open {
        if open_in_browser(path) {
            println!("opened it in your browser");
        } else {
            println!("no browser to open it in (no display); open the file above yourself");
        }
    }
}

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
    let start = Instant::now();
    let out = setup
        .run()
        .with_context(|| format!("scenario `{}` failed", sc.name))?;
    let wall = start.elapsed().as_secs_f64();
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&sc.name));
    let mut files = write_outputs(&setup, &out, wall, &dir, !args.no_figures)?;
    let report = write_report(Kind::Run, &[("run", &setup, &out)], None, &dir)?;
    files.push(report.clone());
    if args.json {
        let text = std::fs::read_to_string(dir.join("metrics.json"))?;
        print!("{text}");
    } else if !args.quiet {
        print!("{}", summary(&out, wall));
        println!("\nwrote {} files to {}/", files.len(), dir.display());
    }
    if !args.quiet && !args.json {
        announce_report(&report, args.open);
    } else if args.open {
        open_in_browser(&report);
    }
    Ok(ExitCode::SUCCESS)
}
