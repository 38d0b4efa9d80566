//! `armctl tune`: certified gain scales and pole placement on the linearised model.

use crate::args::TuneArgs;
use crate::settings;
use crate::table::{num, Table};
use anyhow::{bail, Context, Result};
use armctl_analysis::studies::{tune_setup, TuneOptions, TuneReport};
use armctl_analysis::tune::PolePair;
use std::process::ExitCode;

fn parse_poles(text: &str) -> Result<Vec<PolePair>> {
    text.split(';')
        .map(|joint| {
            let j = joint.trim();
            if let Some(body) = j.strip_suffix('i') {
                // re+imi or re-imi
                let cut = body[1..].rfind(['+', '-']).map(|k| k + 1).context("`--poles`: complex pole needs re+imi")?;
                let re: f64 = body[..cut].parse().with_context(|| format!("`--poles`: bad real part in `{j}`"))?;
                let im: f64 = body[cut..].parse().with_context(|| format!("`--poles`: bad imaginary part in `{j}`"))?;
                Ok(PolePair::Complex(re, im.abs()))
            } else {
                let parts: Vec<&str> = j.split(',').collect();
                if parts.len() != 2 {
                    bail!("`--poles`: joint `{j}` needs two real poles `a,b` or a complex pair `re+imi`");
                }
                let a: f64 = parts[0].trim().parse().with_context(|| format!("`--poles`: `{}`", parts[0]))?;
                let b: f64 = parts[1].trim().parse().with_context(|| format!("`--poles`: `{}`", parts[1]))?;
                Ok(PolePair::Real(a, b))
            }
        })
        .collect()
}

fn matrix_text(m: &[Vec<f64>]) -> String {
    m.iter()
        .map(|row| {
            row.iter()
                .map(|&x| {
                    // 10 significant digits, printed in the shortest form.
                    let r: f64 = format!("{x:.9e}").parse().unwrap_or(x);
                    format!("{r}")
                })
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect::<Vec<_>>()
        .join(";")
}

/// `armctl tune`.
pub fn tune(args: TuneArgs) -> Result<ExitCode> {
    settings::refuse(
        &args.overrides,
        &[
            "integrator",
            "rtol",
            "atol",
            "dt",
            "record-dt",
            "exact-reference",
            "stick-velocity",
        ],
        "tune computes gains and certificates without simulating",
    )?;
    let sc = settings::resolve(args.scenario.as_deref(), &args.overrides)?;
    let setup = sc
        .build()
        .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
    super::output::warn_model(&setup, false);
    if args.poles.is_some() && args.bandwidth.is_some() {
        bail!("give either `--poles` or `--bandwidth`, not both");
    }
    if let Some(w) = args.bandwidth.filter(|w| !(*w > 0.0)) {
        bail!("`--bandwidth` must be positive, got {w}");
    }
    let at = match &args.at {
        Some(t) => Some(
            t.split(',')
                .map(|x| {
                    x.trim()
                        .parse::<f64>()
                        .with_context(|| format!("`--at`: `{x}`"))
                })
                .collect::<Result<Vec<f64>>>()?,
        ),
        None => None,
    };
    if let Some(v) = at.as_ref().filter(|v| v.len() != setup.dof()) {
        bail!(
            "`--at`: expected {} joint angles, got {}",
            setup.dof(),
            v.len()
        );
    }
    let opts = TuneOptions {
        alpha: args.alpha,
        target_r1: args.target_r1,
        poles: args.poles.as_deref().map(parse_poles).transpose()?,
        bandwidth: args.bandwidth,
        at,
    };
    let report = tune_setup(&setup, &opts)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!(
            "{}",
            crate::table::fit_lines(&render(&sc.name, &setup.info().controller, &report))
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The terminal report of `tune`.
fn render(name: &str, law: &str, r: &TuneReport) -> String {
    let mut text = String::new();
    text.push_str(&format!("robot constants: {}\n", r.robot_constants));
    text.push_str(&format!(
        "scenario {} ({}), alpha = {}: smallest uniform scale of the gains that certifies (docs/theory.md 11.1): {}\n",
        name,
        law,
        armctl_sim::format::sig_trimmed(r.alpha, 6),
        r.s_min.map_or("none".into(), num)
    ));
    if let (Some(target), Some(st)) = (r.target_r1, r.s_for_target_r1) {
        text.push_str(&format!(
            "scale reaching r1* <= {target} rad: {}\n",
            st.map_or("none".into(), num)
        ));
    }
    if let Some(p) = &r.placement {
        let mut t = Table::new(&["achieved pole", "re", "im"]);
        for (k, z) in p.achieved_poles.iter().enumerate() {
            t.row(vec![format!("{}", k + 1), num(z[0]), num(z[1])]);
        }
        text.push_str(&format!(
            "\npole placement on the model linearised at q0 = ({}): x' = A x + B tau, B = [0; M(q0)^-1]\n",
            p.linearised_at
                .iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        text.push_str(&format!(
            "Kp = {}\nKd = {}\n",
            matrix_text(&p.kp),
            matrix_text(&p.kd)
        ));
        text.push_str(&t.render());
        let list = |c: &[f64]| c.iter().map(|c| num(*c)).collect::<Vec<_>>().join(", ");
        text.push_str(&format!(
            "characteristic polynomial coefficients: achieved [{}], requested [{}]\n",
            list(&p.characteristic_polynomial),
            list(&p.requested_polynomial)
        ));
        text.push_str("(repeated poles are computed to about sqrt(machine epsilon) by any eigenvalue solver; the\n polynomial shows they are placed exactly)\n");
        let amax = p
            .lyapunov_p
            .iter()
            .flatten()
            .fold(0.0f64, |m, x| m.max(x.abs()));
        let shown: Vec<Vec<f64>> = p
            .lyapunov_p
            .iter()
            .map(|row| {
                row.iter()
                    .map(|&x| if x.abs() < 1e-12 * amax { 0.0 } else { x })
                    .collect()
            })
            .collect();
        text.push_str(&format!(
            "Lyapunov equation A_cl' P + P A_cl = -I: P = {}\n(entries below 1e-12 of the largest, solver round-off, shown as 0; JSON keeps them)\n",
            matrix_text(&shown)
        ));
        text.push_str(&format!(
            "use them with: armctl run --kp '{}' --kd '{}'\n",
            matrix_text(&p.kp),
            matrix_text(&p.kd)
        ));
    }
    text
}
