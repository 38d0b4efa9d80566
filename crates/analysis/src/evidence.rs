//! Evidence next to the proof: the Lyapunov function and its derivative along a simulated run, the samples that
//! would violate the proven inequality (4.4), the transient bound and the envelopes, the simulated band and the
//! observed convergence rate, and one [`BoundCheck`] per bound the certificate states (docs/theory.md §15).
//! Simulation is evidence, never proof: it can never upgrade a status; a violated bound on a case the theorem
//! covers means a bug, and `certify` then reports CONTRADICTED BY SIMULATION.

use crate::certificate::{Bounds, InitialBounds, Knobs};
use armctl_control::{Gains, Reference};
use armctl_dynamics::{Dynamics, MatN, VecN};
use armctl_sim::Trajectory;
use serde::Serialize;

/// `V'` along the closed loop of PD + gravity compensation (docs/theory.md (4.2)), exact for an exact model:
///
/// `V' = -e'Kd e' - f'Kd e' - f'Kp e + (e' + f)' rho + e'M J_f e' + e'C(q, q') f`, with
/// `rho = -M(q) q_d'' - C(q, q') q_d'`, `f = e / (alpha + |e|)`, `J_f = beta I - beta^2 e e' / |e|`.
/// With `desired_gravity`, the term `-(e' + f)' (G(q) - G(q_d))` of docs/theory.md §9.3 is added.
#[allow(clippy::too_many_arguments)]
pub fn lyapunov_rate<const N: usize, D: Dynamics<N>>(
    model: &D,
    ws: &mut D::Workspace,
    gains: &Gains<N>,
    alpha: f64,
    q: &VecN<N>,
    v: &VecN<N>,
    qd: &VecN<N>,
    vd: &VecN<N>,
    ad: &VecN<N>,
    desired_gravity: bool,
) -> f64 {
    let e = q - qd;
    let de = v - vd;
    let x = e.norm();
    let beta = 1.0 / (alpha + x);
    let f = e * beta;
    let m = model.mass_matrix(ws, q);
    let c = model.coriolis_matrix(ws, q, v);
    let rho = -(m * ad) - c * vd;
    let jf: MatN<N> = if x > 0.0 {
        MatN::identity() * beta - (e * e.transpose()) * (beta * beta / x)
    } else {
        MatN::identity() * beta
    };
    let mut vdot = -de.dot(&(gains.kd * de)) - f.dot(&(gains.kd * de)) - f.dot(&(gains.kp * e))
        + (de + f).dot(&rho)
        + de.dot(&(m * jf * de))
        + de.dot(&(c * f));
    if desired_gravity {
        let dg = model.gravity(ws, q) - model.gravity(ws, qd);
        vdot -= (de + f).dot(&dg);
    }
    vdot
}

/// The outcome of one bound's check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Verdict {
    /// The simulation stays within the bound.
    #[serde(rename = "holds")]
    Holds,
    /// The simulation breaks the bound.
    #[serde(rename = "VIOLATED")]
    Violated,
    /// An ultimate bound the run has not settled enough to test: the band over the last window is above the bound
    /// but still changes by more than [`CONVERGED_REL`] from the window before.
    #[serde(rename = "not converged")]
    NotConverged,
}

/// Relative change of the band between the last two windows below which a run counts as converged.
pub const CONVERGED_REL: f64 = 0.01;

/// Relative allowance for integration and rounding error when a simulated value is compared with a bound.
pub const CHECK_REL_TOL: f64 = 1e-9;

/// One stated bound against the simulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundCheck {
    /// Which bound (as the certificate states it).
    pub bound: String,
    /// The bound's value at the worst sample.
    pub stated: f64,
    /// The simulated value at the worst sample (or the band, for ultimate bounds).
    pub simulated: f64,
    /// `stated - simulated`: positive when the bound holds.
    pub margin: f64,
    /// Time of the worst sample (s), when the check is per sample.
    pub t: Option<f64>,
    /// Which run: `"scenario start"` or `"orbit"` (started on the reference).
    pub run: String,
    /// The verdict.
    pub verdict: Verdict,
    /// What was compared, over which run.
    pub how: String,
}

impl BoundCheck {
    /// A per-sample check of `simulated(t) <= stated(t)` (or `>=` for a lower bound): the worst of
    /// `(t, stated(t), simulated(t))` over the samples, by margin.
    fn per_sample(
        bound: impl Into<String>,
        run: &str,
        how: impl Into<String>,
        lower: bool,
        samples: impl Iterator<Item = (f64, f64, f64)>,
    ) -> Option<Self> {
        let mut worst: Option<(f64, f64, f64, f64)> = None;
        let mut violated = false;
        for (t, stated, sim) in samples {
            let margin = if lower { sim - stated } else { stated - sim };
            let tol = CHECK_REL_TOL * (stated.abs() + sim.abs() + 1.0);
            if margin < -tol || margin.is_nan() {
                violated = true;
            }
            if worst.is_none_or(|w| margin < w.3 || margin.is_nan()) {
                worst = Some((t, stated, sim, margin));
            }
        }
        let (t, stated, simulated, margin) = worst?;
        Some(Self {
            bound: bound.into(),
            stated,
            simulated,
            margin,
            t: Some(t),
            run: run.into(),
            verdict: if violated {
                Verdict::Violated
            } else {
                Verdict::Holds
            },
            how: how.into(),
        })
    }

    /// An ultimate bound `limsup x <= bound` against the band of `x` over the last window of `[t, x]`, with the
    /// window before it as the convergence test.
    fn ultimate(
        bound: impl Into<String>,
        stated: f64,
        t: &[f64],
        x: &[f64],
        window: f64,
        run: &str,
    ) -> Self {
        let end = t.last().copied().unwrap_or(0.0);
        let band = |from: f64, to: f64| {
            t.iter()
                .zip(x)
                .filter(|(ti, _)| **ti >= from - 1e-12 && **ti <= to + 1e-12)
                .map(|(_, xi)| *xi)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let last = band(end - window, end);
        let prev = band(end - 2.0 * window, end - window);
        let holds = last <= stated * (1.0 + CHECK_REL_TOL) + 1e-15;
        let converged =
            prev.is_finite() && (last - prev).abs() <= CONVERGED_REL * last.abs().max(prev.abs());
        Self {
            bound: bound.into(),
            stated,
            simulated: last,
            margin: stated - last,
            t: None,
            run: run.into(),
            verdict: if holds {
                Verdict::Holds
            } else if converged {
                Verdict::Violated
            } else {
                Verdict::NotConverged
            },
            how: format!("band over the last {window:.4} s (the {window:.4} s before: {prev:.6e})"),
        }
    }
}

/// What the simulated run shows, against the certificate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evidence {
    /// Samples checked.
    pub samples: usize,
    /// Simulated band: `max |e|` over the steady window (rad).
    pub band_e: f64,
    /// Simulated band: `max |e'|` over the steady window (rad/s).
    pub band_de: f64,
    /// The steady window `[start, end]` (s).
    pub window_s: [f64; 2],
    /// Observed convergence rate (1/s) and how it was fitted.
    pub observed_rate: Option<f64>,
    /// How the rate was measured.
    pub rate_method: String,
    /// Samples where (4.4) is violated (must be 0 when certified).
    pub violations_4_4: usize,
    /// Smallest slack of (4.4) over the run (bound minus V').
    pub min_slack_4_4: f64,
    /// Samples with `|e(t)| > E0`.
    pub violations_transient: usize,
    /// Samples above the `|e|` envelope.
    pub violations_envelope_e: usize,
    /// Samples above the `|e'|` envelope.
    pub violations_envelope_de: usize,
    /// Samples where `eta1 x^2 + eta2 y^2 <= V <= eta3 x^2 + eta4 y^2` fails.
    pub violations_sandwich: usize,
    /// Range of `V` over the steady window.
    pub v_steady: [f64; 2],
    /// Range of `V'` over the steady window.
    pub vdot_steady: [f64; 2],
    /// Ratios certificate / simulation: `r1*/band_e`, `r2*/band_de`, `rate_observed/rate*`.
    pub ratios: [Option<f64>; 3],
    /// Every stated bound against the simulation (docs/theory.md §15).
    pub checks: Vec<BoundCheck>,
}

impl Evidence {
    /// The checks that the simulation breaks.
    pub fn violations(&self) -> impl Iterator<Item = &BoundCheck> {
        self.checks
            .iter()
            .filter(|c| c.verdict == Verdict::Violated)
    }
}

/// What a certificate states, for [`check_run`] to check.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stated<'a> {
    /// The tracking certificate.
    pub bounds: Option<&'a Bounds>,
    /// Its bounds for the scenario's initial state.
    pub initial: Option<&'a InitialBounds>,
    /// Tightened ultimate bounds.
    pub tightenings: &'a [crate::certificate::Tightening],
    /// Set-point result: the exponential estimates `(E, rate)`.
    pub set_point_rates: &'a [(f64, f64)],
    /// Set-point result: the function that must not increase (`V1` of Takegaki-Arimoto or `V2` of desired gravity).
    pub set_point: Option<SetPointFunction>,
}

/// The non-increasing function of a set-point result (docs/theory.md 9.1, 9.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetPointFunction {
    /// `V1 = e'Kp e / 2 + q''M q' / 2`.
    TakegakiArimoto,
    /// `V2 = q''M q' / 2 + e'Kp e / 2 + U(q) - U(q_d) - G(q_d)'e`.
    DesiredGravity,
}

/// Per-sample series for figures: `(t, |e|, |e'|, V, V', bound on V')`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Times (s).
    pub t: Vec<f64>,
    /// `|e|` (rad).
    pub e: Vec<f64>,
    /// `|e'|` (rad/s).
    pub de: Vec<f64>,
    /// `V`.
    pub v: Vec<f64>,
    /// `V'` by (4.2).
    pub vdot: Vec<f64>,
    /// The right-hand side of (4.4).
    pub vdot_bound: Vec<f64>,
}

/// Least-squares slope of `ln d` against `t`, over the samples where `lo <= d <= hi`, taken between the last sample
/// above `hi` and the first below `lo`. Returns the decay rate `-slope` (1/s).
pub fn fit_decay(t: &[f64], d: &[f64], lo: f64, hi: f64) -> Option<f64> {
    let start = d.iter().rposition(|&x| x > hi).map_or(0, |i| i + 1);
    let end = d[start..]
        .iter()
        .position(|&x| x < lo)
        .map_or(d.len(), |i| start + i);
    if end < start + 10 {
        return None;
    }
    let n = (end - start) as f64;
    let (mut st, mut sy, mut stt, mut sty) = (0.0, 0.0, 0.0, 0.0);
    for i in start..end {
        let y = d[i].max(f64::MIN_POSITIVE).ln();
        st += t[i];
        sy += y;
        stt += t[i] * t[i];
        sty += t[i] * y;
    }
    let slope = (n * sty - st * sy) / (n * stt - st * st);
    Some(-slope)
}

/// Checks a run against the certificate.
///
/// `traj` is the run from the scenario's initial state; `other` (optional) a second run of the same loop started
/// on the reference itself (`e = 0`, `e' = 0`, so `V0 = 0` and `E0 = E*`), used for the ultimate bounds and the
/// rate of a tracking task; `steady_from` is where the steady window starts (s); `period` the reference's period,
/// the window of the ultimate-bound checks (default a tenth of the horizon).
#[allow(clippy::too_many_arguments)]
pub fn check_run<const N: usize, D: Dynamics<N>>(
    model: &D,
    gains: &Gains<N>,
    reference: &dyn Reference<N>,
    knobs: &Knobs,
    stated: &Stated,
    traj: &Trajectory,
    other: Option<&Trajectory>,
    steady_from: f64,
    desired_gravity: bool,
) -> (Evidence, Series) {
    let (bounds, initial) = (stated.bounds, stated.initial);
    let mut ws = model.workspace();
    let mut s = Series::default();
    let (mut viol44, mut min_slack) = (0usize, f64::INFINITY);
    let (mut vt, mut ve, mut vde, mut vsand) = (0usize, 0usize, 0usize, 0usize);
    let (mut band_e, mut band_de) = (0.0f64, 0.0f64);
    let (mut v_lo, mut v_hi, mut vd_lo, mut vd_hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let mut sandwich_slack = Vec::with_capacity(traj.len());
    let mut set_point_fn = Vec::new();
    for i in 0..traj.len() {
        let t = traj.t[i];
        let q = VecN::<N>::from_column_slice(traj.q_at(i));
        let v = VecN::<N>::from_column_slice(traj.v_at(i));
        let r = reference.sample(t);
        let qd = VecN::<N>::from_column_slice(traj.q_ref_at(i));
        let vd = VecN::<N>::from_column_slice(traj.v_ref_at(i));
        let vdot = lyapunov_rate(
            model,
            &mut ws,
            gains,
            knobs.alpha,
            &q,
            &v,
            &qd,
            &vd,
            &r.a,
            desired_gravity,
        );
        let (x, y) = ((q - qd).norm(), (v - vd).norm());
        let lyap = traj.lyapunov[i];
        let bound = bounds.map_or(f64::NAN, |b| {
            -(1.0 - knobs.theta) * b.a1 * x * x / (knobs.alpha + x)
                - (1.0 - knobs.theta) * b.a2 * y * y
                + b.epsilon
        });
        if let Some(b) = bounds {
            let slack = bound - vdot;
            min_slack = min_slack.min(slack);
            // Relative round-off allowance on the two sides.
            if slack < -1e-9 * (vdot.abs() + bound.abs() + 1.0) {
                viol44 += 1;
            }
            let tol = 1e-9 * (lyap.abs() + 1.0);
            let (lower, upper) = (
                b.eta1 * x * x + b.eta2 * y * y,
                b.eta3 * x * x + b.eta4 * y * y,
            );
            if lyap < lower - tol || lyap > upper + tol {
                vsand += 1;
            }
            sandwich_slack.push((t, lower, upper, lyap));
        }
        if let Some(ib) = initial {
            let tol = 1e-9 * (1.0 + x);
            if x > ib.e0 + tol {
                vt += 1;
            }
            if x > ib.e_envelope(t) + tol {
                ve += 1;
            }
            if y > ib.de_envelope(t) + 1e-9 * (1.0 + y) {
                vde += 1;
            }
        }
        if let Some(kind) = stated.set_point {
            let e = q - qd;
            let mut w = 0.5 * e.dot(&(gains.kp * e)) + model.kinetic_energy(&mut ws, &q, &v);
            if kind == SetPointFunction::DesiredGravity {
                w += model.potential_energy(&mut ws, &q)
                    - model.potential_energy(&mut ws, &qd)
                    - model.gravity(&mut ws, &qd).dot(&e);
            }
            set_point_fn.push(w);
        }
        if t >= steady_from {
            band_e = band_e.max(x);
            band_de = band_de.max(y);
            v_lo = v_lo.min(lyap);
            v_hi = v_hi.max(lyap);
            vd_lo = vd_lo.min(vdot);
            vd_hi = vd_hi.max(vdot);
        }
        s.t.push(t);
        s.e.push(x);
        s.de.push(y);
        s.v.push(lyap);
        s.vdot.push(vdot);
        s.vdot_bound.push(bound);
    }
    let (observed_rate, rate_method) = observed_rate(reference, traj, other, &s);
    let ratios = [
        bounds.map(|b| b.r1 / band_e),
        bounds.map(|b| b.r2 / band_de),
        bounds.and_then(|b| observed_rate.map(|r| r / b.rate)),
    ];
    let checks = bound_checks(stated, &s, &sandwich_slack, &set_point_fn, other, reference);
    (
        Evidence {
            samples: traj.len(),
            band_e,
            band_de,
            window_s: [steady_from, traj.t.last().copied().unwrap_or(0.0)],
            observed_rate,
            rate_method,
            violations_4_4: viol44,
            min_slack_4_4: min_slack,
            violations_transient: vt,
            violations_envelope_e: ve,
            violations_envelope_de: vde,
            violations_sandwich: vsand,
            v_steady: [v_lo, v_hi],
            vdot_steady: [vd_lo, vd_hi],
            ratios,
            checks,
        },
        s,
    )
}

/// The observed convergence rate and how it was measured: for a set point the fitted decay of ln |e| between
/// 1e-2 and 1e-7 rad; for tracking, of the distance in (q, q') between `traj` and `other` (a run started on the
/// reference); none without a second run.
fn observed_rate<const N: usize>(
    reference: &dyn Reference<N>,
    traj: &Trajectory,
    other: Option<&Trajectory>,
    s: &Series,
) -> (Option<f64>, String) {
    if reference.is_set_point() {
        (
            fit_decay(&s.t, &s.e, 1e-7, 1e-2),
            "fit of ln |e| between 1e-2 and 1e-7 rad".to_string(),
        )
    } else if let Some(o) = other {
        let d: Vec<f64> = (0..traj.len().min(o.len()))
            .map(|i| {
                (0..N)
                    .map(|j| {
                        (traj.q_at(i)[j] - o.q_at(i)[j]).powi(2)
                            + (traj.v_at(i)[j] - o.v_at(i)[j]).powi(2)
                    })
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        (
            fit_decay(&s.t[..d.len()], &d, 1e-7, 1e-2),
            "fit of the decay of the distance (q, q') to a run started on the reference (the periodic orbit), \
             between 1e-2 and 1e-7"
                .to_string(),
        )
    } else {
        (None, "no second run".to_string())
    }
}

/// One [`BoundCheck`] per stated bound (docs/theory.md §15).
fn bound_checks<const N: usize>(
    stated: &Stated,
    s: &Series,
    sandwich: &[(f64, f64, f64, f64)],
    set_point_fn: &[f64],
    other: Option<&Trajectory>,
    reference: &dyn Reference<N>,
) -> Vec<BoundCheck> {
    let mut checks = Vec::new();
    let (start, orbit_run) = ("scenario start", "orbit");
    if let Some(ib) = stated.initial {
        let rows = s.t.iter().zip(&s.e).zip(&s.de);
        checks.extend(BoundCheck::per_sample(
            "transient bound |e(t)| <= E0",
            start,
            "every sample",
            false,
            rows.clone().map(|((t, e), _)| (*t, ib.e0, *e)),
        ));
        checks.extend(BoundCheck::per_sample(
            "envelope |e(t)| <= r1(E0) + gamma1 exp(-t / (2 delta0)) (carries the certified rate)",
            start,
            "every sample",
            false,
            rows.clone().map(|((t, e), _)| (*t, ib.e_envelope(*t), *e)),
        ));
        checks.extend(BoundCheck::per_sample(
            "envelope |e'(t)| <= r2(E0) + gamma2 exp(-t / (2 delta0)) (carries the certified rate)",
            start,
            "every sample",
            false,
            rows.map(|((t, _), de)| (*t, ib.de_envelope(*t), *de)),
        ));
    }
    if stated.bounds.is_some() {
        checks.extend(BoundCheck::per_sample(
            "(4.4): V' <= -(1 - theta) a1 x^2 / (alpha + x) - (1 - theta) a2 y^2 + epsilon",
            start,
            "V' by (4.2) at every sample",
            false,
            s.t.iter()
                .zip(&s.vdot_bound)
                .zip(&s.vdot)
                .map(|((t, b), v)| (*t, *b, *v)),
        ));
        checks.extend(BoundCheck::per_sample(
            "(4.1) lower: V >= eta1 |e|^2 + eta2 |e'|^2",
            start,
            "every sample",
            true,
            sandwich.iter().map(|(t, lo, _, v)| (*t, *lo, *v)),
        ));
        checks.extend(BoundCheck::per_sample(
            "(4.1) upper: V <= eta3 |e|^2 + eta4 |e'|^2",
            start,
            "every sample",
            false,
            sandwich.iter().map(|(t, _, hi, v)| (*t, *hi, *v)),
        ));
    }
    if let Some(b) = stated.bounds {
        // Ultimate bounds, on the run from the scenario's start and on the one from the orbit.
        let end = s.t.last().copied().unwrap_or(0.0);
        let window = reference.period().unwrap_or(0.1 * end).min(0.5 * end);
        let mut ultimate: Vec<(String, f64, bool)> = vec![
            ("r1* (limsup |e|)".into(), b.r1, true),
            ("r2* (limsup |e'|)".into(), b.r2, false),
        ];
        for tg in stated.tightenings {
            if let Some(r1) = tg.r1 {
                ultimate.push((format!("{}: limsup |e|", tg.method), r1, true));
            }
            if let Some(r2) = tg.r2 {
                ultimate.push((format!("{}: limsup |e'|", tg.method), r2, false));
            }
        }
        let orbit = other.map(|o| {
            let t: Vec<f64> = o.t.clone();
            let e: Vec<f64> = (0..o.len()).map(|i| o.error_norm(i)).collect();
            let de: Vec<f64> = (0..o.len()).map(|i| o.velocity_error_norm(i)).collect();
            (t, e, de)
        });
        for (name, bound, on_e) in &ultimate {
            let x = if *on_e { &s.e } else { &s.de };
            checks.push(BoundCheck::ultimate(
                name.clone(),
                *bound,
                &s.t,
                x,
                window,
                start,
            ));
            if let Some((t, e, de)) = &orbit {
                checks.push(BoundCheck::ultimate(
                    name.clone(),
                    *bound,
                    t,
                    if *on_e { e } else { de },
                    window,
                    orbit_run,
                ));
            }
        }
        if let Some((t, e, _)) = &orbit {
            // From the orbit, V0 = 0, so E0 = E*: the transient bound is E* itself.
            checks.extend(BoundCheck::per_sample(
                "transient bound |e(t)| <= E* (V0 = 0)",
                orbit_run,
                "every sample",
                false,
                t.iter().zip(e).map(|(ti, ei)| (*ti, b.e_star, *ei)),
            ));
        }
    }
    if !set_point_fn.is_empty() {
        // The function of the LaSalle argument never increases (up to the integrator's tolerance).
        let scale = set_point_fn.iter().fold(0.0f64, |m, w| m.max(w.abs()));
        let tol = 1e-7 * scale;
        checks.extend(BoundCheck::per_sample(
            match stated.set_point {
                Some(SetPointFunction::DesiredGravity) => "V2 non-increasing (docs/theory.md 9.2)",
                _ => "V1 non-increasing (docs/theory.md 9.1)",
            },
            start,
            format!("V(t_i) <= V(t_(i-1)) + {tol:.2e} at every sample"),
            false,
            (1..set_point_fn.len()).map(|i| (s.t[i], set_point_fn[i - 1] + tol, set_point_fn[i])),
        ));
    }
    for &(e_set, rate) in stated.set_point_rates {
        // Once |e| stays within E, V decays at least like exp(-2 rate (t - t_E)).
        let Some(k) = (0..s.e.len()).find(|&k| s.e[k..].iter().all(|&x| x <= e_set)) else {
            continue;
        };
        let (t_e, v_e) = (s.t[k], s.v[k]);
        checks.extend(BoundCheck::per_sample(
            format!("exponential estimate on |e| <= {e_set}: V(t) <= V(t_E) exp(-2 {rate:.5} (t - t_E))"),
            start,
            format!("every sample after t_E = {t_e:.4} s, the last entry into |e| <= {e_set}"),
            false,
            (k..s.e.len()).map(|i| {
                let allowed = v_e * (-2.0 * rate * (s.t[i] - t_e)).exp() + 1e-12 * v_e.abs();
                (s.t[i], allowed, s.v[i])
            }),
        ));
    }
    checks
}
