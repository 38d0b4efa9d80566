//! What every command that writes a run folder shares: `metrics.json`, the trajectory and figures of a run,
//! `report.html`, and telling the user where it is (or opening it).

use anyhow::Result;
use armctl_report::files::{trajectory_csv, write_atomic, write_json, TipColumns};
use armctl_report::html::{
    frame_indices, run_report, CertificateView, Frames, Kind, RunView, MAX_FRAMES,
};
use armctl_report::plots::run_figures;
use armctl_scenario::{RunInfo, RunOutput, Setup};
use armctl_sim::metrics::Metrics;
use armctl_sim::{SimStats, Trajectory};
use serde::Serialize;
use std::path::{Path, PathBuf};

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

/// Prints the robot file's import warnings to stderr (once per command), unless `quiet`.
pub(crate) fn warn_model(setup: &armctl_scenario::Setup, quiet: bool) {
    if quiet {
        return;
    }
    for w in setup.model_warnings() {
        eprintln!("warning: robot file: {w}");
    }
}
