//! The thesis experiment from Rust: build the built-in scenario, run it, read the metrics, then run it again with
//! doubled gains (the theorem's trend: the steady band shrinks).
//!
//! `cargo run --release -p armctl-scenario --example thesis`

// An example is a program: it prints (the crate's library code never does).
#![allow(clippy::print_stdout)]

use armctl_scenario::{GainSpec, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut sc = Scenario::thesis();
    let out = sc.build()?.run()?;
    let m = &out.metrics;
    println!(
        "{}: settles below 0.05 rad at {:?} s; steady max |e| {:.4} rad over {:?} s; {} steps",
        sc.name,
        m.settling_time_s["0.05"],
        m.steady.max_error_norm_rad,
        m.steady.window_s,
        out.stats.ode.accepted
    );
    // Kp = 2 diag(800, 600), Kd = 2 diag(140, 120).
    sc.controller.kp = GainSpec::Diagonal(vec![1600.0, 1200.0]);
    sc.controller.kd = GainSpec::Diagonal(vec![280.0, 240.0]);
    let doubled = sc.build()?.run()?;
    println!(
        "doubled gains: steady max |e| {:.4} rad",
        doubled.metrics.steady.max_error_norm_rad
    );
    Ok(())
}
