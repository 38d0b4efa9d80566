//! The results table of a sweep: its columns and one row per run.

use super::plan::Point;
use super::Sweep;
use armctl_sim::metrics::{threshold_key, Metrics, SETTLING_THRESHOLDS};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Completed; metrics are valid.
    Ok,
    /// The state left the blow-up limit or became non-finite.
    Diverged,
    /// The scenario was invalid for this point, or the run failed otherwise.
    Error,
}

impl Status {
    /// `ok`, `diverged` or `error`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Diverged => "diverged",
            Status::Error => "error",
        }
    }
}

/// The result of one run, ready for one row of the results table.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The point.
    pub point: Point,
    /// How it ended.
    pub status: Status,
    /// Why, when not ok (empty otherwise).
    pub reason: String,
    /// Metrics (when ok).
    pub metrics: Option<Metrics>,
    /// Accepted integrator steps.
    pub steps: usize,
}

pub(crate) fn num_value(x: f64) -> toml::Value {
    toml::Value::Float(x)
}

/// Formats a parameter value for the table: numbers in shortest round-trip form, strings as they are.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => fmt_f64(*x),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::String(s) => s.clone(),
        toml::Value::Boolean(b) => b.to_string(),
        other => other.to_string(),
    }
}

/// Shortest round-trip text of `x` (`inf`, `-inf`, `nan` for the special values).
pub fn fmt_f64(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    } else {
        format!("{x}")
    }
}

/// Quotes a CSV field when it holds a comma, a quote or a line break.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

impl Sweep {
    /// The header of the results table.
    pub fn columns(&self) -> Vec<String> {
        let n = self.dof;
        let mut c: Vec<String> = vec!["run_id".into(), "status".into(), "reason".into()];
        c.extend(self.param_names());
        c.push("seed".into());
        for h in SETTLING_THRESHOLDS {
            c.push(format!("settling_s_{}", threshold_key(h)));
        }
        let per = |c: &mut Vec<String>, name: &str| {
            for j in 1..=n {
                c.push(format!("{name}_{j}"));
            }
        };
        per(&mut c, "max_abs_error_rad");
        c.push("steady_rms_error_norm_rad".into());
        c.push("steady_max_error_norm_rad".into());
        per(&mut c, "steady_max_abs_error_rad");
        c.push("steady_max_velocity_error_norm_rad_s".into());
        c.push("steady_max_cartesian_error_m".into());
        per(&mut c, "max_abs_torque_nm");
        per(&mut c, "time_saturated_s");
        c.push("final_lyapunov".into());
        c.push("final_error_norm_rad".into());
        c.push("steps".into());
        c
    }
}

impl RunRecord {
    /// The row of the results table (no line break), in [`Sweep::columns`] order; metrics are empty unless ok,
    /// a settling time that never happened is `inf`.
    pub fn csv_line(&self, dof: usize, params: usize) -> String {
        let mut f: Vec<String> = Vec::with_capacity(40);
        f.push(self.point.id.to_string());
        f.push(self.status.as_str().into());
        f.push(csv_field(&self.reason));
        for a in 0..params {
            f.push(
                self.point
                    .values
                    .get(a)
                    .map(|v| csv_field(&value_text(v)))
                    .unwrap_or_default(),
            );
        }
        f.push(self.point.seed.to_string());
        let metric_cols = SETTLING_THRESHOLDS.len() + 4 * dof + 7;
        match &self.metrics {
            None => f.extend(std::iter::repeat_n(String::new(), metric_cols)),
            Some(m) => {
                for h in SETTLING_THRESHOLDS {
                    f.push(match m.settling_time_s.get(&threshold_key(h)) {
                        Some(Some(t)) => fmt_f64(*t),
                        _ => "inf".into(),
                    });
                }
                let per = |f: &mut Vec<String>, v: &[f64]| {
                    for j in 0..dof {
                        f.push(v.get(j).map(|x| fmt_f64(*x)).unwrap_or_default());
                    }
                };
                per(&mut f, &m.max_abs_error_rad);
                f.push(fmt_f64(m.steady.rms_error_norm_rad));
                f.push(fmt_f64(m.steady.max_error_norm_rad));
                per(&mut f, &m.steady.max_abs_error_rad);
                f.push(fmt_f64(m.steady.max_velocity_error_norm_rad_s));
                f.push(fmt_f64(m.steady.max_cartesian_error_m));
                per(&mut f, &m.max_abs_torque_nm);
                per(&mut f, &m.time_saturated_s);
                f.push(fmt_f64(m.final_lyapunov));
                f.push(fmt_f64(m.final_error_norm_rad));
                f.push(self.steps.to_string());
            }
        }
        f.join(",")
    }
}
