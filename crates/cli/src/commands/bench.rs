//! `armctl bench sim`: the simulation alone (no metrics, no files), timed over repeated runs.

use crate::args::BenchSimArgs;
use crate::settings;
use anyhow::{bail, Context, Result};
use armctl_sim::Trajectory;
use serde::Serialize;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Serialize)]
struct BenchSim {
    scenario: String,
    controller: String,
    integrator: String,
    /// What `auto` chose and why (absent for the other integrators).
    #[serde(skip_serializing_if = "Option::is_none")]
    auto: Option<String>,
    runs: usize,
    median_s_per_run: f64,
    min_s_per_run: f64,
    steps_per_run: usize,
    rhs_evals_per_run: usize,
    samples_per_run: usize,
    ns_per_step: f64,
    ns_per_rhs_eval: f64,
    simulated_s_per_wall_s: f64,
    cpu: String,
    threads: usize,
}

/// The CPU model name from /proc/cpuinfo, when available.
pub fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// `armctl bench sim`.
pub fn sim(args: BenchSimArgs) -> Result<ExitCode> {
    if args.runs == 0 {
        bail!("`--runs` must be at least 1");
    }
    let sc = settings::resolve(args.scenario.as_deref(), &args.overrides)?;
    let mut setup = sc
        .build()
        .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
    setup.set_parallel_recording(!args.one_thread);
    let mut traj = Trajectory::default();
    // Warm-up (also sizes the trajectory buffers, so the timed runs do not allocate).
    let warm = (args.runs / 10).clamp(1, 20);
    let mut stats = setup.simulate_into(&mut traj)?;
    for _ in 1..warm {
        setup.simulate_into(&mut traj)?;
    }
    let mut times = Vec::with_capacity(args.runs);
    for _ in 0..args.runs {
        let start = Instant::now();
        stats = setup.simulate_into(&mut traj)?;
        times.push(start.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let info = setup.info();
    let result = BenchSim {
        scenario: sc.name.clone(),
        controller: info.controller.clone(),
        integrator: info.integrator.clone(),
        auto: stats.auto.map(|c| c.describe()),
        runs: args.runs,
        median_s_per_run: median,
        min_s_per_run: times[0],
        steps_per_run: stats.ode.accepted,
        rhs_evals_per_run: stats.ode.rhs_evals,
        samples_per_run: stats.samples,
        ns_per_step: median * 1e9 / stats.ode.accepted.max(1) as f64,
        ns_per_rhs_eval: median * 1e9 / stats.ode.rhs_evals.max(1) as f64,
        simulated_s_per_wall_s: setup.config().t_end / median,
        cpu: cpu_name(),
        threads: if stats.parallel_recording { 2 } else { 1 },
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        println!(
            "{}: {} with {}, {} runs on {} of {}",
            result.scenario,
            result.controller,
            result.integrator,
            result.runs,
            if stats.parallel_recording {
                "two threads (recording on the second)"
            } else {
                "one thread"
            },
            result.cpu
        );
        if let Some(a) = &result.auto {
            println!("{a}");
        }
        println!(
            "median {:.3} ms per run (min {:.3} ms); {} steps, {} rhs evaluations, {} samples per run",
            median * 1e3,
            result.min_s_per_run * 1e3,
            result.steps_per_run,
            result.rhs_evals_per_run,
            result.samples_per_run
        );
        println!(
            "{:.1} ns per step, {:.1} ns per rhs evaluation; {:.0}x faster than real time",
            result.ns_per_step, result.ns_per_rhs_eval, result.simulated_s_per_wall_s
        );
    }
    Ok(ExitCode::SUCCESS)
}
