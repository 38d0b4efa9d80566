//! Runs a sweep into its folder: the missing runs of a shard on a thread pool, each row appended to this
//! invocation's journal by one writer, then `results.csv`, the figures, the report, Parquet (feature `parquet`)
//! and, last, `sweep.json` marked complete. The CLI (`armctl sweep`) and the Python package (`armctl.sweep`) both
//! call [`execute`]; the caller holds the folder's lock ([`crate::run_folder::lock_folder`]).

use crate::files::write_json;
use crate::sweep::{assemble, done_runs, is_done, journals, remove_journals, Duplicates, Journal};
use crate::sweep_folder::{
    manifest_runs, notable_runs, sweep_data, sweep_figures, write_sweep_report, Manifest, Summary,
};
use crate::ReportError;
use armctl_scenario::sweep::{Point, RunRecord, Shard, Status, Sweep};
use armctl_scenario::BuildCache;
use armctl_sim::Trajectory;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run a sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepOptions {
    /// Worker threads (at least 1).
    pub threads: usize,
    /// The part of the sweep to run ([`Shard::ALL`] for all of it).
    pub shard: Shard,
    /// Continue a folder that already holds this sweep (runs already done are skipped).
    pub resume: bool,
    /// Draw the sweep's figures (heatmaps, ECDFs).
    pub figures: bool,
}

/// What a finished [`execute`] did.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// The manifest as written (state `complete`, with its summary).
    pub manifest: Manifest,
    /// Every file written, `results.csv` first and `sweep.json` last.
    pub files: Vec<PathBuf>,
    /// `report.html`, when the whole sweep (not a shard) was run.
    pub report: Option<PathBuf>,
    /// Runs of the shard that were already done before this invocation.
    pub already: u64,
}

impl SweepOutcome {
    /// The summary of the manifest.
    pub fn summary(&self) -> &Summary {
        self.manifest
            .summary
            .as_ref()
            .expect("execute writes the summary")
    }
}

fn refused(dir: &Path, message: String) -> ReportError {
    ReportError::Refused {
        path: dir.to_path_buf(),
        message,
    }
}

/// One run, with a panic turned into an error row (one bad run never stops the sweep).
pub fn run_guarded(
    sweep: &Sweep,
    id: u64,
    traj: &mut Trajectory,
    cache: &mut BuildCache,
) -> RunRecord {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| sweep.run(id, traj, cache))) {
        Ok(r) => r,
        Err(payload) => {
            *traj = Trajectory::default();
            *cache = BuildCache::new();
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            RunRecord {
                point: sweep.point(id).unwrap_or(Point {
                    id,
                    values: Vec::new(),
                    seed: 0,
                }),
                status: Status::Error,
                reason: format!("internal error (panic): {msg}").replace(['\n', '\r'], " "),
                metrics: None,
                steps: 0,
            }
        }
    }
}

/// Writes `results.parquet` beside `results`, typed by `table`; returns its path.
///
/// # Errors
/// [`ReportError`] naming the file.
#[cfg(feature = "parquet")]
pub fn parquet(
    results: &Path,
    table: &armctl_scenario::sweep::SweepTable,
) -> Result<Vec<PathBuf>, ReportError> {
    let out = results.with_extension("parquet");
    crate::parquet::csv_to_parquet(results, table, &out)?;
    Ok(vec![out])
}

/// Without the `parquet` feature there is no Parquet output: returns no path.
///
/// # Errors
/// Never.
#[cfg(not(feature = "parquet"))]
pub fn parquet(
    _results: &Path,
    _table: &armctl_scenario::sweep::SweepTable,
) -> Result<Vec<PathBuf>, ReportError> {
    Ok(Vec::new())
}

/// Runs the shard's missing runs of `sweep` (read from `file`) into `dir` and writes the finished folder;
/// `progress(done, todo)` is called from the calling thread after each row is journalled.
///
/// # Errors
/// [`ReportError::Refused`] when `dir` holds another sweep, another shard, this sweep without `resume`, or chunks
/// without a manifest; I/O errors naming the file; [`ReportError::Inconsistent`] for journals that do not fit.
pub fn execute(
    sweep: &Sweep,
    file: &Path,
    dir: &Path,
    opts: &SweepOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SweepOutcome, ReportError> {
    let SweepOptions {
        threads,
        shard,
        resume,
        figures,
    } = *opts;
    if threads == 0 {
        return Err(refused(dir, "needs at least 1 worker thread".into()));
    }
    let total = sweep.total();
    let table = sweep.table();
    // The folder: new, or the same sweep and shard when resuming.
    let mut manifest = Manifest::of(sweep, file, shard);
    let existing = journals(dir)?;
    let results = dir.join("results.csv");
    let previous = Manifest::read(dir)?;
    // The runs already done: the journals, and the results table of this sweep when it is resumed (a finished
    // sweep keeps its runs there only; see `remove_journals`).
    let mut sources = existing.clone();
    if previous.is_some() && results.exists() {
        sources.push(results.clone());
    }
    check_folder(dir, previous.as_ref(), &manifest, resume, &existing)?;
    write_json(&dir.join("sweep.json"), &manifest)?;
    let done = done_runs(&sources, &table, total)?;
    let todo: Vec<u64> = shard.ids(total).filter(|id| !is_done(&done, *id)).collect();
    let already = shard.len(total) - todo.len() as u64;
    let start = Instant::now();
    let written = run_todo(sweep, &table, &todo, dir, threads, shard, progress)?;
    let wall = start.elapsed().as_secs_f64();

    let resumed_results = sources.contains(&results);
    let mut sources = journals(dir)?;
    if resumed_results {
        sources.push(results.clone());
    }
    let counts = assemble(
        &sources,
        &table,
        total,
        |id| shard.contains(id),
        Duplicates::IdenticalAreOne,
        &results,
    )?;
    let mut files = vec![results.clone()];
    let rerun_base = format!("armctl sweep {}", file.display());
    let (worst_rows, failed_rows) = notable_runs(&manifest, &results)?;
    let (worst, first_failed) = manifest_runs(&worst_rows, &failed_rows, &rerun_base, dir);
    manifest.state = "complete".into();
    manifest.summary = Some(Summary {
        runs: counts.rows,
        ok: counts.ok,
        diverged: counts.diverged,
        error: counts.error,
        runs_this_invocation: written,
        wall_s: wall,
        runs_per_s: if wall > 0.0 {
            written as f64 / wall
        } else {
            0.0
        },
        threads,
        worst,
        first_failed,
    });
    let mut report = None;
    if shard == Shard::ALL {
        let data = sweep_data(&manifest, &results, (worst_rows, failed_rows))?;
        if figures {
            files.extend(sweep_figures(&data, dir)?);
        }
        let p = write_sweep_report(&manifest, &data, &rerun_base, dir)?;
        files.push(p.clone());
        report = Some(p);
    }
    files.extend(parquet(&results, &table)?);
    // `assemble` checked that results.csv holds every run of the shard: the journals are no longer needed (a kill
    // between here and the manifest leaves some of them, which a resume reads as duplicates of results.csv).
    if counts.rows == shard.len(total) {
        remove_journals(dir)?;
    }
    // Last: `sweep.json` says `complete` only once every other file of the folder is written, so a folder whose
    // manifest says complete is complete (a crash before this leaves it `running`, and resuming finishes it).
    write_json(&dir.join("sweep.json"), &manifest)?;
    files.push(dir.join("sweep.json"));
    Ok(SweepOutcome {
        manifest,
        files,
        report,
        already,
    })
}

/// Refuses a folder that holds another sweep or shard, this sweep without `resume`, or chunks without a manifest
/// (`previous`: the folder's manifest, `existing`: its journals).
fn check_folder(
    dir: &Path,
    previous: Option<&Manifest>,
    manifest: &Manifest,
    resume: bool,
    existing: &[PathBuf],
) -> Result<(), ReportError> {
    match previous {
        Some(old) if old.fingerprint != manifest.fingerprint => {
            return Err(refused(
                dir,
                format!(
                    "holds another sweep (`{}`, fingerprint {}); choose another output folder",
                    old.name, old.fingerprint
                ),
            ))
        }
        Some(old) if old.shard != manifest.shard => {
            return Err(refused(
                dir,
                format!(
                    "holds shard {} of this sweep, not {}; choose another output folder",
                    old.shard, manifest.shard
                ),
            ))
        }
        Some(_) if !resume => {
            return Err(refused(
                dir,
                "already holds this sweep; resume it (`--resume`, or `resume=True` from Python: runs already done \
                 are skipped) or choose another output folder"
                    .into(),
            ))
        }
        None if !existing.is_empty() => {
            return Err(refused(
                dir,
                "holds sweep chunks but no sweep.json; choose another output folder".into(),
            ))
        }
        _ => {}
    }
    Ok(())
}

/// Runs `todo` on `threads` workers (each with its own trajectory buffer and build cache) and journals every row
/// from the calling thread, calling `progress(done, todo)` after each; returns the rows written.
fn run_todo(
    sweep: &Sweep,
    table: &armctl_scenario::sweep::SweepTable,
    todo: &[u64],
    dir: &Path,
    threads: usize,
    shard: Shard,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<u64, ReportError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| refused(dir, format!("cannot start the worker threads: {e}")))?;
    // A journal only when there is something to run (a finished sweep resumed adds no empty chunk).
    let mut journal = if todo.is_empty() {
        None
    } else {
        Some(Journal::create(
            dir,
            shard.index,
            shard.count,
            &table.header(),
        )?)
    };
    let (tx, rx) = std::sync::mpsc::sync_channel::<String>(4096);
    let goal = todo.len() as u64;
    std::thread::scope(|scope| {
        scope.spawn(move || {
            pool.install(|| {
                todo.par_iter().for_each_init(
                    || (tx.clone(), Trajectory::default(), BuildCache::new()),
                    |(tx, traj, cache), &id| {
                        let rec = run_guarded(sweep, id, traj, cache);
                        // The receiver only goes away on a write error, which ends the sweep anyway.
                        let _ = tx.send(table.row(&rec));
                    },
                );
            });
            drop(tx);
        });
        let mut n = 0u64;
        if let Some(journal) = journal.as_mut() {
            for line in rx {
                journal.append(&line)?;
                n += 1;
                progress(n, goal);
            }
            journal.sync()?;
        }
        Ok(n)
    })
}
