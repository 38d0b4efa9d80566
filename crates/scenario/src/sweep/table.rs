//! The results table of a sweep: [`SweepTable`] owns its columns, writes one row per run and reads rows back.
//! Journals, the assembled `results.csv`, shard merging, the manifest, the figures and the Parquet file all go
//! through it, by column name, never by position.

use super::plan::Point;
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
    armctl_sim::format::round_trip(x)
}

/// Quotes a CSV field when it holds a comma, a quote or a line break.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Name of the run id column.
pub const RUN_ID: &str = "run_id";
/// Name of the status column.
pub const STATUS: &str = "status";
/// Name of the reason column.
pub const REASON: &str = "reason";
/// Name of the noise seed column.
pub const SEED: &str = "seed";
/// Name of the accepted-steps column.
pub const STEPS: &str = "steps";
/// Name of the per-row checksum column (the last one).
pub const CHECK: &str = "check";
/// The steady max |e| column (the metric "worst run" and the heatmaps use).
pub const STEADY_MAX_ERROR: &str = "steady_max_error_norm_rad";
/// The per-joint peak torque columns (`max_abs_torque_nm_<j>`).
pub const TORQUE_PEAK: &str = "max_abs_torque_nm";
/// The per-joint peak error columns (`max_abs_error_rad_<j>`), one per joint.
pub const ERROR_PEAK: &str = "max_abs_error_rad";

/// The settling-time column of a threshold (`settling_s_0.05`).
pub fn settling_column(threshold: f64) -> String {
    format!("settling_s_{}", threshold_key(threshold))
}

/// Per-joint metric columns, in table order: `(name, value of joint j)`.
type PerJointMetric = (&'static str, fn(&Metrics) -> &[f64]);

const PER_JOINT_A: [PerJointMetric; 1] = [(ERROR_PEAK, |m| &m.max_abs_error_rad)];
const PER_JOINT_B: [PerJointMetric; 1] =
    [("steady_max_abs_error_rad", |m| &m.steady.max_abs_error_rad)];
const PER_JOINT_C: [PerJointMetric; 2] = [
    (TORQUE_PEAK, |m| &m.max_abs_torque_nm),
    ("time_saturated_s", |m| &m.time_saturated_s),
];

/// What a column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnKind {
    /// A whole number (run id, seed, steps).
    Count,
    /// The run's status.
    Status,
    /// Free text (the reason; a grid axis of strings).
    Text,
    /// A number (`inf` for a settling time that never happened).
    Number,
}

/// The columns of a sweep's results table.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepTable {
    names: Vec<String>,
    kinds: Vec<ColumnKind>,
    params: usize,
    dof: usize,
    fingerprint: String,
}

impl SweepTable {
    /// The table of a sweep with axis keys `params` (each `true` when its values are numbers), `dof` joints and
    /// the sweep's `fingerprint`: `run_id, status, reason, <axes>, seed, settling_s_<h>..., per-joint and scalar
    /// metrics, steps, check`. `check` is a checksum of the row and the fingerprint: a row that was edited,
    /// forged or copied from another sweep does not verify.
    pub fn new(params: &[(String, bool)], dof: usize, fingerprint: &str) -> Self {
        let mut names: Vec<String> = vec![RUN_ID.into(), STATUS.into(), REASON.into()];
        let mut kinds = vec![ColumnKind::Count, ColumnKind::Status, ColumnKind::Text];
        for (p, numeric) in params {
            names.push(p.clone());
            kinds.push(if *numeric {
                ColumnKind::Number
            } else {
                ColumnKind::Text
            });
        }
        names.push(SEED.into());
        kinds.push(ColumnKind::Count);
        let mut num = |names: &mut Vec<String>, name: String| {
            names.push(name);
            kinds.push(ColumnKind::Number);
        };
        for h in SETTLING_THRESHOLDS {
            num(&mut names, settling_column(h));
        }
        let per =
            |names: &mut Vec<String>, num: &mut dyn FnMut(&mut Vec<String>, String), name: &str| {
                for j in 1..=dof {
                    num(names, format!("{name}_{j}"));
                }
            };
        for (name, _) in PER_JOINT_A {
            per(&mut names, &mut num, name);
        }
        num(&mut names, "steady_rms_error_norm_rad".into());
        num(&mut names, STEADY_MAX_ERROR.into());
        for (name, _) in PER_JOINT_B {
            per(&mut names, &mut num, name);
        }
        num(&mut names, "steady_max_velocity_error_norm_rad_s".into());
        num(&mut names, "steady_max_cartesian_error_m".into());
        for (name, _) in PER_JOINT_C {
            per(&mut names, &mut num, name);
        }
        num(&mut names, "final_lyapunov".into());
        num(&mut names, "final_error_norm_rad".into());
        names.push(STEPS.into());
        kinds.push(ColumnKind::Count);
        names.push(CHECK.into());
        kinds.push(ColumnKind::Text);
        Self {
            names,
            kinds,
            params: params.len(),
            dof,
            fingerprint: fingerprint.to_string(),
        }
    }

    /// The checksum of a row's content (every field but `check`, as written): FNV-1a over the sweep's
    /// fingerprint and the text, 16 hex digits.
    fn checksum(&self, content: &str) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in self
            .fingerprint
            .bytes()
            .chain([b'\n'])
            .chain(content.bytes())
        {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("{h:016x}")
    }

    /// The column names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The header line.
    pub fn header(&self) -> String {
        self.names.join(",")
    }

    /// The number of columns.
    pub fn width(&self) -> usize {
        self.names.len()
    }

    /// Position of the column `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// What column `k` holds.
    pub fn kind(&self, k: usize) -> ColumnKind {
        self.kinds[k]
    }

    /// The joint count the table was made for.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Positions of the axis columns.
    pub fn param_columns(&self) -> std::ops::Range<usize> {
        3..3 + self.params
    }

    /// The row of `rec` (no line break), in column order; metrics are empty unless ok, a settling time that
    /// never happened is `inf`.
    pub fn row(&self, rec: &RunRecord) -> String {
        let dof = self.dof;
        let mut f: Vec<String> = Vec::with_capacity(self.width());
        f.push(rec.point.id.to_string());
        f.push(rec.status.as_str().into());
        f.push(csv_field(&escape(&rec.reason)));
        for a in 0..self.params {
            f.push(
                rec.point
                    .values
                    .get(a)
                    .map(|v| csv_field(&escape(&value_text(v))))
                    .unwrap_or_default(),
            );
        }
        f.push(rec.point.seed.to_string());
        // Metrics and steps: all but the checksum.
        let metric_cols = self.width() - f.len() - 1;
        match &rec.metrics {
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
                for (_, get) in PER_JOINT_A {
                    per(&mut f, get(m));
                }
                f.push(fmt_f64(m.steady.rms_error_norm_rad));
                f.push(fmt_f64(m.steady.max_error_norm_rad));
                for (_, get) in PER_JOINT_B {
                    per(&mut f, get(m));
                }
                f.push(fmt_f64(m.steady.max_velocity_error_norm_rad_s));
                f.push(fmt_f64(m.steady.max_cartesian_error_m));
                for (_, get) in PER_JOINT_C {
                    per(&mut f, get(m));
                }
                f.push(fmt_f64(m.final_lyapunov));
                f.push(fmt_f64(m.final_error_norm_rad));
                f.push(rec.steps.to_string());
            }
        }
        let content = f.join(",");
        let check = self.checksum(&content);
        debug_assert_eq!(f.len() + 1, self.width());
        format!("{content},{check}")
    }

    /// The fields of one row (`line` without its line break), its checksum verified.
    ///
    /// # Errors
    /// A message when a quote is left open, the row does not have one field per column, or its checksum does not
    /// match its content and this sweep (the row was edited, corrupted, or written by another sweep).
    pub fn fields(&self, line: &str) -> Result<Vec<String>, String> {
        let f = split_csv(line).ok_or_else(|| "a quoted field is not closed".to_string())?;
        if f.len() != self.width() {
            return Err(format!(
                "{} fields instead of the {} columns of the table",
                f.len(),
                self.width()
            ));
        }
        let cut = line.rfind(',').expect("a row has several fields");
        let want = self.checksum(&line[..cut]);
        if f[f.len() - 1] != want {
            return Err(format!(
                "its checksum `{}` does not match its content (expected `{want}`): the row was edited, \
                 corrupted or copied from another sweep",
                f[f.len() - 1]
            ));
        }
        Ok(f)
    }
}

/// A text value as the table stores it: backslashes, line feeds and carriage returns escaped (`\\`, `\n`, `\r`),
/// so that every row is one line; [`unescape`] gives the value back.
pub fn escape(s: &str) -> String {
    if !s.contains(['\\', '\n', '\r']) {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            c => out.push(c),
        }
    }
    out
}

/// The value of an [`escape`]d text field.
pub fn unescape(s: &str) -> String {
    if !s.contains('\\') {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('n') => out.push('\n'),
            Some('r') => out.push('\r'),
            Some(other) => out.push(other),
            None => out.push('\\'),
        }
    }
    out
}

/// Splits one CSV line into fields (double quotes as in RFC 4180); `None` when a quote is left open.
pub fn split_csv(line: &str) -> Option<Vec<String>> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    cur.push('"');
                    chars.next();
                } else {
                    quoted = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == '"' {
            quoted = true;
        } else if c == ',' {
            out.push(std::mem::take(&mut cur));
        } else {
            cur.push(c);
        }
    }
    if quoted {
        return None;
    }
    out.push(cur);
    Some(out)
}
