//! `armctl sweep`: many runs of one base scenario in parallel, crash-safe and resumable, shardable and mergeable.

use crate::args::{BenchSweepArgs, SweepArgs, SweepCommand, SweepMergeArgs};
use crate::commands::bench::cpu_name;
use crate::commands::output::{announce_report, open_in_browser, write_outputs, write_report};
use crate::commands::run::summary;
use anyhow::{bail, Context, Result};
use armctl_report::files::write_json;
use armctl_report::html::Kind;
use armctl_report::sweep::{assemble, each_result, Duplicates};
use armctl_report::sweep_exec::{execute, parquet, SweepOptions};
use armctl_report::sweep_folder::{
    manifest_runs, notable_runs, sweep_data, sweep_figures, write_sweep_report, Manifest, Summary,
};
use armctl_scenario::sweep::{value_text, RunRecord, Shard, Status, Sweep};
use armctl_scenario::BuildCache;
use armctl_sim::Trajectory;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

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
        .output
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join("sweeps").join(&sweep.name));
    let _lock = super::output::lock_folder(&dir)?;
    if let Some(id) = args.only {
        return only(&sweep, &file, id, &dir, &args);
    }
    let threads = threads_or_all(args.threads);
    if threads == 0 {
        bail!("`--threads` must be at least 1");
    }
    let total = sweep.total();
    let bar = if args.output.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {pos}/{len} runs [{bar:32}] {per_sec} elapsed {elapsed} eta {eta}",
        )
        .expect("the template is valid")
        .progress_chars("=> "),
    );
    let opts = SweepOptions {
        threads,
        shard,
        resume: args.resume,
        figures: !args.output.no_figures,
    };
    let outcome = execute(&sweep, &file, &dir, &opts, &mut |done, todo| {
        if done == 1 {
            bar.set_length(todo);
        }
        bar.set_position(done);
    })?;
    bar.finish_and_clear();
    let summary = outcome.summary();
    let (written, wall, already) = (
        summary.runs_this_invocation,
        summary.wall_s,
        outcome.already,
    );
    let (worst, first_failed) = (&summary.worst, &summary.first_failed);
    let files = &outcome.files;
    let report = &outcome.report;
    let rerun_base = format!("armctl sweep {}", file.display());
    if !args.output.quiet {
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
            summary.ok, summary.diverged, summary.error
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
            crate::commands::output::announce_report(p, args.output.open);
        }
    } else if let (true, Some(p)) = (args.output.open, &report) {
        crate::commands::output::open_in_browser(p);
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
    let stage = armctl_report::run_folder::Staging::begin(&dir)?;
    write_outputs(
        &setup,
        &out_run,
        wall,
        stage.path(),
        !args.output.no_figures,
    )?;
    // The full outputs of `armctl run`, report included.
    let title = format!("run {id} of {}", sweep.name);
    let report = stage.final_path(&write_report(
        Kind::Run,
        &[(title.as_str(), &setup, &out_run)],
        None,
        stage.path(),
    )?);
    let files = stage.commit()?;
    // The row this run has in the results table, to compare with the sweep's.
    let row = RunRecord {
        point: point.clone(),
        status: Status::Ok,
        reason: String::new(),
        metrics: Some(out_run.metrics.clone()),
        steps: out_run.stats.ode.accepted,
    };
    let row = sweep.table().row(&row);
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
    if !args.output.quiet {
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
        announce_report(&report, args.output.open);
    } else if args.output.open {
        open_in_browser(&report);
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
    let table = first.table()?;
    let _lock = super::output::lock_folder(&args.out)?;
    // Never replace what this merge did not write: an existing sweep folder of another sweep, or any results.csv
    // that no sweep.json vouches for.
    match Manifest::read(&args.out)? {
        Some(m) if m.fingerprint != first.fingerprint => bail!(
            "`{}` holds another sweep (`{}`, fingerprint {}); choose another --out",
            args.out.display(),
            m.name,
            m.fingerprint
        ),
        None if args.out.join("results.csv").exists() => bail!(
            "`{}` holds a results.csv that no sweep.json describes; armctl does not overwrite it (choose another --out)",
            args.out.display()
        ),
        _ => {}
    }
    let results = args.out.join("results.csv");
    let counts = assemble(
        &sources,
        &table,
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
    let mut files = vec![results.clone()];
    let data = sweep_data(&m, &results, (worst_rows, failed_rows))?;
    if !args.no_figures {
        files.extend(sweep_figures(&data, &args.out)?);
    }
    let report = write_sweep_report(&m, &data, &rerun_base, &args.out)?;
    files.push(report.clone());
    files.extend(parquet(&results, &table)?);
    // Last, as for a sweep: a merged folder whose manifest says complete has every file.
    write_json(&args.out.join("sweep.json"), &m)?;
    files.push(args.out.join("sweep.json"));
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
    let table = sweep.table();
    let start = Instant::now();
    let checksum: usize = pool.install(|| {
        (0..runs)
            .into_par_iter()
            .map_init(
                || (Trajectory::default(), BuildCache::new()),
                |(traj, cache), k| {
                    let rec = sweep.run(k % total, traj, cache);
                    table.row(&rec).len()
                },
            )
            .sum()
    });
    std::hint::black_box(checksum);
    runs as f64 / start.elapsed().as_secs_f64()
}

/// The default sweep of `armctl bench sweep`, embedded so that the command runs from any folder.
const BUILTIN_BENCH_SWEEP: &str = include_str!("../../data/thesis-initial-states.toml");

/// `armctl bench sweep`: runs per second of a sweep (no files), on one thread and on all, and the time per phase.
pub fn bench(args: BenchSweepArgs) -> Result<ExitCode> {
    if args.runs == 0 {
        bail!("`--runs` must be at least 1");
    }
    let sweep = match &args.file {
        Some(f) => Sweep::from_file(f)?,
        None => Sweep::from_toml(
            &BUILTIN_BENCH_SWEEP.replace("scenario = \"../thesis.toml\"", "scenario = \"thesis\""),
            "built-in sweep thesis-initial-states",
            None,
            "thesis-initial-states",
        )?,
    };
    let threads = threads_or_all(args.threads);
    let total = sweep.total();
    // Phases, one thread.
    let mut ph = PhaseTimes::default();
    let mut traj = Trajectory::default();
    let mut cache = BuildCache::new();
    let table = sweep.table();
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
            std::hint::black_box(table.row(&rec));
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
