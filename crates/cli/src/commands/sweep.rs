//! `armctl sweep`: many runs of one base scenario in parallel, crash-safe and resumable, shardable and mergeable.

use crate::args::{BenchSweepArgs, SweepArgs, SweepCommand, SweepMergeArgs};
use crate::commands::bench::cpu_name;
use crate::commands::run::{summary, write_outputs};
use anyhow::{bail, Context, Result};
use armctl_report::files::write_json;
use armctl_report::html::{sweep_report, SweepEcdf, SweepHeatmap, SweepRunRow, SweepView};
use armctl_report::plots::{save_chart, Chart, TIME_CHART};
use armctl_report::sweep::{
    assemble, done_runs, each_result, is_done, journals, Duplicates, Journal,
};
use armctl_report::sweep_plots::{save_ecdf, save_heatmap, Heatmap};
use armctl_scenario::sweep::{value_text, RunRecord, Shard, Status, Sweep};
use armctl_scenario::BuildCache;
use armctl_sim::Trajectory;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// A grid axis as recorded in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestAxis {
    /// The scenario key.
    pub key: String,
    /// Its values as written in the table.
    pub values: Vec<String>,
}

/// The worst run of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Worst {
    /// Its id.
    pub run_id: u64,
    /// The metric it is worst in.
    pub metric: String,
    /// The value.
    pub value: f64,
    /// The command that re-runs it alone.
    pub rerun: String,
}

/// Summary counts of a finished sweep folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Rows in results.csv.
    pub runs: u64,
    /// Status ok.
    pub ok: u64,
    /// Status diverged.
    pub diverged: u64,
    /// Status error.
    pub error: u64,
    /// Runs done by the last invocation.
    pub runs_this_invocation: u64,
    /// Its wall time (s).
    pub wall_s: f64,
    /// Its throughput (runs/s).
    pub runs_per_s: f64,
    /// Worker threads.
    pub threads: usize,
    /// The worst ok run by steady max |e|.
    pub worst: Option<Worst>,
    /// Ids of the first failed runs (diverged or error).
    pub first_failed: Vec<u64>,
}

/// `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Version of armctl that wrote it.
    pub armctl: String,
    /// Sweep name.
    pub name: String,
    /// Description.
    pub description: String,
    /// The sweep file.
    pub sweep_file: String,
    /// Hash of everything that determines the runs.
    pub fingerprint: String,
    /// Runs in the whole sweep.
    pub total_runs: u64,
    /// `K/N`.
    pub shard: String,
    /// Runs in this shard.
    pub shard_runs: u64,
    /// Sweep seed.
    pub seed: u64,
    /// Random draws per grid point.
    pub samples: u64,
    /// Grid axes.
    pub grid: Vec<ManifestAxis>,
    /// Random axis keys.
    pub random: Vec<String>,
    /// Columns of results.csv.
    pub columns: Vec<String>,
    /// `running` or `complete`.
    pub state: String,
    /// Shard folders this one was merged from.
    #[serde(default)]
    pub merged_from: Vec<String>,
    /// Counts and the worst run (when complete).
    pub summary: Option<Summary>,
}

impl Manifest {
    fn of(sweep: &Sweep, file: &Path, shard: Shard) -> Self {
        Manifest {
            armctl: env!("CARGO_PKG_VERSION").into(),
            name: sweep.name.clone(),
            description: sweep.description.clone(),
            sweep_file: file.display().to_string(),
            fingerprint: sweep.fingerprint(),
            total_runs: sweep.total(),
            shard: shard.to_string(),
            shard_runs: shard.len(sweep.total()),
            seed: sweep.seed,
            samples: sweep.samples,
            grid: sweep
                .grid
                .iter()
                .map(|g| ManifestAxis {
                    key: g.key.as_str().into(),
                    values: g.values.iter().map(value_text).collect(),
                })
                .collect(),
            random: sweep.random.iter().map(|r| r.key.as_str().into()).collect(),
            columns: sweep.columns(),
            state: "running".into(),
            merged_from: Vec::new(),
            summary: None,
        }
    }

    fn read(dir: &Path) -> Result<Option<Self>> {
        let p = dir.join("sweep.json");
        if !p.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("cannot read `{}`", p.display()))?;
        Ok(Some(serde_json::from_str(&text).with_context(|| {
            format!("`{}` is not a sweep manifest", p.display())
        })?))
    }

    /// Grid indices and sample of `id` (as [`Sweep::grid_indices`]).
    fn indices(&self, id: u64) -> (Vec<usize>, u64) {
        let sizes: Vec<usize> = self.grid.iter().map(|g| g.values.len()).collect();
        armctl_scenario::sweep::split_id(id, self.samples, &sizes)
    }
}

/// `armctl sweep`.
pub fn sweep(args: SweepArgs) -> Result<ExitCode> {
    if let Some(SweepCommand::Merge(m)) = args.command {
        return merge(m);
    }
    let file = args
        .file
        .clone()
        .expect("clap requires FILE without a subcommand");
    let sweep = Sweep::from_file(&file)?;
    let shard = match &args.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::ALL,
    };
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join("sweeps").join(&sweep.name));
    if let Some(id) = args.only {
        return only(&sweep, &file, id, &dir, &args);
    }
    let threads = threads_or_all(args.threads);
    if threads == 0 {
        bail!("`--threads` must be at least 1");
    }
    let total = sweep.total();
    let columns = sweep.columns();
    let header = columns.join(",");
    // The folder: new, or the same sweep and shard when resuming.
    let mut manifest = Manifest::of(&sweep, &file, shard);
    let existing = journals(&dir)?;
    match Manifest::read(&dir)? {
        Some(old) if old.fingerprint != manifest.fingerprint => bail!(
            "`{}` holds another sweep (`{}`, fingerprint {}); choose another --out",
            dir.display(),
            old.name,
            old.fingerprint
        ),
        Some(old) if old.shard != manifest.shard => bail!(
            "`{}` holds shard {} of this sweep, not {}; choose another --out",
            dir.display(),
            old.shard,
            manifest.shard
        ),
        Some(_) if !args.resume => bail!(
            "`{}` already holds this sweep; pass --resume to continue it (runs already done are skipped), or \
             choose another --out",
            dir.display()
        ),
        None if !existing.is_empty() => bail!(
            "`{}` holds sweep chunks but no sweep.json; choose another --out",
            dir.display()
        ),
        _ => {}
    }
    write_json(&dir.join("sweep.json"), &manifest)?;
    let done = done_runs(&dir, &header, total)?;
    let todo: Vec<u64> = shard.ids(total).filter(|id| !is_done(&done, *id)).collect();
    let already = shard.len(total) - todo.len() as u64;

    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {pos}/{len} runs [{bar:32}] {per_sec} elapsed {elapsed} eta {eta}",
        )
        .expect("the template is valid")
        .progress_chars("=> "),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the worker threads")?;
    let start = Instant::now();
    // A journal only when there is something to run (a finished sweep resumed adds no empty chunk).
    let mut journal = if todo.is_empty() {
        None
    } else {
        Some(Journal::create(&dir, shard.index, shard.count, &header)?)
    };
    let (tx, rx) = std::sync::mpsc::sync_channel::<String>(4096);
    let params = sweep.param_names().len();
    let dof = sweep.dof;
    let written: Result<u64> = std::thread::scope(|scope| {
        let sweep = &sweep;
        let todo = &todo;
        scope.spawn(move || {
            pool.install(|| {
                todo.par_iter().for_each_init(
                    || (tx.clone(), Trajectory::default(), BuildCache::new()),
                    |(tx, traj, cache), &id| {
                        let rec = run_guarded(sweep, id, traj, cache);
                        // The receiver only goes away on a write error, which ends the sweep anyway.
                        let _ = tx.send(rec.csv_line(dof, params));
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
                bar.inc(1);
            }
            journal.sync()?;
        }
        Ok(n)
    });
    let written = written?;
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();

    let results = dir.join("results.csv");
    let sources = journals(&dir)?;
    let counts = assemble(
        &sources,
        &header,
        total,
        |id| shard.contains(id),
        Duplicates::IdenticalAreOne,
        &results,
    )?;
    let mut files = vec![results.clone()];
    let rerun_base = format!("armctl sweep {}", file.display());
    let (worst_rows, failed_rows) = notable_runs(&manifest, &results)?;
    let (worst, first_failed) = manifest_runs(&worst_rows, &failed_rows, &rerun_base, &dir);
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
        worst: worst.clone(),
        first_failed: first_failed.clone(),
    });
    write_json(&dir.join("sweep.json"), &manifest)?;
    files.push(dir.join("sweep.json"));
    let mut report = None;
    if shard == Shard::ALL {
        let data = sweep_data(&manifest, &results, (worst_rows, failed_rows))?;
        if !args.no_figures {
            files.extend(sweep_figures(&data, &dir)?);
        }
        let p = write_sweep_report(&manifest, &data, &rerun_base, &dir)?;
        files.push(p.clone());
        report = Some(p);
    }
    files.extend(parquet(&results)?);
    if !args.quiet {
        println!(
            "sweep       {} ({} runs{}; fingerprint {})",
            sweep.name,
            total,
            if shard == Shard::ALL {
                String::new()
            } else {
                format!(", shard {shard}: {} runs", shard.len(total))
            },
            sweep.fingerprint()
        );
        if already > 0 {
            println!("resumed     {already} runs were already done; ran {written}");
        }
        println!(
            "ran         {written} runs in {wall:.2} s on {threads} threads: {:.0} runs/s",
            if wall > 0.0 {
                written as f64 / wall
            } else {
                0.0
            }
        );
        println!(
            "status      {} ok, {} diverged, {} error",
            counts.ok, counts.diverged, counts.error
        );
        if let Some(w) = &worst {
            println!(
                "worst run   {} (steady max |e| = {:.4e} rad); re-run it alone: {}",
                w.run_id, w.value, w.rerun
            );
        }
        if !first_failed.is_empty() {
            let ids: Vec<String> = first_failed.iter().map(u64::to_string).collect();
            println!(
                "failed      runs {} (see the `reason` column); re-run one: {rerun_base} --only {} --out {}",
                ids.join(", "),
                first_failed[0],
                dir.display()
            );
        }
        println!("wrote {} files to {}/", files.len(), dir.display());
        if let Some(p) = &report {
            crate::commands::run::announce_report(p, args.open);
        }
    } else if let (true, Some(p)) = (args.open, &report) {
        crate::commands::run::open_in_browser(p);
    }
    Ok(ExitCode::SUCCESS)
}

/// `--threads`, or all cores.
fn threads_or_all(threads: Option<usize>) -> usize {
    threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    })
}

/// One run, with a panic turned into an error row (one bad run never stops the sweep).
fn run_guarded(sweep: &Sweep, id: u64, traj: &mut Trajectory, cache: &mut BuildCache) -> RunRecord {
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
                point: sweep.point(id).unwrap_or(armctl_scenario::sweep::Point {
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

const WORST_METRIC: &str = "steady_max_error_norm_rad";

/// The worst run and the first failed run ids as the manifest records them, from [`notable_runs`].
fn manifest_runs(
    worst: &[SweepRunRow],
    failed: &[SweepRunRow],
    rerun_base: &str,
    dir: &Path,
) -> (Option<Worst>, Vec<u64>) {
    (
        worst.first().map(|w| Worst {
            run_id: w.id,
            metric: WORST_METRIC.into(),
            value: w.value.unwrap_or(f64::NAN),
            rerun: format!("{rerun_base} --only {} --out {}", w.id, dir.display()),
        }),
        failed.iter().take(5).map(|r| r.id).collect(),
    )
}

/// The runs worth a look, in one pass over `results`: the ten worst ok runs by steady max |e| (largest first, ties in
/// id order) and the first twenty failed runs.
fn notable_runs(m: &Manifest, results: &Path) -> Result<(Vec<SweepRunRow>, Vec<SweepRunRow>)> {
    let params: Vec<String> = m
        .grid
        .iter()
        .map(|g| g.key.clone())
        .chain(m.random.iter().cloned())
        .collect();
    let row_of = |cols: &[String], f: &[String]| -> SweepRunRow {
        let p: Vec<String> = params
            .iter()
            .filter_map(|k| {
                cols.iter()
                    .position(|c| c == k)
                    .map(|i| format!("{k} = {}", short(&f[i])))
            })
            .collect();
        SweepRunRow {
            id: f[0].parse().unwrap_or(0),
            status: f[1].clone(),
            value: cols
                .iter()
                .position(|c| c == WORST_METRIC)
                .and_then(|i| f[i].parse().ok()),
            params: p.join(", "),
            reason: f[2].clone(),
        }
    };
    let (mut worst, mut failed): (Vec<SweepRunRow>, Vec<SweepRunRow>) = (Vec::new(), Vec::new());
    let by_value = |a: &SweepRunRow, b: &SweepRunRow| {
        b.value.unwrap_or(0.0).total_cmp(&a.value.unwrap_or(0.0))
    };
    each_result(results, |cols, f| {
        let r = row_of(cols, f);
        if f[1] != "ok" {
            if failed.len() < 20 {
                failed.push(r);
            }
        } else if r.value.is_some() {
            worst.push(r);
            if worst.len() > 10 {
                worst.sort_by(by_value);
                worst.truncate(10);
            }
        }
    })?;
    worst.sort_by(by_value);
    Ok((worst, failed))
}

/// What the figures and the report of a sweep show, read back from its results table.
pub struct SweepData {
    /// Heatmaps over the first two grid axes (with the runs of each cell), with their file stems.
    pub heatmaps: Vec<(String, SweepHeatmap)>,
    /// Metric-against-axis charts (one grid axis), with their file stems.
    pub lines: Vec<(String, Chart)>,
    /// Empirical CDFs (random axes), with their file stems.
    pub ecdfs: Vec<(String, SweepEcdf)>,
    /// The ten worst ok runs by steady max |e|.
    pub worst: Vec<SweepRunRow>,
    /// The first twenty failed runs.
    pub failed: Vec<SweepRunRow>,
}

/// Reads `results` once per figure: heatmaps over the first two grid axes (the worst value over the other axes and
/// samples; a cell with a failed run has no colour), a metric-against-axis chart for one grid axis and empirical
/// CDFs when there are random axes; `notable` ([`notable_runs`]) gives the worst and failed runs.
pub fn sweep_data(
    m: &Manifest,
    results: &Path,
    notable: (Vec<SweepRunRow>, Vec<SweepRunRow>),
) -> Result<SweepData> {
    let mut data = SweepData {
        heatmaps: Vec::new(),
        lines: Vec::new(),
        ecdfs: Vec::new(),
        worst: notable.0,
        failed: notable.1,
    };
    let metrics = [
        (WORST_METRIC, "steady max |e| (rad)", "steady_error", true),
        (
            "settling_s_0.05",
            "settling time below 0.05 rad (s)",
            "settling",
            false,
        ),
    ];
    if !m.grid.is_empty() {
        let nx = m.grid[0].values.len();
        let ny = m.grid.get(1).map_or(1, |g| g.values.len());
        for (col, label, stem, log) in metrics {
            // cell -> (worst value, any failure, seen)
            let mut cells = vec![vec![(f64::NEG_INFINITY, false, false); ny]; nx];
            let mut runs = vec![vec![Vec::new(); ny]; nx];
            each_result(results, |cols, f| {
                let id: u64 = f[0].parse().unwrap_or(0);
                let (idx, _) = m.indices(id);
                let (i, j) = (idx[0], idx.get(1).copied().unwrap_or(0));
                let ids: &mut Vec<u64> = &mut runs[i][j];
                ids.push(id);
                let c = &mut cells[i][j];
                c.2 = true;
                if f[1] != "ok" {
                    c.1 = true;
                    return;
                }
                let v = cols
                    .iter()
                    .position(|h| h == col)
                    .and_then(|k| f[k].parse::<f64>().ok())
                    .unwrap_or(f64::NAN);
                if v.is_nan() || v == f64::INFINITY {
                    c.1 = true;
                } else {
                    c.0 = c.0.max(v);
                }
            })?;
            let values: Vec<Vec<Option<f64>>> = cells
                .iter()
                .map(|col| {
                    col.iter()
                        .map(|&(v, failed, seen)| (seen && !failed).then_some(v))
                        .collect()
                })
                .collect();
            let over = if m.grid.len() > 2 || m.samples > 1 {
                " (worst over the other axes and samples)"
            } else {
                ""
            };
            if m.grid.len() >= 2 {
                let map = Heatmap {
                    title: format!("{}: {label}{over}", m.name),
                    x_label: m.grid[0].key.clone(),
                    y_label: m.grid[1].key.clone(),
                    value_label: label.into(),
                    x_values: m.grid[0].values.iter().map(|s| short(s)).collect(),
                    y_values: m.grid[1].values.iter().map(|s| short(s)).collect(),
                    values,
                    log,
                    highlight: data.worst.first().map(|w| {
                        let (idx, _) = m.indices(w.id);
                        (idx[0], idx[1])
                    }),
                };
                data.heatmaps
                    .push((format!("heatmap_{stem}"), SweepHeatmap { map, runs }));
            } else {
                let xs: Vec<f64> = m.grid[0]
                    .values
                    .iter()
                    .map(|s| s.parse().unwrap_or(f64::NAN))
                    .collect();
                if xs.iter().all(|x| x.is_finite()) {
                    let ys: Vec<f64> = values.iter().map(|c| c[0].unwrap_or(f64::NAN)).collect();
                    let mut chart =
                        Chart::new(&format!("{}: {label}{over}", m.name), &m.grid[0].key, label)
                            .line(label, xs, ys, 0, false);
                    chart.log_y = log;
                    data.lines.push((format!("{stem}_vs_axis"), chart));
                }
            }
        }
    }
    if m.samples > 1 {
        let mut steady = Vec::new();
        let mut settle = Vec::new();
        let mut never = 0usize;
        let mut torque = Vec::new();
        each_result(results, |cols, f| {
            if f[1] != "ok" {
                return;
            }
            let mut peak = f64::NEG_INFINITY;
            for (k, c) in cols.iter().enumerate() {
                let v: f64 = match f[k].parse() {
                    Ok(v) => v,
                    Err(_) => continue,
                };
                if c == WORST_METRIC {
                    steady.push(v);
                } else if c == "settling_s_0.05" {
                    if v.is_finite() {
                        settle.push(v);
                    } else {
                        never += 1;
                    }
                } else if c.starts_with("max_abs_torque_nm_") {
                    peak = peak.max(v);
                }
            }
            if peak.is_finite() {
                torque.push(peak);
            }
        })?;
        data.ecdfs.push((
            "ecdf_steady_error".into(),
            SweepEcdf {
                title: format!("{}: steady max |e| over {} ok runs", m.name, steady.len()),
                label: "steady max |e| (rad)".into(),
                values: steady,
                log: true,
            },
        ));
        data.ecdfs.push((
            "ecdf_settling".into(),
            SweepEcdf {
                title: format!(
                    "{}: settling time below 0.05 rad ({} runs never settle)",
                    m.name, never
                ),
                label: "settling time (s)".into(),
                values: settle,
                log: false,
            },
        ));
        data.ecdfs.push((
            "ecdf_max_torque".into(),
            SweepEcdf {
                title: format!("{}: peak torque, largest over the joints", m.name),
                label: "max_j max |tau_j| (N m)".into(),
                values: torque,
                log: false,
            },
        ));
    }
    Ok(data)
}

/// Draws the figures of [`sweep_data`] into `dir` as PNG and SVG.
pub fn sweep_figures(data: &SweepData, dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (stem, h) in &data.heatmaps {
        files.extend(save_heatmap(&h.map, &dir.join(stem))?);
    }
    for (stem, c) in &data.lines {
        files.extend(save_chart(c, &dir.join(stem), TIME_CHART)?);
    }
    for (stem, e) in &data.ecdfs {
        files.extend(save_ecdf(
            &e.title,
            &e.label,
            &e.values,
            e.log,
            &dir.join(stem),
        )?);
    }
    Ok(files)
}

/// Writes the sweep's `report.html` into `dir`.
pub fn write_sweep_report(
    m: &Manifest,
    data: &SweepData,
    rerun_base: &str,
    dir: &Path,
) -> Result<PathBuf> {
    let sm = m.summary.as_ref();
    let mut summary = vec![
        (
            "sweep".to_string(),
            format!("{} ({})", m.name, m.sweep_file),
        ),
        ("description".into(), m.description.clone()),
        ("runs".into(), m.total_runs.to_string()),
        ("fingerprint".into(), m.fingerprint.clone()),
        ("seed".into(), m.seed.to_string()),
    ];
    for g in &m.grid {
        summary.push((
            format!("grid axis {}", g.key),
            format!(
                "{} values, {} to {}",
                g.values.len(),
                short(&g.values[0]),
                short(&g.values[g.values.len() - 1])
            ),
        ));
    }
    if !m.random.is_empty() {
        summary.push((
            "random axes".into(),
            format!(
                "{} ({} samples per grid point)",
                m.random.join(", "),
                m.samples
            ),
        ));
    }
    if let Some(s) = sm {
        summary.push((
            "status".into(),
            format!("{} ok, {} diverged, {} error", s.ok, s.diverged, s.error),
        ));
        if s.runs_this_invocation > 0 {
            summary.push((
                "throughput".into(),
                format!(
                    "{} runs in {:.2} s on {} threads ({:.0} runs/s)",
                    s.runs_this_invocation, s.wall_s, s.threads, s.runs_per_s
                ),
            ));
        }
    }
    if !m.merged_from.is_empty() {
        summary.push(("merged from".into(), m.merged_from.join(", ")));
    }
    let view = SweepView {
        name: m.name.clone(),
        summary,
        rerun_template: format!("{rerun_base} --only {{ID}} --out {}", dir.display()),
        heatmaps: data.heatmaps.iter().map(|(_, h)| h.clone()).collect(),
        ecdfs: data.ecdfs.iter().map(|(_, e)| e.clone()).collect(),
        worst: data.worst.clone(),
        failed: data.failed.clone(),
        total: m.total_runs,
    };
    let path = dir.join("report.html");
    armctl_report::files::write_atomic(&path, sweep_report(&view).as_bytes())?;
    Ok(path)
}

/// A tick label of at most 6 significant digits.
fn short(s: &str) -> String {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() => {
            let t = format!("{x:.4}");
            let t = t.trim_end_matches('0').trim_end_matches('.').to_string();
            if t.len() <= 8 {
                t
            } else {
                format!("{x:.3e}")
            }
        }
        _ => s.to_string(),
    }
}

/// Writes `results.parquet` beside `results.csv` when built with the `parquet` feature.
#[cfg(feature = "parquet")]
fn parquet(results: &Path) -> Result<Vec<PathBuf>> {
    let out = results.with_extension("parquet");
    armctl_report::parquet::csv_to_parquet(results, &out)?;
    Ok(vec![out])
}

/// Without the `parquet` feature there is no Parquet output.
#[cfg(not(feature = "parquet"))]
fn parquet(_results: &Path) -> Result<Vec<PathBuf>> {
    Ok(Vec::new())
}

/// `armctl sweep FILE --only ID`: one run alone, with the full outputs of `armctl run`.
fn only(
    sweep: &Sweep,
    file: &Path,
    id: u64,
    sweep_dir: &Path,
    args: &SweepArgs,
) -> Result<ExitCode> {
    if args.resume || args.shard.is_some() {
        bail!("`--only` runs one run; it does not take --resume or --shard");
    }
    let point = sweep
        .point(id)
        .map_err(|e| anyhow::anyhow!("`--only {id}`: {e}"))?;
    let sc = sweep
        .scenario(&point)
        .with_context(|| format!("run {id} of `{}`", file.display()))?;
    let setup = sc
        .build()
        .with_context(|| format!("run {id} of `{}` is invalid", file.display()))?;
    let start = Instant::now();
    let out_run = setup
        .run()
        .with_context(|| format!("run {id} of `{}` failed", file.display()))?;
    let wall = start.elapsed().as_secs_f64();
    let dir = sweep_dir.join(format!("run-{id}"));
    let files = write_outputs(&setup, &out_run, wall, &dir, !args.no_figures)?;
    // The row this run has in the results table, to compare with the sweep's.
    let row = RunRecord {
        point: point.clone(),
        status: Status::Ok,
        reason: String::new(),
        metrics: Some(out_run.metrics.clone()),
        steps: out_run.stats.ode.accepted,
    }
    .csv_line(sweep.dof, sweep.param_names().len());
    let mut matched = None;
    let results = sweep_dir.join("results.csv");
    if results.exists() {
        each_result(&results, |_, f| {
            if f[0] == id.to_string() {
                let line: Vec<String> = f
                    .iter()
                    .map(|s| armctl_scenario::sweep::csv_field(s))
                    .collect();
                matched = Some(line.join(",") == row);
            }
        })?;
    }
    if !args.quiet {
        println!("run {id} of sweep `{}`", sweep.name);
        for (k, v) in sweep.param_names().iter().zip(&point.values) {
            println!("  {k} = {}", value_text(v));
        }
        println!("  effects.seed = {}\n", point.seed);
        print!("{}", summary(&out_run, wall));
        match matched {
            Some(true) => println!(
                "\nthe row of run {id} in {} is reproduced exactly",
                results.display()
            ),
            Some(false) => println!(
                "\nwarning: the row of run {id} in {} differs from this run",
                results.display()
            ),
            None => {}
        }
        println!("\nwrote {} files to {}/", files.len(), dir.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `armctl sweep merge DIR... --out DIR`.
fn merge(args: SweepMergeArgs) -> Result<ExitCode> {
    let mut manifests = Vec::new();
    for d in &args.dirs {
        let m = Manifest::read(d)?.with_context(|| {
            format!(
                "`{}` has no sweep.json: it is not a sweep output folder",
                d.display()
            )
        })?;
        if m.state != "complete" {
            bail!(
                "`{}` is not complete (state `{}`): finish it with --resume first",
                d.display(),
                m.state
            );
        }
        manifests.push(m);
    }
    let first = manifests[0].clone();
    for (m, d) in manifests.iter().zip(&args.dirs).skip(1) {
        if m.fingerprint != first.fingerprint || m.columns != first.columns {
            bail!(
                "`{}` holds another sweep (fingerprint {}) than `{}` ({})",
                d.display(),
                m.fingerprint,
                args.dirs[0].display(),
                first.fingerprint
            );
        }
    }
    let sources: Vec<PathBuf> = args.dirs.iter().map(|d| d.join("results.csv")).collect();
    for s in &sources {
        if !s.exists() {
            bail!("`{}` is missing", s.display());
        }
    }
    let header = first.columns.join(",");
    let results = args.out.join("results.csv");
    let counts = assemble(
        &sources,
        &header,
        first.total_runs,
        |_| true,
        Duplicates::Error,
        &results,
    )
    .context("the shards do not make up the sweep")?;
    let mut m = first.clone();
    m.shard = Shard::ALL.to_string();
    m.shard_runs = m.total_runs;
    m.merged_from = args.dirs.iter().map(|d| d.display().to_string()).collect();
    m.state = "complete".into();
    let rerun_base = format!("armctl sweep {}", m.sweep_file);
    let (worst_rows, failed_rows) = notable_runs(&m, &results)?;
    let (worst, first_failed) = manifest_runs(&worst_rows, &failed_rows, &rerun_base, &args.out);
    let (wall, done, threads) =
        manifests
            .iter()
            .filter_map(|x| x.summary.as_ref())
            .fold((0.0, 0, 0), |a, s| {
                (
                    a.0 + s.wall_s,
                    a.1 + s.runs_this_invocation,
                    a.2 + s.threads,
                )
            });
    m.summary = Some(Summary {
        runs: counts.rows,
        ok: counts.ok,
        diverged: counts.diverged,
        error: counts.error,
        runs_this_invocation: done,
        wall_s: wall,
        runs_per_s: if wall > 0.0 { done as f64 / wall } else { 0.0 },
        threads,
        worst: worst.clone(),
        first_failed,
    });
    write_json(&args.out.join("sweep.json"), &m)?;
    let mut files = vec![results.clone(), args.out.join("sweep.json")];
    let data = sweep_data(&m, &results, (worst_rows, failed_rows))?;
    if !args.no_figures {
        files.extend(sweep_figures(&data, &args.out)?);
    }
    let report = write_sweep_report(&m, &data, &rerun_base, &args.out)?;
    files.push(report.clone());
    files.extend(parquet(&results)?);
    if !args.quiet {
        println!(
            "merged      {} shards of `{}`: all {} runs present exactly once",
            args.dirs.len(),
            m.name,
            m.total_runs
        );
        println!(
            "status      {} ok, {} diverged, {} error",
            counts.ok, counts.diverged, counts.error
        );
        if let Some(w) = &worst {
            println!(
                "worst run   {} (steady max |e| = {:.4e} rad); re-run it alone: {}",
                w.run_id, w.value, w.rerun
            );
        }
        println!("wrote {} files to {}/", files.len(), args.out.display());
        println!("report: {}", report.display());
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Serialize)]
struct BenchSweep {
    sweep: String,
    runs: u64,
    cpu: String,
    threads: usize,
    runs_per_s_1_thread: f64,
    runs_per_s_all_threads: f64,
    scaling: f64,
    ms_per_run_1_thread: f64,
    phases_ms_per_run: PhaseTimes,
}

#[derive(Serialize, Default)]
struct PhaseTimes {
    scenario: f64,
    build: f64,
    simulate: f64,
    metrics_and_row: f64,
}

fn throughput(pool: &rayon::ThreadPool, sweep: &Sweep, runs: u64) -> f64 {
    let total = sweep.total();
    let params = sweep.param_names().len();
    let start = Instant::now();
    let checksum: usize = pool.install(|| {
        (0..runs)
            .into_par_iter()
            .map_init(
                || (Trajectory::default(), BuildCache::new()),
                |(traj, cache), k| {
                    let rec = sweep.run(k % total, traj, cache);
                    rec.csv_line(sweep.dof, params).len()
                },
            )
            .sum()
    });
    std::hint::black_box(checksum);
    runs as f64 / start.elapsed().as_secs_f64()
}

/// `armctl bench sweep`: runs per second of a sweep (no files), on one thread and on all, and the time per phase.
pub fn bench(args: BenchSweepArgs) -> Result<ExitCode> {
    if args.runs == 0 {
        bail!("`--runs` must be at least 1");
    }
    let sweep = Sweep::from_file(&args.file)?;
    let threads = threads_or_all(args.threads);
    let total = sweep.total();
    // Phases, one thread.
    let mut ph = PhaseTimes::default();
    let mut traj = Trajectory::default();
    let mut cache = BuildCache::new();
    let n = args.runs.min(500);
    for k in 0..n {
        let id = k % total;
        let t0 = Instant::now();
        let point = sweep.point(id).map_err(anyhow::Error::msg)?;
        let sc = sweep.scenario(&point)?;
        let t1 = Instant::now();
        let setup = sc.build_with(&mut cache)?;
        let t2 = Instant::now();
        let stats = setup.simulate_into(&mut traj);
        let t3 = Instant::now();
        if let Ok(stats) = stats {
            let rec = RunRecord {
                point,
                status: Status::Ok,
                reason: String::new(),
                metrics: setup.metrics_of(&traj),
                steps: stats.ode.accepted,
            };
            std::hint::black_box(rec.csv_line(sweep.dof, sweep.param_names().len()));
        }
        let t4 = Instant::now();
        ph.scenario += (t1 - t0).as_secs_f64();
        ph.build += (t2 - t1).as_secs_f64();
        ph.simulate += (t3 - t2).as_secs_f64();
        ph.metrics_and_row += (t4 - t3).as_secs_f64();
    }
    let k = 1e3 / n as f64;
    ph.scenario *= k;
    ph.build *= k;
    ph.simulate *= k;
    ph.metrics_and_row *= k;
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let all = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    // Warm-up, then the two measurements.
    throughput(&all, &sweep, (args.runs / 10).max(1));
    let r1 = throughput(&one, &sweep, args.runs);
    let rn = throughput(&all, &sweep, args.runs);
    let out = BenchSweep {
        sweep: sweep.name.clone(),
        runs: args.runs,
        cpu: cpu_name(),
        threads,
        runs_per_s_1_thread: r1,
        runs_per_s_all_threads: rn,
        scaling: rn / r1,
        ms_per_run_1_thread: 1e3 / r1,
        phases_ms_per_run: ph,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{}: {} runs per measurement on {}",
            out.sweep, out.runs, out.cpu
        );
        println!(
            "1 thread   {:.0} runs/s ({:.3} ms per run)",
            r1, out.ms_per_run_1_thread
        );
        println!(
            "{} threads  {:.0} runs/s (scaling {:.2}x)",
            threads, rn, out.scaling
        );
        let p = &out.phases_ms_per_run;
        println!(
            "per run    scenario {:.3} ms, build {:.3} ms, simulate {:.3} ms, metrics + row {:.3} ms",
            p.scenario, p.build, p.simulate, p.metrics_and_row
        );
    }
    Ok(ExitCode::SUCCESS)
}
