//! Evidence next to the proof: the Lyapunov function and its derivative along a simulated run, the samples that
//! would violate the proven inequality (4.4), the transient bound and the envelopes, the simulated band and the
//! observed convergence rate. Simulation is evidence, never proof: nothing here changes a status.

use crate::certificate::{Bounds, InitialBounds, Knobs};
use armctl_control::{Gains, Reference};
use armctl_dynamics::{Dynamics, MatN, VecN};
use armctl_sim::Trajectory;
use serde::Serialize;

/// `V'` along the closed loop of PD + gravity compensation (theory.md (4.2)), exact for an exact model:
///
/// `V' = -e'Kd e' - f'Kd e' - f'Kp e + (e' + f)' rho + e'M J_f e' + e'C(q, q') f`, with
/// `rho = -M(q) q_d'' - C(q, q') q_d'`, `f = e / (alpha + |e|)`, `J_f = beta I - beta^2 e e' / |e|`.
/// With `desired_gravity`, the term `-(e' + f)' (G(q) - G(q_d))` of theory.md §9.3 is added.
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
/// `traj` is the run, `other` (optional) a second run of the same loop from another initial state, used for the
/// rate of a tracking task; `steady_from` is where the steady window starts (s).
#[allow(clippy::too_many_arguments)]
pub fn check_run<const N: usize, D: Dynamics<N>>(
    model: &D,
    gains: &Gains<N>,
    reference: &dyn Reference<N>,
    knobs: &Knobs,
    bounds: Option<&Bounds>,
    initial: Option<&InitialBounds>,
    traj: &Trajectory,
    other: Option<&Trajectory>,
    steady_from: f64,
    desired_gravity: bool,
) -> (Evidence, Series) {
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
            if lyap < b.eta1 * x * x + b.eta2 * y * y - tol
                || lyap > b.eta3 * x * x + b.eta4 * y * y + tol
            {
                vsand += 1;
            }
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
    let (observed_rate, rate_method) = if reference.is_set_point() {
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
    };
    let ratios = [
        bounds.map(|b| b.r1 / band_e),
        bounds.map(|b| b.r2 / band_de),
        bounds.and_then(|b| observed_rate.map(|r| r / b.rate)),
    ];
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
        },
        s,
    )
}
