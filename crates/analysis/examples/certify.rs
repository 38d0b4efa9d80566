//! The Lyapunov certificate of the thesis gains from Rust (what `armctl certify` prints), with the simulation
//! beside it.
//!
//! `cargo run --release -p armctl-analysis --example certify`

// An example is a program: it prints (the crate's library code never does).
#![allow(clippy::print_stdout)]

use armctl_analysis::certify::{certify_scenario, CertifyOptions};
use armctl_scenario::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let opts = CertifyOptions {
        simulate: true,
        ..CertifyOptions::default()
    };
    let r = certify_scenario(&Scenario::thesis(), &opts)?;
    println!("{}: {} ({})", r.scenario, r.status.name(), r.result);
    for reason in &r.reasons {
        println!("  - {reason}");
    }
    if let Some(c) = &r.certificate {
        println!(
            "ultimate bound r1* = {:.4} rad, r2* = {:.4} rad/s",
            c.e_star, c.r2
        );
    }
    if let Some(ev) = &r.simulation {
        println!("simulated band: max |e| = {:.4} rad", ev.band_e);
    }
    Ok(())
}
