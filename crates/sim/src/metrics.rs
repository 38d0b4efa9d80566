//! Metrics of a recorded run: settling times, the steady-state error band, peak errors and torques.
//!
//! Settling time for a threshold `h`: the last crossing, i.e. the time after which `max_j |e_j|` stays below `h`
//! for the rest of the run (interpolated linearly between the last sample at or above `h` and the next one; the
//! start when it is never at or above `h`) — but only when the error then stays below `h` for at least the
//! *hold* time before the run ends. Otherwise the threshold has no settling time (`None`, "never"): a band that
//! keeps touching `h` would otherwise get a "settling time" just before wherever the horizon happens to end.
//! The hold is one reference period for periodic references and `max(10 % of the horizon, 0.1 s)` otherwise
//! ([`default_hold`]); `metrics.json` reports it and the last crossing of every threshold.

use crate::trajectory::{max_abs_difference, Trajectory};
use serde::Serialize;
use std::collections::BTreeMap;

/// The settling thresholds (rad) reported by default.
pub const SETTLING_THRESHOLDS: [f64; 5] = [0.05, 0.02, 0.01, 0.001, 0.0001];

/// The default steady window: the last 60 % of the horizon.
pub const DEFAULT_STEADY_FRACTION: f64 = 0.6;

/// Metrics over the steady window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SteadyMetrics {
    /// `[start, end]` of the window (s).
    pub window_s: [f64; 2],
    /// `sqrt(mean |e|^2)` over the window (rad).
    pub rms_error_norm_rad: f64,
    /// `max |e|` over the window (rad).
    pub max_error_norm_rad: f64,
    /// `max |e_j|` per joint over the window (rad).
    pub max_abs_error_rad: Vec<f64>,
    /// `max |e'|` over the window (rad/s).
    pub max_velocity_error_norm_rad_s: f64,
    /// Largest tip distance from the reference tip over the window (m).
    pub max_cartesian_error_m: f64,
}

/// Fraction of the horizon held below a threshold, for references without a period.
pub const HOLD_FRACTION: f64 = 0.1;

/// Shortest hold (s), for references without a period.
pub const MIN_HOLD_S: f64 = 0.1;

/// The hold of the settling rule: one period of a periodic reference, else `max(10 % of the horizon, 0.1 s)`.
pub fn default_hold(period: Option<f64>, horizon: f64) -> f64 {
    match period {
        Some(p) if p > 0.0 && p.is_finite() => p,
        _ => (HOLD_FRACTION * horizon).max(MIN_HOLD_S),
    }
}

/// Metrics of a run (the keys of `metrics.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Settling time per threshold, keyed by the threshold in rad (`"0.05"`, ...): the last crossing when the error
    /// then stays below the threshold for at least `settling_hold_s`; `null` (never) otherwise.
    pub settling_time_s: BTreeMap<String, Option<f64>>,
    /// The last time `max_j |e_j|` fell below each threshold for good (s; the start when it never reached it,
    /// `null` when it is still above at the end), whether or not the hold was met.
    pub last_crossing_s: BTreeMap<String, Option<f64>>,
    /// The hold the settling rule requires (s).
    pub settling_hold_s: f64,
    /// `max |e_j|` per joint over the whole run (rad).
    pub max_abs_error_rad: Vec<f64>,
    /// The steady window.
    pub steady: SteadyMetrics,
    /// `max |tau_j|` per joint over every torque applied in the run (N m): every held sample of sampled control,
    /// every accepted integrator step of continuous control, and every recorded sample.
    pub max_abs_torque_nm: Vec<f64>,
    /// `V` at the last sample.
    pub final_lyapunov: f64,
    /// `|e|` at the last sample (rad).
    pub final_error_norm_rad: f64,
    /// Seconds each joint spent at its torque limit (zeros without saturation), over every applied torque: each
    /// held sample counts for its hold; under continuous control the limit crossings are located on the dense
    /// output.
    pub time_saturated_s: Vec<f64>,
}

/// Runs `$body` with the constant `$k` set to the joint count `$n` for the counts of real arms (1 to 7: a pass
/// compiled for its size, loops over joints unrolled), and to 0 (the count read at run time) for any other.
macro_rules! by_joint_count {
    ($n:expr, $k:ident => $body:expr) => {
        by_joint_count!(@arms $n, $k, $body, 1 2 3 4 5 6 7)
    };
    (@arms $n:expr, $k:ident, $body:expr, $($count:literal)*) => {
        match $n {
            $($count => {
                const $k: usize = $count;
                $body
            })*
            _ => {
                const $k: usize = 0;
                $body
            }
        }
    };
}

/// The last crossing of `max_j |e_j|` below `threshold` (see the module docs; no hold applied).
pub fn settling_time(traj: &Trajectory, threshold: f64) -> Option<f64> {
    let n = traj.len();
    let last_above = (0..n).rev().find(|&i| traj.max_abs_error(i) >= threshold);
    match last_above {
        None => Some(traj.t.first().copied().unwrap_or(0.0)),
        Some(i) if i + 1 == n => None,
        Some(i) => {
            let (m0, m1) = (traj.max_abs_error(i), traj.max_abs_error(i + 1));
            let frac = if m0 > m1 {
                (m0 - threshold) / (m0 - m1)
            } else {
                0.0
            };
            Some(traj.t[i] + frac * (traj.t[i + 1] - traj.t[i]))
        }
    }
}

/// [`settling_time`] (last crossings, no hold) for several thresholds in one backward pass over the samples.
pub fn settling_times(traj: &Trajectory, thresholds: &[f64]) -> Vec<Option<f64>> {
    let n = traj.len();
    let mut last_above: Vec<Option<usize>> = vec![None; thresholds.len()];
    // Going backwards, a threshold closes at the first sample at or above it, so the smaller of two closes no
    // earlier in the pass: the open thresholds are always the largest ones. With them in ascending order, a sample
    // needs one comparison, with the smallest open one. (A NaN threshold never closes, as no value is at or above
    // it; it is left out.)
    let mut order: Vec<usize> = (0..thresholds.len())
        .filter(|&k| !thresholds[k].is_nan())
        .collect();
    order.sort_by(|&a, &b| thresholds[a].total_cmp(&thresholds[b]));
    by_joint_count!(traj.n, K => close_backwards::<K>(traj, thresholds, &order, &mut last_above));
    thresholds
        .iter()
        .zip(last_above)
        .map(|(&h, last)| match last {
            None => Some(traj.t.first().copied().unwrap_or(0.0)),
            Some(i) if i + 1 == n => None,
            Some(i) => {
                let (m0, m1) = (traj.max_abs_error(i), traj.max_abs_error(i + 1));
                let frac = if m0 > m1 { (m0 - h) / (m0 - m1) } else { 0.0 };
                Some(traj.t[i] + frac * (traj.t[i + 1] - traj.t[i]))
            }
        })
        .collect()
}

/// The backward pass of [`settling_times`]: `last_above[k]`, the last sample with `max_j |e_j| >= thresholds[k]`,
/// for the thresholds `order` lists in ascending order. `K`: the joint count when known at compile time, else 0.
/// The rows of `q` and `q_d` by iterators, not `max_abs_error(i)`: no index arithmetic or bounds check per joint
/// (this pass often runs over the whole run, as a threshold first crossed in the transient is found last).
#[inline(always)]
fn close_backwards<const K: usize>(
    traj: &Trajectory,
    thresholds: &[f64],
    order: &[usize],
    last_above: &mut [Option<usize>],
) {
    let n = if K == 0 { traj.n } else { K };
    let rows = n.max(1);
    let samples = traj.q.chunks_exact(rows).zip(traj.q_ref.chunks_exact(rows));
    let mut closed = 0;
    for (i, (q, q_ref)) in samples.enumerate().take(traj.len()).rev() {
        let Some(&smallest) = order.get(closed) else {
            break;
        };
        let m = max_abs_difference(&q[..n], &q_ref[..n]);
        if m >= thresholds[smallest] {
            while let Some(&k) = order.get(closed).filter(|&&k| m >= thresholds[k]) {
                last_above[k] = Some(i);
                closed += 1;
            }
        }
    }
}

/// The order in which `compare` ranks runs: by steady rms |e|, smallest first (ties keep their order).
pub fn rank_by_steady_rms<'a>(metrics: impl IntoIterator<Item = &'a Metrics>) -> Vec<usize> {
    let rms: Vec<f64> = metrics
        .into_iter()
        .map(|m| m.steady.rms_error_norm_rad)
        .collect();
    let mut order: Vec<usize> = (0..rms.len()).collect();
    order.sort_by(|&a, &b| rms[a].total_cmp(&rms[b]));
    order
}

/// Formats a threshold the way `metrics.json` keys it (`0.05` -> `"0.05"`, `1e-4` -> `"0.0001"`).
pub fn threshold_key(h: f64) -> String {
    let s = format!("{h:.10}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The running maxima and sums of [`Metrics::compute`]'s pass over the samples.
struct Pass {
    /// `max |e_j|` per joint.
    max_abs_error: Vec<f64>,
    /// `max |tau_j|` per joint over the recorded samples.
    max_abs_torque: Vec<f64>,
    /// `max |e_j|` per joint over the steady window.
    steady_max: Vec<f64>,
    /// `sum |e|^2` over the steady window.
    sum_sq: f64,
    /// Samples in the steady window.
    count: usize,
    /// `max |e|^2` over the steady window.
    max_norm: f64,
    /// `max |e'|^2` over the steady window.
    max_vel: f64,
    /// The largest squared tip distance from the reference tip over the steady window (m^2).
    max_cart: f64,
}

impl Pass {
    fn new(n: usize) -> Self {
        Self {
            max_abs_error: vec![0.0; n],
            max_abs_torque: vec![0.0; n],
            steady_max: vec![0.0; n],
            sum_sq: 0.0,
            count: 0,
            max_norm: 0.0,
            max_vel: 0.0,
            max_cart: 0.0,
        }
    }

    /// One pass over the samples of `traj` with the steady window from `start`, rows by iterators (no index
    /// arithmetic or bounds check per joint). `K`: the joint count when it is known at compile time, 0 to read
    /// it from `traj`. The sums and maxima run in the order of `Trajectory::error_norm_squared` and the other
    /// accessors, so the values are theirs to the bit.
    #[inline(always)]
    fn run<const K: usize>(&mut self, traj: &Trajectory, start: f64) {
        let n = if K == 0 { traj.n } else { K };
        let rows = n.max(1);
        let samples = traj
            .t
            .iter()
            .zip(traj.q.chunks_exact(rows).zip(traj.q_ref.chunks_exact(rows)))
            .zip(traj.v.chunks_exact(rows).zip(traj.v_ref.chunks_exact(rows)))
            .zip(traj.tau.chunks_exact(rows))
            .zip(traj.tip.iter().zip(&traj.tip_ref));
        for ((((&t, (q, q_ref)), (v, v_ref)), tau), (tip, tip_ref)) in samples {
            let in_window = t >= start - 1e-12;
            let mut en2 = 0.0;
            let joints = self
                .max_abs_error
                .iter_mut()
                .zip(self.max_abs_torque.iter_mut())
                .zip(self.steady_max.iter_mut())
                .zip(q[..n].iter().zip(&q_ref[..n]))
                .zip(&tau[..n]);
            for ((((max_e, max_tau), steady_e), (a, b)), u) in joints {
                let e = a - b;
                let abs_e = e.abs();
                *max_e = max_e.max(abs_e);
                *max_tau = max_tau.max(u.abs());
                if in_window {
                    *steady_e = steady_e.max(abs_e);
                    en2 += e * e;
                }
            }
            if in_window {
                // Squared norms; sqrt is monotone and correctly rounded, so max(sqrt) = sqrt(max) exactly.
                self.sum_sq += en2;
                self.count += 1;
                self.max_norm = self.max_norm.max(en2);
                let ev2 = v[..n]
                    .iter()
                    .zip(&v_ref[..n])
                    .fold(0.0, |acc, (a, b)| acc + (a - b) * (a - b));
                self.max_vel = self.max_vel.max(ev2);
                let (dx, dy, dz) = (
                    tip[0] - tip_ref[0],
                    tip[1] - tip_ref[1],
                    tip[2] - tip_ref[2],
                );
                self.max_cart = self.max_cart.max(dx * dx + dy * dy + dz * dz);
            }
        }
    }
}

impl Metrics {
    /// Computes the metrics of `traj`, with the steady window the last `steady_fraction` of the horizon and the
    /// settling rule's hold `hold_s` (see the module docs and [`default_hold`]).
    ///
    /// Returns `None` for an empty trajectory.
    pub fn compute(traj: &Trajectory, steady_fraction: f64, hold_s: f64) -> Option<Self> {
        let len = traj.len();
        if len == 0 {
            return None;
        }
        let n = traj.n;
        let (t0, t1) = (traj.t[0], traj.t[len - 1]);
        let start = t1 - steady_fraction.clamp(0.0, 1.0) * (t1 - t0);
        let mut settling_time_s = BTreeMap::new();
        let mut last_crossing_s = BTreeMap::new();
        for (h, t) in SETTLING_THRESHOLDS
            .iter()
            .zip(settling_times(traj, &SETTLING_THRESHOLDS))
        {
            let held = t.filter(|&tc| t1 - tc >= hold_s * (1.0 - 1e-12));
            settling_time_s.insert(threshold_key(*h), held);
            last_crossing_s.insert(threshold_key(*h), t);
        }
        let mut acc = Pass::new(n);
        by_joint_count!(n, K => acc.run::<K>(traj, start));
        let Pass {
            max_abs_error: max_abs_error_rad,
            max_abs_torque: mut max_abs_torque_nm,
            steady_max,
            sum_sq,
            count,
            max_norm,
            max_vel,
            max_cart,
        } = acc;
        let (max_norm, max_vel, max_cart) = (max_norm.sqrt(), max_vel.sqrt(), max_cart.sqrt());
        // The engine's peaks over every applied torque (held samples, accepted steps) include the recorded ones.
        if traj.tau_peak.len() == n {
            for (m, p) in max_abs_torque_nm.iter_mut().zip(&traj.tau_peak) {
                *m = m.max(*p);
            }
        }
        let time_saturated_s = if traj.time_saturated.len() == n {
            traj.time_saturated.clone()
        } else {
            vec![0.0; n]
        };
        Some(Self {
            settling_time_s,
            last_crossing_s,
            settling_hold_s: hold_s,
            max_abs_error_rad,
            steady: SteadyMetrics {
                window_s: [start, t1],
                rms_error_norm_rad: (sum_sq / count.max(1) as f64).sqrt(),
                max_error_norm_rad: max_norm,
                max_abs_error_rad: steady_max,
                max_velocity_error_norm_rad_s: max_vel,
                max_cartesian_error_m: max_cart,
            },
            max_abs_torque_nm,
            final_lyapunov: traj.lyapunov[len - 1],
            final_error_norm_rad: traj.error_norm(len - 1),
            time_saturated_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A decaying, oscillating two-joint error with a late bump.
    fn synthetic() -> Trajectory {
        let mut tr = Trajectory::with_capacity(2, 2001);
        for i in 0..2001 {
            let t = i as f64 * 1e-3;
            let e1 = 0.3 * (-3.0 * t).exp() * (25.0 * t).cos();
            let e2 = 0.1 * (-t).exp() + if (1.5..1.52).contains(&t) { 0.04 } else { 0.0 };
            tr.t.push(t);
            tr.q.extend_from_slice(&[e1, e2]);
            tr.q_ref.extend_from_slice(&[0.0, 0.0]);
            tr.v.extend_from_slice(&[0.0, 0.0]);
            tr.v_ref.extend_from_slice(&[0.0, 0.0]);
            tr.tau.extend_from_slice(&[0.0, 0.0]);
            tr.tip.push([0.0; 3]);
            tr.tip_ref.push([0.0; 3]);
            tr.lyapunov.push(0.0);
        }
        tr
    }

    #[test]
    fn one_pass_settling_times_equal_the_single_threshold_ones() {
        let tr = synthetic();
        // 0.2995: only the first sample is above it. In any order, a NaN among them (never crossed).
        let hs = [0.5, 0.2995, 0.2, 0.05, 0.02, 0.01, 0.001, 1e-9];
        let all = settling_times(&tr, &hs);
        for (h, t) in hs.iter().zip(&all) {
            assert_eq!(*t, settling_time(&tr, *h), "threshold {h}");
        }
        assert_eq!(all[0], Some(0.0));
        assert!(all[1].is_some_and(|t| t > 0.0 && t < 1e-3), "{:?}", all[1]);
        assert_eq!(all[7], None);
        let mixed = [0.02, f64::NAN, 1e-9, 0.5, 0.001, 0.2995, -f64::NAN, 0.05];
        for (h, t) in mixed.iter().zip(settling_times(&tr, &mixed)) {
            assert_eq!(t, settling_time(&tr, *h), "threshold {h}");
        }
    }

    #[test]
    fn squared_norm_maxima_equal_the_norm_maxima() {
        let tr = synthetic();
        let m = Metrics::compute(&tr, 0.6, 0.1).unwrap();
        let start = m.steady.window_s[0];
        let max_norm = (0..tr.len())
            .filter(|&i| tr.t[i] >= start - 1e-12)
            .map(|i| tr.error_norm(i))
            .fold(0.0, f64::max);
        assert_eq!(m.steady.max_error_norm_rad, max_norm);
    }

    /// `n` joints with every recorded quantity moving.
    fn rich(n: usize) -> Trajectory {
        let mut tr = Trajectory::with_capacity(n, 3001);
        for i in 0..3001 {
            let t = i as f64 * 1e-3;
            let e = |k: f64| 0.2 * (-k * t).exp() * (7.0 * k * t).sin() + 1e-3 * (40.0 * t).cos();
            tr.t.push(t);
            for j in 0..n {
                let k = 1.0 + j as f64 * 0.7;
                tr.q.push((k * t).sin() + e(k));
                tr.q_ref.push((k * t).sin());
                tr.v.push((3.0 * k * t).cos());
                tr.v_ref.push(e(1.5 * k));
                tr.tau.push(50.0 * (5.0 * k * t).sin() - 20.0 * t);
            }
            tr.tip.push([t.cos(), t.sin(), 0.1 * e(1.0)]);
            tr.tip_ref.push([t.cos() + e(2.0), t.sin(), 0.0]);
            tr.lyapunov.push(e(1.0).abs());
        }
        tr
    }

    /// The one-pass loop of `Metrics::compute` gives what the per-sample accessors give, to the bit.
    #[test]
    fn one_pass_metrics_equal_the_accessors_bit_for_bit() {
        // A joint count with a pass compiled for it and one above them.
        for n in [3, 9] {
            check_against_accessors(&rich(n));
        }
    }

    fn check_against_accessors(tr: &Trajectory) {
        let n = tr.n;
        let m = Metrics::compute(tr, 0.6, 0.1).unwrap();
        let start = m.steady.window_s[0];
        let all: Vec<usize> = (0..tr.len()).collect();
        let window: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&i| tr.t[i] >= start - 1e-12)
            .collect();
        assert!(window.len() > 1000 && window.len() < all.len());
        let max_over =
            |ids: &[usize], f: &dyn Fn(usize) -> f64| ids.iter().map(|&i| f(i)).fold(0.0, f64::max);
        let sum_sq: f64 = window.iter().map(|&i| tr.error_norm_squared(i)).sum();
        assert_eq!(
            m.steady.rms_error_norm_rad,
            (sum_sq / window.len() as f64).sqrt()
        );
        assert_eq!(
            m.steady.max_error_norm_rad,
            max_over(&window, &|i| tr.error_norm(i))
        );
        assert_eq!(
            m.steady.max_velocity_error_norm_rad_s,
            max_over(&window, &|i| tr.velocity_error_norm(i))
        );
        assert_eq!(
            m.steady.max_cartesian_error_m,
            max_over(&window, &|i| tr.cartesian_error_squared(i).sqrt())
        );
        for j in 0..n {
            assert_eq!(
                m.max_abs_error_rad[j],
                max_over(&all, &|i| tr.error(i, j).abs())
            );
            assert_eq!(
                m.steady.max_abs_error_rad[j],
                max_over(&window, &|i| tr.error(i, j).abs())
            );
            assert_eq!(
                m.max_abs_torque_nm[j],
                max_over(&all, &|i| tr.tau_at(i)[j].abs())
            );
        }
        for h in SETTLING_THRESHOLDS {
            assert_eq!(
                m.last_crossing_s[&threshold_key(h)],
                settling_time(tr, h),
                "threshold {h}"
            );
        }
        assert_eq!(m.final_error_norm_rad, tr.error_norm(tr.len() - 1));
    }
}
