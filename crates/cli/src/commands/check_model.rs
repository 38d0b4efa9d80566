//! `armctl check-model`: the model properties the certificate needs, each with its worst residual.

use crate::args::CheckModelArgs;
use crate::settings;
use crate::table::{num, Table};
use anyhow::{Context, Result};
use armctl_analysis::rigorous::RigorOptions;
use armctl_analysis::sampled::{Multipliers, SampledReport};
use armctl_analysis::studies::{check_setup, CheckModelOptions, CheckModelReport};
use armctl_analysis::AnalysisError;
use std::process::ExitCode;

/// `armctl check-model`.
pub fn check_model(args: CheckModelArgs) -> Result<ExitCode> {
    let sc = settings::load(args.scenario.as_deref())?;
    let setup = sc
        .build()
        .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
    super::output::warn_model(&setup, false);
    let rigor = RigorOptions {
        max_boxes: args.rigor_boxes,
        ..RigorOptions::default()
    };
    let rate = args.control_rate.or(sc.simulation.control_rate_hz);
    let report = check_setup(
        &setup,
        &CheckModelOptions {
            samples: args.samples,
            seed: args.seed,
            rigor,
            control_rate_hz: rate,
            max_delay: args.max_delay,
        },
    )
    .map_err(|e| match e {
        // The library names its option; the user typed the flag.
        AnalysisError::Invalid { key, reason } if key == "max_delay" => {
            anyhow::anyhow!("`--max-delay` {reason}")
        }
        e => anyhow::Error::new(e).context(rate.map_or(String::new(), |hz| {
            format!("`--control-rate` / `simulation.control_rate_hz` = {hz}")
        })),
    })?;
    let CheckModelReport {
        robot,
        checks,
        constants,
        sampled,
        pass: all_pass,
    } = report;
    if args.json {
        let v = serde_json::json!({"robot": robot, "checks": checks, "constants": constants, "sampled": sampled, "pass": all_pass});
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "robot {robot} (scenario {}), {} random states, seed {}\n",
            sc.name, args.samples, args.seed
        );
        let mut t = Table::new(&["property", "worst residual", "tolerance", "verdict"]);
        for c in &checks {
            t.row(vec![
                c.property.clone(),
                num(c.worst_residual),
                num(c.tolerance),
                if c.pass { "PASS".into() } else { "FAIL".into() },
            ]);
        }
        print!("{}", t.render());
        let mut t = Table::new(&["constant", "value", "label", "method"]);
        for (n, l) in [
            ("lambda_m", &constants.lambda_m),
            ("lambda_M", &constants.lambda_big_m),
            ("k_C", &constants.k_c),
            ("k_g", &constants.k_g),
            ("G-bar", &constants.g_bar),
        ] {
            t.row(vec![
                n.into(),
                num(l.value),
                l.label.name().into(),
                l.method.clone(),
            ]);
        }
        print!("\n{}", t.render());
        if let Some(r) = &sampled {
            print!("\n{}", crate::table::fit_lines(&render_sampled(r)));
        }
    }
    Ok(if all_pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}

fn multipliers_line(m: &Multipliers) -> String {
    let list: Vec<String> = m
        .values
        .iter()
        .take(4)
        .map(|z| {
            if z[1].abs() > 1e-12 {
                format!("{}{:+.4}i", num(z[0]), z[1])
            } else {
                num(z[0])
            }
        })
        .collect();
    let head = format!(
        "{} Hz ({} samples/period)",
        num(m.rate_hz),
        m.samples_per_period
    );
    if !m.largest.is_finite() {
        return format!("{head}: no sampled orbit found -> UNKNOWN (counted as not stable)");
    }
    if !m.reliable {
        return format!(
            "{head}: largest |multiplier| {} not confirmed (transient growth {}) -> UNKNOWN (counted as not stable)",
            num(m.largest),
            num(m.transient_growth)
        );
    }
    let verdict = if m.stable { "stable" } else { "UNSTABLE" };
    if list.is_empty() {
        return format!(
            "{head}: largest |multiplier| {} -> {verdict} (transient growth {}: the other multipliers are not \
             computable)",
            num(m.largest),
            num(m.transient_growth)
        );
    }
    format!(
        "{head}: largest |multiplier| {} -> {verdict} [{}]",
        num(m.largest),
        list.join(", ")
    )
}

/// The sampled-data section of the terminal report.
fn render_sampled(r: &SampledReport) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "sampled-data stability at {} Hz, zero-order hold (docs/theory.md 14; computed from a linearisation, not \
         certified)\n",
        num(r.rate_hz)
    ));
    let what = match r.period_s {
        Some(p) => format!("tracking orbit (period {} s)", num(p)),
        None => "set-point equilibrium".to_string(),
    };
    s.push_str(&format!("  {what}: {}\n", multipliers_line(&r.orbit)));
    s.push_str(&format!("    {}\n", r.orbit.note));
    match (&r.smallest_stable, &r.fastest_unstable) {
        (Some(st), Some(un)) => {
            let label = if !un.largest.is_finite() {
                "smallest rate with a stable orbit found by continuation (just below it no sampled orbit was \
                 found, so the smallest stable rate may be lower)"
            } else if !un.reliable {
                "smallest rate with a stable orbit confirmed (just below it the largest multiplier is not \
                 confirmed, so the smallest stable rate may be lower)"
            } else {
                "smallest stable rate"
            };
            s.push_str(&format!(
                "  {label} of the {what}: {} Hz\n    {}\n    {}\n",
                num(st.rate_hz),
                multipliers_line(st),
                multipliers_line(un)
            ));
        }
        (Some(st), None) => s.push_str(&format!(
            "  stable at every rate searched down to {} Hz\n",
            num(st.rate_hz)
        )),
        (None, _) => s.push_str(&format!(
            "  not stable at any rate up to {} Hz\n",
            num(armctl_analysis::sampled::MAX_RATE_HZ)
        )),
    }
    if r.continuation.len() > 1 {
        let steps: Vec<String> = r
            .continuation
            .iter()
            .map(|c| {
                let v = if c.largest.is_finite() {
                    num(c.largest)
                } else {
                    "no orbit".to_string()
                };
                let mark = if c.stable {
                    ""
                } else if c.reliable {
                    " UNSTABLE"
                } else {
                    " ?"
                };
                format!("{}: {v}{mark}", num(c.rate_hz))
            })
            .collect();
        s.push_str(&format!(
            "  continuation (Hz: largest |multiplier|, in the order computed): {}\n",
            steps.join(", ")
        ));
    }
    if let Some((settles, not)) = &r.settling_range {
        s.push_str(&format!(
            "  simulation evidence, not a proof: the sampled loop started on the continuous orbit ends within 1e-5 \
             of a periodic orbit down to {} Hz ({} samples/period); at {} Hz it does not\n",
            num(settles.rate_hz),
            settles.samples_per_period,
            num(not.rate_hz)
        ));
    }
    let f = &r.frozen;
    s.push_str(&format!(
        "  frozen loop at the initial state: fastest continuous eigenvalue {}{:+.1}i 1/s (|lambda| = {} 1/s); at {} Hz \
         largest |multiplier| {} -> {}; stable from {} Hz\n",
        num(f.fastest_eigenvalue[0]),
        f.fastest_eigenvalue[1],
        num(f.fastest_modulus),
        num(r.rate_hz),
        num(f.at_rate.largest),
        if f.at_rate.stable { "stable" } else { "UNSTABLE" },
        f.smallest_stable_rate_hz.map_or("-".to_string(), num)
    ));
    match r.largest_stable_delay_samples {
        Some(d) => s.push_str(&format!(
            "  largest stable measurement delay: {d} samples ({} ms); multipliers by delay: {}\n",
            num(r.largest_stable_delay_s.unwrap_or(0.0) * 1e3),
            r.delay_multipliers
                .iter()
                .map(|(d, m)| format!("{d}: {}", num(*m)))
                .collect::<Vec<_>>()
                .join(", ")
        )),
        None => s.push_str("  no stable delay: the orbit is unstable without delay\n"),
    }
    for n in &r.notes {
        s.push_str(&format!("  note: {n}\n"));
    }
    s
}
