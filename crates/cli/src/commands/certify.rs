//! `armctl certify`: the corrected Lyapunov certificate of docs/theory.md, with simulation evidence beside it.

use super::output::{announce_report, open_in_browser, write_report};
use crate::args::CertifyArgs;
use crate::settings;
use crate::table::{num, paragraph, Table};
use anyhow::{bail, Context, Result};
use armctl_analysis::certificate::{Knobs, Status};
use armctl_analysis::certify::{certify_scenario, CertifyOptions, CertifyReport};
use armctl_analysis::evidence::Verdict;
use armctl_report::files::write_json;
use armctl_report::html::{CertificateView, Kind};
use armctl_report::plots::{save_chart, Chart, TIME_CHART};
use armctl_sim::format::sig_trimmed;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The terminal report.
pub fn render(r: &CertifyReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "scenario    {}", r.scenario);
    let _ = writeln!(s, "controller  {}", r.controller);
    let _ = writeln!(
        s,
        "result      {}",
        if r.result.is_empty() {
            "none"
        } else {
            &r.result
        }
    );
    let _ = writeln!(
        s,
        "knobs       alpha = {}, theta = {}, mu = {}, c = {}",
        sig_trimmed(r.knobs.alpha, 6),
        sig_trimmed(r.knobs.theta, 6),
        sig_trimmed(r.knobs.mu, 6),
        sig_trimmed(r.knobs.c, 6)
    );
    let _ = writeln!(
        s,
        "\nSTATUS: {}{}",
        r.status.name(),
        if r.vacuous { " (VACUOUS)" } else { "" }
    );
    for reason in r.reasons.iter().chain(&r.vacuous_reasons) {
        s.push_str(&paragraph("  - ", "    ", reason));
    }
    render_inputs(r, &mut s);
    render_certificate(r, &mut s);
    if let Some(ev) = &r.simulation {
        render_simulation(r, ev, &mut s);
    }
    s
}

/// The assumptions and the labelled constants.
fn render_inputs(r: &CertifyReport, s: &mut String) {
    if !r.applicability.is_empty() {
        let mut t = Table::new(&["assumption", "holds", "detail"]);
        for a in &r.applicability {
            t.row(vec![
                format!("{}: {}", a.name, a.requirement),
                if a.holds { "yes".into() } else { "NO".into() },
                a.detail.clone(),
            ]);
        }
        let _ = write!(s, "\n{}", t.render());
    }
    if let Some(c) = &r.constants {
        let mut t = Table::new(&["constant", "value", "label", "method"]);
        let rows = [
            ("lambda_m", &c.lambda_m),
            ("lambda_M", &c.lambda_M),
            ("k_C", &c.k_C),
            ("k_g", &c.k_g),
            ("G-bar", &c.G_bar),
            ("v_d (rad/s)", &c.v_d),
            ("a_d (rad/s^2)", &c.a_d),
            ("K1", &c.K1),
            ("K2 = K3", &c.K2),
            ("K4", &c.K4),
            ("K5", &c.K5),
            ("K6", &c.K6),
        ];
        for (name, l) in rows
            .iter()
            .copied()
            .chain(c.Delta_G_bar.as_ref().map(|l| ("Delta G-bar", l)))
        {
            t.row(vec![
                name.into(),
                num(l.value),
                l.label.name().into(),
                l.method.clone(),
            ]);
        }
        let _ = write!(s, "\n{}", t.render());
    }
}

/// The conditions, the certificate numbers, the initial state, what is certified and the tightenings.
fn render_certificate(r: &CertifyReport, s: &mut String) {
    if !r.conditions.is_empty() {
        let mut t = Table::new(&["condition", "margin", "holds"]);
        for c in &r.conditions {
            t.row(vec![
                format!("{}: {}", c.name, c.requirement),
                num(c.margin),
                if c.holds() { "yes".into() } else { "NO".into() },
            ]);
        }
        let _ = write!(s, "\n{}", t.render());
        if let Some(m) = r.min_scale {
            let _ = writeln!(
                s,
                "smallest uniform gain scale that satisfies every condition: {}",
                num(m)
            );
        }
    }
    if let Some(c) = &r.certificate {
        let mut t = Table::new(&["certificate", "value"]);
        for (n, v) in [
            ("a1", c.a1),
            ("a2", c.a2),
            ("eta1 .. eta4", f64::NAN),
            ("  eta1", c.eta1),
            ("  eta2", c.eta2),
            ("  eta3", c.eta3),
            ("  eta4", c.eta4),
            ("eta5(E*)", c.eta5),
            ("eta6", c.eta6),
            ("epsilon", c.epsilon),
            ("delta* (s)", c.delta),
            ("E* = r1* (rad)", c.e_star),
            ("r2* (rad/s)", c.r2),
            ("certified rate (1/s)", c.rate),
        ] {
            if v.is_nan() {
                continue;
            }
            t.row(vec![n.into(), num(v)]);
        }
        let _ = write!(s, "\n{}", t.render());
    }
    if let Some(i) = &r.initial {
        let _ = writeln!(
            s,
            "\ninitial state: V0 = {}, E0 = {} rad, delta0 = {} s (rate {} 1/s), gamma1 = {}, gamma2 = {}",
            num(i.v0),
            num(i.e0),
            num(i.delta0),
            num(i.rate0),
            num(i.gamma1),
            num(i.gamma2)
        );
    }
    if !r.statements.is_empty() {
        let _ = writeln!(s, "\nwhat is certified:");
        for st in &r.statements {
            let _ = writeln!(s, "  - {st}");
        }
    }
    if let Some(sp) = &r.set_point {
        for (e, rate) in &sp.rates {
            let _ = writeln!(
                s,
                "  - exponential on |e| <= {} rad at rate >= {} 1/s",
                num(*e),
                num(*rate)
            );
        }
    }
    if !r.tightenings.is_empty() {
        let mut t = Table::new(&["tightening", "r1 (rad)", "r2 (rad/s)", "rate (1/s)"]);
        let o = |x: Option<f64>| x.map_or("-".to_string(), num);
        for tg in &r.tightenings {
            t.row(vec![tg.method.clone(), o(tg.r1), o(tg.r2), o(tg.rate)]);
        }
        let _ = write!(s, "\n{}", t.render());
    }
    if let Some(d) = r.min_det_j {
        let _ = writeln!(
            s,
            "smallest |det J| along the path (product of the tip position Jacobian's min(3, n) singular values, m^min(3, n)): {}",
            num(d)
        );
    }
}

/// The simulation beside the certificate: bands, rates and every stated bound's check.
fn render_simulation(r: &CertifyReport, ev: &armctl_analysis::evidence::Evidence, s: &mut String) {
    let _ = writeln!(
        s,
        "\nsimulation (not a proof), tight Dormand-Prince, {} samples:",
        ev.samples
    );
    let _ = writeln!(
        s,
        "  band over [{}, {}] s: max |e| = {} rad, max |e'| = {} rad/s",
        num(ev.window_s[0]),
        num(ev.window_s[1]),
        num(ev.band_e),
        num(ev.band_de)
    );
    match ev.observed_rate {
        Some(rate) => {
            let _ = writeln!(s, "  observed rate {} 1/s ({})", num(rate), ev.rate_method);
        }
        None => {
            let _ = writeln!(s, "  observed rate: not measurable ({})", ev.rate_method);
        }
    }
    let _ = writeln!(
        s,
        "  V over the band: [{}, {}]; V' over the band: [{}, {}]",
        num(ev.v_steady[0]),
        num(ev.v_steady[1]),
        num(ev.vdot_steady[0]),
        num(ev.vdot_steady[1])
    );
    if r.certificate.is_some() {
        let _ = writeln!(
            s,
            "  samples violating (4.4): {} (min slack {}); |e| > E0: {}; above the |e| envelope: {}; above the |e'| \
             envelope: {}; V outside its quadratic bounds: {}",
            ev.violations_4_4,
            num(ev.min_slack_4_4),
            ev.violations_transient,
            ev.violations_envelope_e,
            ev.violations_envelope_de,
            ev.violations_sandwich
        );
        let o = |x: Option<f64>| x.map_or("-".to_string(), num);
        let _ = writeln!(
            s,
            "  certificate / simulation: r1*/band = {}, r2*/band = {}, observed rate / certified rate = {}",
            o(ev.ratios[0]),
            o(ev.ratios[1]),
            o(ev.ratios[2])
        );
    }
    if !ev.checks.is_empty() {
        let mut t = Table::new(&[
            "stated bound",
            "run",
            "bound",
            "simulated",
            "margin",
            "at t (s)",
            "verdict",
        ]);
        for c in &ev.checks {
            t.row(vec![
                c.bound.clone(),
                c.run.clone(),
                num(c.stated),
                num(c.simulated),
                num(c.margin),
                c.t.map_or("-".to_string(), num),
                match c.verdict {
                    Verdict::Holds => "holds".into(),
                    Verdict::Violated => "VIOLATED".into(),
                    Verdict::NotConverged => "not converged".into(),
                },
            ]);
        }
        let _ = write!(
            s,
            "\nevery stated bound against the simulation (docs/theory.md 15):\n{}",
            t.render()
        );
    }
}

fn figures(r: &CertifyReport, dir: &Path) -> Result<()> {
    let (Some(series), Some(full)) = (&r.series, &r.full) else {
        return Ok(());
    };
    let Some(b) = &full.bounds else {
        return Ok(());
    };
    let t = series.t.clone();
    let mut e = Chart::new(
        "Tracking error |e(t)| against the certificate",
        "time (s)",
        "|e| (rad)",
    )
    .line("|e| (simulation)", t.clone(), series.e.clone(), 0, false);
    if let Some(i) = &r.initial {
        e = e.line(
            "envelope r1(E0) + gamma1 exp(-t/2 delta0)",
            t.clone(),
            t.iter().map(|&x| i.e_envelope(x)).collect(),
            1,
            true,
        );
        if (i.e0 - b.r1).abs() > 1e-6 * b.r1 {
            e.guides.push((i.e0, format!("E0 = {:.4} rad", i.e0)));
        }
    }
    let same = r
        .initial
        .as_ref()
        .is_some_and(|i| (i.e0 - b.r1).abs() <= 1e-6 * b.r1);
    let name = if same { "r1* = E0" } else { "r1*" };
    e.guides.push((b.r1, format!("{name} = {:.4} rad", b.r1)));
    // The tightened bounds (each a stated bound that `--simulate` checks), named by their section.
    for tg in &r.tightenings {
        if let Some(r1) = tg
            .r1
            .filter(|x| x.is_finite() && *x > 0.0 && (*x - b.r1).abs() > 1e-3 * b.r1)
        {
            let section = tg.method.split("theory.md ").nth(1).map(|s| {
                let sec: String = s
                    .chars()
                    .take_while(|c| c.is_ascii_digit() || *c == '.')
                    .collect();
                sec.trim_end_matches('.').to_string()
            });
            let short = match section {
                Some(sec) if tg.method.contains("level sets") && sec == "7.3" => {
                    "tightened r1 (7.3, level sets)".to_string()
                }
                Some(sec) => format!("tightened r1 ({sec})"),
                None => "tightened r1".into(),
            };
            e.guides.push((r1, format!("{short} = {r1:.4} rad")));
        }
    }
    e.log_y = true;
    save_chart(&e, &dir.join("certificate_error"), TIME_CHART)?;
    let lower: Vec<f64> = series
        .e
        .iter()
        .zip(&series.de)
        .map(|(x, y)| b.eta1 * x * x + b.eta2 * y * y)
        .collect();
    let upper: Vec<f64> = series
        .e
        .iter()
        .zip(&series.de)
        .map(|(x, y)| b.eta3 * x * x + b.eta4 * y * y)
        .collect();
    let mut v = Chart::new(
        "V(t) between its quadratic bounds (4.1)",
        "time (s)",
        "V (J)",
    )
    .line("V", t.clone(), series.v.clone(), 4, false)
    .line("eta1 |e|^2 + eta2 |e'|^2", t.clone(), lower, 2, true)
    .line("eta3 |e|^2 + eta4 |e'|^2", t.clone(), upper, 1, true);
    v.log_y = true;
    save_chart(&v, &dir.join("certificate_v"), TIME_CHART)?;
    let vd = Chart::new(
        "V'(t) against the proven bound (4.4)",
        "time (s)",
        "V' (J/s)",
    )
    .line("V' (4.2)", t.clone(), series.vdot.clone(), 0, false)
    .line("bound (4.4)", t, series.vdot_bound.clone(), 1, true);
    save_chart(&vd, &dir.join("certificate_vdot"), TIME_CHART)?;
    Ok(())
}

/// `armctl certify`.
pub fn certify(args: CertifyArgs) -> Result<ExitCode> {
    if args.output.open && !args.simulate {
        bail!("`--open` needs `--simulate`: the certificate's report.html shows the run beside it");
    }
    settings::refuse(
        &args.overrides,
        &["integrator", "rtol", "atol", "dt", "exact-reference"],
        "certify's simulation always uses Dormand-Prince at rtol 1e-10 on the exact reference",
    )?;
    if !args.simulate {
        settings::refuse(
            &args.overrides,
            &["record-dt", "stick-velocity"],
            "it sets the simulation, which needs --simulate",
        )?;
    }
    let mut sc = settings::resolve(args.scenario.as_deref(), &args.overrides)?;
    if let Some(s) = args.scale {
        if !(s > 0.0 && s.is_finite()) {
            bail!("`--scale` must be positive, got {s}");
        }
        sc.controller.scale_gains(s);
    }
    let knobs =
        Knobs::checked(args.alpha, args.theta, args.mu, args.c).map_err(|e| anyhow::anyhow!(e))?;
    let opts = CertifyOptions {
        knobs,
        optimize: args.optimize,
        simulate: args.simulate,
        velocity_limit: args.velocity_limit,
        rigor: armctl_analysis::rigorous::RigorOptions {
            max_boxes: args.rigor_boxes,
            ..Default::default()
        },
        ..CertifyOptions::default()
    };
    let report = certify_scenario(&sc, &opts).with_context(|| format!("scenario `{}`", sc.name))?;
    let dir = args
        .output
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&sc.name).join("certify"));
    let _lock = super::output::lock_folder(&dir)?;
    // Staged: a certify killed while writing leaves the previous files as they were.
    let stage = armctl_report::run_folder::Staging::begin(&dir)?;
    write_json(&stage.path().join("certificate.json"), &report)?;
    if !args.output.no_figures {
        figures(&report, stage.path())?;
    }
    // With --simulate, the report shows the run beside the certificate.
    let html = if args.simulate {
        let setup = sc
            .build()
            .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
        let out = setup
            .run()
            .with_context(|| format!("scenario `{}` failed", sc.name))?;
        let view = certificate_view(&report);
        Some(stage.final_path(&write_report(
            Kind::Certify,
            &[("run", &setup, &out)],
            Some(&view),
            stage.path(),
        )?))
    } else {
        None
    };
    stage.commit()?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", crate::table::fit_lines(&render(&report)));
        println!(
            "\nwrote certificate.json{} to {}/",
            if args.output.no_figures {
                ""
            } else {
                " and figures"
            },
            dir.display()
        );
        if let Some(p) = &html {
            announce_report(p, args.output.open);
        }
    }
    if args.json && args.output.open {
        if let Some(p) = &html {
            open_in_browser(p);
        }
    }
    Ok(if report.status == Status::ContradictedBySimulation {
        eprintln!(
            "error: a stated bound is broken by the simulation (CONTRADICTED BY SIMULATION); this is a bug on a case \
             the theorem covers: please report the scenario and this output"
        );
        ExitCode::from(3)
    } else {
        ExitCode::SUCCESS
    })
}

/// The certificate as report.html shows it beside the run: status (vacuous marked), r1*, r2*, the result, the first
/// four statements, every contradiction, each per-bound check of the simulation and its scalar fields.
fn certificate_view(report: &CertifyReport) -> CertificateView {
    let mut status = report.status.name().to_string();
    if report.vacuous {
        status.push_str(" (vacuous)");
    }
    let bounds = report.certificate.as_ref();
    let mut lines = vec![("result".to_string(), report.result.clone())];
    lines.extend(
        report
            .statements
            .iter()
            .take(4)
            .map(|st| (String::new(), st.clone())),
    );
    for reason in report
        .reasons
        .iter()
        .filter(|r| r.starts_with("CONTRADICTED"))
    {
        lines.push(("VIOLATED".to_string(), reason.clone()));
    }
    if let Some(ev) = &report.simulation {
        for c in &ev.checks {
            lines.push((
                format!("check ({}): {}", c.run, c.bound),
                format!(
                    "{}: simulated {} against {}{}",
                    match c.verdict {
                        Verdict::Holds => "holds",
                        Verdict::Violated => "VIOLATED",
                        Verdict::NotConverged => "not converged",
                    },
                    num(c.simulated),
                    num(c.stated),
                    c.t.map_or(String::new(), |t| format!(" at t = {} s", num(t)))
                ),
            ));
        }
        if let Ok(v) = serde_json::to_value(ev) {
            if let Some(obj) = v.as_object() {
                for (k, x) in obj.iter().take(8) {
                    if x.is_number() || x.is_string() || x.is_boolean() {
                        lines.push((format!("simulation: {k}"), x.to_string()));
                    }
                }
            }
        }
    }
    CertificateView {
        status,
        r1: bounds.map(|b| b.r1).filter(|x| x.is_finite()),
        r2: bounds.map(|b| b.r2).filter(|x| x.is_finite()),
        lines,
    }
}
