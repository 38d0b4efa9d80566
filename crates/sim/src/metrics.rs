//! Metrics of a recorded run: settling times, the steady-state error band, peak errors and torques.
//!
//! Settling time for a threshold `h`: the time after which `max_j |e_j|` stays below `h` for the rest of the run,
//! interpolated linearly between the last sample at or above `h` and the next one; `0` when it never reaches `h`,
//! `None` when it is still at or above `h` at the end.

use crate::trajectory::Trajectory;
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

/// Metrics of a run (the keys of `metrics.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Settling time per threshold, keyed by the threshold in rad (`"0.05"`, ...).
    pub settling_time_s: BTreeMap<String, Option<f64>>,
    /// `max |e_j|` per joint over the whole run (rad).
    pub max_abs_error_rad: Vec<f64>,
    /// The steady window.
    pub steady: SteadyMetrics,
    /// `max |tau_j|` per joint over the whole run (N m).
    pub max_abs_torque_nm: Vec<f64>,
    /// `V` at the last sample.
    pub final_lyapunov: f64,
    /// `|e|` at the last sample (rad).
    pub final_error_norm_rad: f64,
    /// Seconds each joint spent at its torque limit (zeros without saturation).
    pub time_saturated_s: Vec<f64>,
}

/// Settling time of `max_j |e_j|` below `threshold` (see the module docs).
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

/// Formats a threshold the way `metrics.json` keys it (`0.05` -> `"0.05"`, `1e-4` -> `"0.0001"`).
pub fn threshold_key(h: f64) -> String {
    let s = format!("{h:.10}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

impl Metrics {
    /// Computes the metrics of `traj`, with the steady window the last `steady_fraction` of the horizon.
    ///
    /// Returns `None` for an empty trajectory.
    pub fn compute(traj: &Trajectory, steady_fraction: f64) -> Option<Self> {
        let len = traj.len();
        if len == 0 {
            return None;
        }
        let n = traj.n;
        let (t0, t1) = (traj.t[0], traj.t[len - 1]);
        let start = t1 - steady_fraction.clamp(0.0, 1.0) * (t1 - t0);
        let mut settling_time_s = BTreeMap::new();
        for h in SETTLING_THRESHOLDS {
            settling_time_s.insert(threshold_key(h), settling_time(traj, h));
        }
        let mut max_abs_error_rad = vec![0.0f64; n];
        let mut max_abs_torque_nm = vec![0.0f64; n];
        let mut steady_max = vec![0.0f64; n];
        let (mut sum_sq, mut count, mut max_norm, mut max_vel, mut max_cart) =
            (0.0, 0usize, 0.0f64, 0.0f64, 0.0f64);
        for i in 0..len {
            let in_window = traj.t[i] >= start - 1e-12;
            for j in 0..n {
                let e = traj.error(i, j).abs();
                max_abs_error_rad[j] = max_abs_error_rad[j].max(e);
                max_abs_torque_nm[j] = max_abs_torque_nm[j].max(traj.tau_at(i)[j].abs());
                if in_window {
                    steady_max[j] = steady_max[j].max(e);
                }
            }
            if in_window {
                let en = traj.error_norm(i);
                sum_sq += en * en;
                count += 1;
                max_norm = max_norm.max(en);
                max_vel = max_vel.max(traj.velocity_error_norm(i));
                max_cart = max_cart.max(traj.cartesian_error(i));
            }
        }
        Some(Self {
            settling_time_s,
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
            time_saturated_s: vec![0.0; n],
        })
    }
}
