//! A run folder: `trajectory.csv`, `metrics.json` (with the run's health), figures and `report.html`, and the
//! advisory lock every writer of an output folder holds. The CLI (`armctl run`, `compare`, `certify`, `sweep`) and
//! the Python package write folders through these functions, so both write the same files.

use crate::files::{trajectory_csv, write_atomic, write_json, TipColumns};
use crate::html::{frame_indices, run_report, CertificateView, Frames, Kind, RunView, MAX_FRAMES};
use crate::plots::run_figures;
use crate::ReportError;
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
    /// The integrator that ran (with `auto`: the one it chose, with its tolerances).
    pub integrator: String,
    /// What `auto` chose and why (absent for the other integrators).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub auto: Option<AutoInfo>,
}

/// What `integrator = "auto"` did, as written to `metrics.json` (`armctl_sim::closed_loop::AutoChoice`).
#[derive(Debug, Serialize)]
pub struct AutoInfo {
    /// The method that integrated the end of the run: `dopri5` or `radau`.
    pub final_method: &'static str,
    /// When Dormand-Prince's stiffness test fired and Radau took over (s).
    pub radau_from_s: Option<f64>,
    /// The fast mode estimated there (1/s).
    pub fast_mode_per_s: Option<f64>,
    /// Dormand-Prince's step there, near its stability limit (s).
    pub explicit_step_s: Option<f64>,
    /// When Radau's trial steps were too short and Dormand-Prince took over again (s).
    pub dopri5_again_from_s: Option<f64>,
    /// Radau's mean trial step (s).
    pub radau_trial_step_s: Option<f64>,
    /// Radau's tolerances as a multiple of the given ones.
    pub radau_tolerance_factor: f64,
    /// What happened, in one sentence.
    pub reason: String,
}

impl SolverInfo {
    /// From the run's counters, the integrator as configured (`RunInfo::integrator`) and the measured time.
    pub fn new(s: &SimStats, configured: &str, wall: f64) -> Self {
        Self {
            steps: s.ode.accepted,
            rejected_steps: s.ode.rejected,
            rhs_evals: s.ode.rhs_evals,
            samples: s.samples,
            control_updates: s.control_updates,
            wall_time_s: wall,
            integrator: configured.to_string(),
            auto: s.auto.map(|a| AutoInfo {
                final_method: a.final_method(),
                radau_from_s: a.to_radau.map(|x| x.t),
                fast_mode_per_s: a.to_radau.map(|x| x.rho),
                explicit_step_s: a.to_radau.map(|x| x.h),
                dopri5_again_from_s: a.back.map(|b| b.0),
                radau_trial_step_s: a.back.map(|b| b.1),
                radau_tolerance_factor: armctl_sim::closed_loop::AUTO_RADAU_TOLERANCE,
                reason: a.describe(),
            }),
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
    /// What looks wrong with the run (see [`run_health`]); empty when nothing does.
    pub health: Vec<String>,
}

/// A steady error above this is not tracking (rad, max over joints).
pub const NOT_TRACKING_RAD: f64 = 0.5;
/// The steady error counts as grown when it exceeds the initial one by this factor...
pub const GROWTH_FACTOR: f64 = 2.0;
/// ... and is above this (rad), so that converged runs with tiny errors are never flagged.
pub const GROWTH_FLOOR_RAD: f64 = 0.05;

/// What looks wrong with a finished run, one sentence each: the arm does not track (steady error above
/// [`NOT_TRACKING_RAD`]), the error grew (steady above [`GROWTH_FACTOR`] x the initial error and above
/// [`GROWTH_FLOOR_RAD`]), or a joint's peak torque exceeds its `<limit effort>` while saturation is not modelled.
pub fn run_health(setup: &Setup, out: &RunOutput) -> Vec<String> {
    let m = &out.metrics;
    let mut notes = Vec::new();
    let steady = m
        .steady
        .max_abs_error_rad
        .iter()
        .copied()
        .fold(0.0, f64::max);
    let initial = if !out.trajectory.is_empty() {
        out.trajectory.max_abs_error(0)
    } else {
        0.0
    };
    let rate_hint = setup.control_rate_hz().map_or(String::new(), |r| {
        format!(
            "; for sampled control, `armctl check-model --control-rate {}` computes the stable rates",
            num(r)
        )
    });
    if steady >= NOT_TRACKING_RAD {
        notes.push(format!(
            "the arm does not track the reference: the steady error reaches {} rad (max over joints, window [{}, {}] s){rate_hint}",
            num(steady),
            num(m.steady.window_s[0]),
            num(m.steady.window_s[1]),
        ));
    } else if steady > GROWTH_FACTOR * initial && steady > GROWTH_FLOOR_RAD {
        notes.push(format!(
            "the error grew: {} rad in the steady window against {} rad at the start{rate_hint}",
            num(steady),
            num(initial)
        ));
    }
    let (limits, saturated) = setup.effort_limits();
    if !saturated {
        for (j, (peak, limit)) in m.max_abs_torque_nm.iter().zip(&limits).enumerate() {
            if let Some(l) = limit.filter(|l| *l > 0.0 && peak > l) {
                notes.push(format!(
                    "joint {}'s peak torque {} exceeds its effort limit {} (the robot file's <limit effort>); \
                     [effects] saturation models the limit",
                    j + 1,
                    num(*peak),
                    num(l)
                ));
            }
        }
    }
    notes
}

/// Writes the files of one run into `dir`; returns the paths.
pub fn write_outputs(
    setup: &Setup,
    out: &RunOutput,
    wall: f64,
    dir: &Path,
    figures: bool,
) -> Result<Vec<PathBuf>, ReportError> {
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
            solver: SolverInfo::new(&out.stats, &out.info.integrator, wall),
            health: run_health(setup, out),
        },
    )?;
    files.push(metrics_path);
    if figures {
        files.extend(run_figures(
            &out.trajectory,
            dir,
            tip == TipColumns::PlanarYz,
            Some(out.metrics.steady.window_s[0]),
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

/// The `report.html` of `runs` (each a label, its setup and its output) with an optional certificate beside them.
pub fn report_html(
    kind: Kind,
    runs: &[(&str, &Setup, &RunOutput)],
    cert: Option<&CertificateView>,
) -> String {
    let frames: Vec<Frames> = runs
        .iter()
        .map(|(_, setup, out)| frames_of(setup, &out.trajectory))
        .collect();
    let health: Vec<Vec<String>> = runs
        .iter()
        .map(|(_, setup, out)| run_health(setup, out))
        .collect();
    let views: Vec<RunView> = runs
        .iter()
        .zip(&frames)
        .zip(&health)
        .map(|(((label, _, out), f), h)| RunView {
            label,
            trajectory: &out.trajectory,
            metrics: &out.metrics,
            info: &out.info,
            frames: f,
            health: h,
        })
        .collect();
    let planar = runs.iter().all(|(_, s, _)| s.planar2().is_some());
    run_report(kind, &views, planar, cert)
}

/// Writes [`report_html`] (atomically) into `dir` as `report.html` and returns its path.
pub fn write_report(
    kind: Kind,
    runs: &[(&str, &Setup, &RunOutput)],
    cert: Option<&CertificateView>,
    dir: &Path,
) -> Result<PathBuf, ReportError> {
    let path = dir.join("report.html");
    write_atomic(&path, report_html(kind, runs, cert).as_bytes())?;
    Ok(path)
}

fn num(x: f64) -> String {
    armctl_sim::format::sig(x, 4)
}

/// Name of the advisory lock file each command holds in its output folder while it writes there.
pub const LOCK_FILE: &str = ".armctl.lock";

/// An output folder locked for one command; the lock is released when this is dropped (or the process ends, also
/// by `kill -9`: the operating system drops advisory locks with the process).
///
/// A folder this lock created that holds nothing but the lock file when the lock is dropped (the command failed
/// before writing anything) is removed again, so that a failed command leaves no empty folder behind.
#[derive(Debug)]
pub struct FolderLock {
    file: Option<std::fs::File>,
    /// The folder, when this lock created it.
    created: Option<std::path::PathBuf>,
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        drop(self.file.take());
        let Some(dir) = self.created.take() else {
            return;
        };
        let only_lock = std::fs::read_dir(&dir).is_ok_and(|entries| {
            entries
                .flatten()
                .all(|e| e.file_name() == std::ffi::OsStr::new(LOCK_FILE))
        });
        if only_lock {
            let _ = std::fs::remove_file(dir.join(LOCK_FILE));
            let _ = std::fs::remove_dir(&dir);
        }
    }
}

/// Creates `dir` if needed and takes its advisory lock, so that two armctl commands never write into one folder at
/// once (two sweeps, a sweep and its concurrent `--resume`, a run and a merge). Refuses a `dir` that is a symbolic
/// link, whose writes would land outside the folder the user named.
///
/// # Errors
/// When `dir` is a symbolic link, cannot be created, or another armctl holds its lock.
pub fn lock_folder(dir: &Path) -> Result<FolderLock, ReportError> {
    let symlink =
        |path: &Path| std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink());
    if symlink(dir) {
        return Err(ReportError::Refused {
            path: dir.to_path_buf(),
            message: "is a symbolic link: armctl writes only into real folders (give the link's target as the output \
                      folder)"
                .into(),
        });
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    if let Some(what) = std::fs::metadata(dir)
        .ok()
        .filter(|m| !m.is_dir())
        .map(|m| {
            if m.is_file() {
                "is a file"
            } else {
                "exists and is not a folder"
            }
        })
    {
        return Err(ReportError::Refused {
            path: dir.to_path_buf(),
            message: format!(
                "{what}: the output must be a folder (give a new or an existing folder's path)"
            ),
        });
    }
    let created = (!dir.exists()).then(|| dir.to_path_buf());
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let path = dir.join(LOCK_FILE);
    if symlink(&path) {
        return Err(ReportError::Refused {
            path,
            message: "is a symbolic link: refusing to follow it".into(),
        });
    }
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(io(&path))?;
    match file.try_lock() {
        Ok(()) => Ok(FolderLock {
            file: Some(file),
            created,
        }),
        Err(std::fs::TryLockError::WouldBlock) => Err(ReportError::Refused {
            path: dir.to_path_buf(),
            message: format!(
                "is in use by another armctl command (it holds `{LOCK_FILE}` there); wait for it to finish or \
                 choose another output folder"
            ),
        }),
        Err(std::fs::TryLockError::Error(e)) => Err(io(&path)(e)),
    }
}

/// The folder a staged write fills before [`Staging::commit`] moves its files into the output folder.
pub const STAGING_DIR: &str = ".armctl-staging";
/// Written into the staging folder once every file is there: its presence means "move these in" (roll forward).
const COMPLETE_MARK: &str = ".complete";
/// The list of the files the last committed run wrote (one name per line), so that the next commit removes the
/// ones it does not write again (figures of a run that now has none, say).
pub const FILES_LIST: &str = ".armctl-files";

/// A staged write of a run's files into an output folder: every file (and folder: `compare`'s one per controller)
/// goes to `dir/.armctl-staging/` first, and [`Staging::commit`] moves them in by rename once all are written. A process killed while writing leaves the
/// previous run untouched (the half-filled staging folder is removed by the next command on the folder); one
/// killed while committing is finished by the next command ([`recover`]), so the folder holds one complete run.
/// Hold the folder's lock ([`lock_folder`]) for the whole write.
#[derive(Debug)]
pub struct Staging {
    dir: PathBuf,
    stage: PathBuf,
}

fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The regular files and folders directly in the staging folder (names), sorted; anything else there (a symbolic
/// link) is refused: a staging folder holds only what armctl wrote into it.
fn staged_files(stage: &Path) -> Result<Vec<String>, ReportError> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(stage).map_err(io_at(stage))? {
        let entry = entry.map_err(io_at(stage))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == COMPLETE_MARK {
            continue;
        }
        let kind = entry.file_type().map_err(io_at(stage))?;
        if !(kind.is_file() || kind.is_dir()) {
            return Err(ReportError::Inconsistent {
                path: entry.path(),
                message: "is not a regular file or folder; armctl stages only what it writes"
                    .into(),
            });
        }
        names.push(name);
    }
    names.sort();
    Ok(names)
}

/// Finishes or undoes a staged write that a killed process left in `dir`: with the completion mark, the staged
/// files are moved in (and the previous run's other files removed); without it, the staging folder is removed and
/// the previous run stays as it was. Called by [`Staging::begin`]; harmless when there is nothing to do.
///
/// # Errors
/// I/O errors naming the file.
pub fn recover(dir: &Path) -> Result<(), ReportError> {
    let stage = dir.join(STAGING_DIR);
    match std::fs::symlink_metadata(&stage) {
        Err(_) => return Ok(()),
        Ok(m) if !m.is_dir() => {
            return Err(ReportError::Refused {
                path: stage,
                message: "is not a folder; remove it (armctl stages run outputs there)".into(),
            })
        }
        Ok(_) => {}
    }
    if stage.join(COMPLETE_MARK).exists() {
        move_in(dir, &stage)
    } else {
        std::fs::remove_dir_all(&stage).map_err(io_at(&stage))
    }
}

/// Moves every staged file into `dir`, removes the previous run's files that were not written again, records the
/// new list and removes the staging folder. Idempotent: a second call after a crash in the middle completes it.
fn move_in(dir: &Path, stage: &Path) -> Result<(), ReportError> {
    let mark = stage.join(COMPLETE_MARK);
    let new: Vec<String> = std::fs::read_to_string(&mark)
        .map_err(io_at(&mark))?
        .lines()
        .map(str::to_string)
        .collect();
    // The mark lists plain names that armctl wrote; anything else (a path, `..`) was not written by armctl and is
    // never followed out of the folder.
    if let Some(bad) = new.iter().find(|n| !plain_name(n)) {
        return Err(ReportError::Inconsistent {
            path: mark,
            message: format!(
                "lists `{bad}`, which is not a plain file name; remove the staging folder"
            ),
        });
    }
    for name in &new {
        let from = stage.join(name);
        if from.exists() {
            let to = dir.join(name);
            // A staged folder (one per controller of `compare`) replaces the previous one of that name; a folder
            // cannot be renamed over a non-empty one, so the old is removed first (a kill between the two leaves
            // the completion mark, and the next command moves the staged folder in).
            if from.is_dir() && std::fs::symlink_metadata(&to).is_ok_and(|m| m.is_dir()) {
                std::fs::remove_dir_all(&to).map_err(io_at(&to))?;
            }
            std::fs::rename(&from, &to).map_err(io_at(&from))?;
        }
    }
    let list = dir.join(FILES_LIST);
    if let Ok(old) = std::fs::read_to_string(&list) {
        for name in old.lines().filter(|n| !new.iter().any(|m| m == n)) {
            // Only plain names that armctl listed itself, never a path.
            let ok = plain_name(name);
            let p = dir.join(name);
            match std::fs::symlink_metadata(&p) {
                Ok(m) if ok && m.is_file() => std::fs::remove_file(&p).map_err(io_at(&p))?,
                Ok(m) if ok && m.is_dir() => std::fs::remove_dir_all(&p).map_err(io_at(&p))?,
                _ => {}
            }
        }
    }
    write_atomic(&list, (new.join("\n") + "\n").as_bytes())?;
    std::fs::remove_dir_all(stage).map_err(io_at(stage))
}

/// A file name without any path in it (not empty, no separator, not `.` or `..`, not armctl's own bookkeeping).
fn plain_name(name: &str) -> bool {
    !name.is_empty()
        && !name.contains(['/', '\\'])
        && name != ".."
        && name != "."
        && !name.starts_with(".armctl")
}

impl Staging {
    /// Starts a staged write into `dir` (created if needed): recovers what a killed process left, then creates an
    /// empty staging folder.
    ///
    /// # Errors
    /// I/O errors naming the file.
    pub fn begin(dir: &Path) -> Result<Self, ReportError> {
        std::fs::create_dir_all(dir).map_err(io_at(dir))?;
        recover(dir)?;
        let stage = dir.join(STAGING_DIR);
        std::fs::create_dir(&stage).map_err(io_at(&stage))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            stage,
        })
    }

    /// Where to write the files (pass it as the folder to the writers).
    pub fn path(&self) -> &Path {
        &self.stage
    }

    /// `path` (a file written into [`Staging::path`]) as it will be named in the output folder.
    pub fn final_path(&self, path: &Path) -> PathBuf {
        match path.strip_prefix(&self.stage) {
            Ok(rel) => self.dir.join(rel),
            Err(_) => path.to_path_buf(),
        }
    }

    /// Moves the staged files into the output folder (see [`Staging`]) and returns their final paths.
    ///
    /// # Errors
    /// I/O errors naming the file; [`ReportError::Inconsistent`] when something other than files was staged.
    pub fn commit(self) -> Result<Vec<PathBuf>, ReportError> {
        let names = staged_files(&self.stage)?;
        write_atomic(
            &self.stage.join(COMPLETE_MARK),
            (names.join("\n") + "\n").as_bytes(),
        )?;
        move_in(&self.dir, &self.stage)?;
        Ok(names.iter().map(|n| self.dir.join(n)).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("armctl-stage-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_interrupted_commit_is_finished_and_a_half_written_stage_removed() {
        let dir = temp("recover");
        // The previous run: a.csv and old.png, listed.
        std::fs::write(dir.join("a.csv"), "old").unwrap();
        std::fs::write(dir.join("old.png"), "old").unwrap();
        std::fs::write(dir.join(FILES_LIST), "a.csv\nold.png\n").unwrap();
        // A commit killed after moving b.csv: the mark lists a.csv and b.csv, a.csv is still staged.
        let stage = dir.join(STAGING_DIR);
        std::fs::create_dir_all(&stage).unwrap();
        std::fs::write(stage.join("a.csv"), "new").unwrap();
        std::fs::write(dir.join("b.csv"), "new").unwrap();
        std::fs::write(stage.join(COMPLETE_MARK), "a.csv\nb.csv\n").unwrap();
        recover(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "new");
        assert_eq!(std::fs::read_to_string(dir.join("b.csv")).unwrap(), "new");
        assert!(
            !dir.join("old.png").exists(),
            "the previous run's other file goes"
        );
        assert!(!stage.exists());
        // A stage without the mark (killed while writing) is removed and the run stays as it was.
        std::fs::create_dir_all(&stage).unwrap();
        std::fs::write(stage.join("a.csv"), "half").unwrap();
        recover(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "new");
        assert!(!stage.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_forged_mark_never_moves_files_out_of_the_folder() {
        let dir = temp("forged");
        let stage = dir.join(STAGING_DIR);
        std::fs::create_dir_all(&stage).unwrap();
        std::fs::write(stage.join(COMPLETE_MARK), "../escaped\n").unwrap();
        let e = recover(&dir).unwrap_err().to_string();
        assert!(e.contains("not a plain file name"), "{e}");
        std::fs::write(dir.join(FILES_LIST), "../victim\n").unwrap();
        std::fs::write(stage.join(COMPLETE_MARK), "x.csv\n").unwrap();
        std::fs::write(stage.join("x.csv"), "x").unwrap();
        let victim = dir.parent().unwrap().join("victim");
        std::fs::write(&victim, "keep").unwrap();
        recover(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
        let _ = std::fs::remove_file(victim);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
