//! `armctl tune`: certified gain scales and pole placement on the linearised model.

use crate::args::TuneArgs;
use crate::settings;
use crate::table::{num, Table};
use anyhow::{bail, Context, Result};
use armctl_analysis::certificate::{min_scale, GainBounds, Inputs, Knobs, Variant};
use armctl_analysis::constants::{
    model_constants, planar2_constants, trajectory_constants, RobotConstants,
};
use armctl_analysis::rigorous::RigorOptions;
use armctl_analysis::tune::{
    characteristic_polynomial, closed_loop_matrix, eigenvalues, lyapunov_equation, place_poles,
    requested_polynomial, scale_for_r1, PolePair,
};
use armctl_dynamics::planar2::Planar2;
use armctl_dynamics::Dynamics;
use armctl_scenario::{ArmSetup, ArmVisitor};
use nalgebra::DMatrix;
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

fn matrix_text(m: &DMatrix<f64>) -> String {
    (0..m.nrows())
        .map(|i| {
            (0..m.ncols())
                .map(|j| {
                    // 10 significant digits, printed in the shortest form.
                    let r: f64 = format!("{:.9e}", m[(i, j)]).parse().unwrap_or(m[(i, j)]);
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
        ],
        "tune computes gains and certificates without simulating",
    )?;
    let sc = settings::resolve(args.scenario.as_deref(), &args.overrides)?;
    let setup = sc
        .build()
        .with_context(|| format!("scenario `{}` is invalid", sc.name))?;
    super::output::warn_model(&setup, false);
    setup.visit(TuneVisit {
        name: &sc.name,
        args: &args,
    })
}

/// `tune` on the concrete setup: closed-form constants for the 2-link arm, the interval branch-and-bound (else
/// sampled) for the others.
struct TuneVisit<'a> {
    name: &'a str,
    args: &'a TuneArgs,
}

impl ArmVisitor for TuneVisit<'_> {
    type Output = Result<ExitCode>;

    fn arm<const N: usize, D: Dynamics<N>>(self, s: &ArmSetup<N, D>) -> Result<ExitCode> {
        let rc = model_constants(&s.plant, &RigorOptions::default());
        let how = format!(
            "lambda_m {}, lambda_M {}, k_C {} (interval branch-and-bound where it gives a usable bound, else sampled)",
            rc.lambda_m.label.name(),
            rc.lambda_big_m.label.name(),
            rc.k_c.label.name()
        );
        tune_arm(self.name, self.args, s, rc, &how)
    }

    fn planar2(self, s: &ArmSetup<2, Planar2>) -> Result<ExitCode> {
        tune_arm(
            self.name,
            self.args,
            s,
            planar2_constants(&s.plant),
            "closed form",
        )
    }
}

/// `tune` on one arm with its robot constants (`constants`: how they were obtained).
fn tune_arm<const N: usize, D: Dynamics<N>>(
    name: &str,
    args: &TuneArgs,
    s: &ArmSetup<N, D>,
    rc: RobotConstants,
    constants: &str,
) -> Result<ExitCode> {
    let mut out = serde_json::Map::new();
    // Certified scales of the scenario's gains.
    let exact = s.reference.exact();
    let tc = trajectory_constants(exact, 0.0, s.cfg.t_end, 5e-6);
    let inp = Inputs {
        robot: &rc,
        trajectory: &tc,
        k1_override: None,
        velocity_limit: None,
        error_range: std::f64::consts::PI,
        delta_g_bar: None,
    };
    let knobs = Knobs {
        alpha: args.alpha.unwrap_or(2.0),
        ..Knobs::default()
    };
    let g = GainBounds::from_gains(&s.controller.gains);
    let smin = min_scale(&inp, &g, &knobs, Variant::GravityTracking);
    out.insert("s_min".into(), serde_json::json!(smin));
    out.insert("robot_constants".into(), serde_json::json!(constants));
    let mut text = String::new();
    text.push_str(&format!("robot constants: {constants}\n"));
    text.push_str(&format!(
        "scenario {} ({}), alpha = {}: smallest uniform scale of the gains that certifies (docs/theory.md 11.1): {}\n",
        name,
        s.controller.law,
        knobs.alpha,
        smin.map_or("none".into(), num)
    ));
    if let Some(target) = args.target_r1 {
        let st = scale_for_r1(&inp, &g, &knobs, Variant::GravityTracking, target);
        out.insert("target_r1".into(), serde_json::json!(target));
        out.insert("s_for_target_r1".into(), serde_json::json!(st));
        text.push_str(&format!(
            "scale reaching r1* <= {target} rad: {}\n",
            st.map_or("none".into(), num)
        ));
    }
    // Pole placement.
    let pairs = match (&args.poles, args.bandwidth) {
        (Some(_), Some(_)) => bail!("give either `--poles` or `--bandwidth`, not both"),
        (Some(p), None) => Some(parse_poles(p)?),
        (None, Some(w)) => {
            if !(w > 0.0) {
                bail!("`--bandwidth` must be positive, got {w}");
            }
            Some(vec![PolePair::Real(-w, -w); N])
        }
        (None, None) => None,
    };
    if let Some(pairs) = pairs {
        let q0 = match &args.at {
            Some(t) => {
                let v: Vec<f64> = t
                    .split(',')
                    .map(|x| {
                        x.trim()
                            .parse::<f64>()
                            .with_context(|| format!("`--at`: `{x}`"))
                    })
                    .collect::<Result<_>>()?;
                if v.len() != N {
                    bail!("`--at`: expected {N} joint angles, got {}", v.len());
                }
                armctl_dynamics::VecN::<N>::from_column_slice(&v)
            }
            None => s.x0.q,
        };
        let mq = s.plant.mass_matrix(&mut s.plant.workspace(), &q0);
        let m = DMatrix::from_iterator(N, N, mq.iter().copied());
        let (kp, kd) = place_poles(&m, &pairs)?;
        let acl = closed_loop_matrix(&m, &kp, &kd)?;
        let achieved = eigenvalues(&acl);
        let p = lyapunov_equation(&acl, &DMatrix::identity(2 * N, 2 * N))?;
        let mut t = Table::new(&["achieved pole", "re", "im"]);
        for (k, z) in achieved.iter().enumerate() {
            t.row(vec![format!("{}", k + 1), num(z.re), num(z.im)]);
        }
        text.push_str(&format!(
            "\npole placement on the model linearised at q0 = ({}): x' = A x + B tau, B = [0; M(q0)^-1]\n",
            q0.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", ")
        ));
        text.push_str(&format!(
            "Kp = {}\nKd = {}\n",
            matrix_text(&kp),
            matrix_text(&kd)
        ));
        text.push_str(&t.render());
        let (got, want) = (
            characteristic_polynomial(&acl),
            requested_polynomial(&pairs),
        );
        text.push_str(&format!(
            "characteristic polynomial coefficients: achieved [{}], requested [{}]\n",
            got.iter().map(|c| num(*c)).collect::<Vec<_>>().join(", "),
            want.iter().map(|c| num(*c)).collect::<Vec<_>>().join(", ")
        ));
        text.push_str("(repeated poles are computed to about sqrt(machine epsilon) by any eigenvalue solver; the\n polynomial shows they are placed exactly)\n");
        out.insert("characteristic_polynomial".into(), serde_json::json!(got));
        out.insert("requested_polynomial".into(), serde_json::json!(want));
        text.push_str(&format!(
            "Lyapunov equation A_cl' P + P A_cl = -I: P = {}\n(entries below 1e-12 of the largest, solver round-off, shown as 0; JSON keeps them)\n",
            matrix_text(&p.map(|x| if x.abs() < 1e-12 * p.amax() { 0.0 } else { x }))
        ));
        text.push_str(&format!(
            "use them with: armctl run --kp '{}' --kd '{}'\n",
            matrix_text(&kp),
            matrix_text(&kd)
        ));
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
            (0..m.nrows())
                .map(|i| m.row(i).iter().copied().collect())
                .collect()
        };
        out.insert("kp".into(), serde_json::json!(rows(&kp)));
        out.insert("kd".into(), serde_json::json!(rows(&kd)));
        out.insert(
            "achieved_poles".into(),
            serde_json::json!(achieved.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>()),
        );
        out.insert("lyapunov_p".into(), serde_json::json!(rows(&p)));
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::Value::Object(out))?
        );
    } else {
        print!("{text}");
    }
    Ok(ExitCode::SUCCESS)
}
