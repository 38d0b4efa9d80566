//! Sweeps: one base scenario, axes of values, and one independent run per point.
//!
//! A sweep file (TOML) names a base scenario and its axes:
//!
//! ```toml
//! name = "thesis-gains"
//! scenario = "../thesis.toml"   # relative to the sweep file, or a built-in name ("thesis")
//! seed = 1                      # sweep seed: every run's noise seed and random draws derive from it
//! samples = 1000                # random draws per grid point (only with [[random]] axes)
//! sampling = "random"           # or "latin-hypercube"
//!
//! [set]                         # fixed changes to the base scenario (a partial scenario, merged key by key)
//! "effects.sensors.counts_per_rev" = 4096
//!
//! [[grid]]                      # grid axes form a Cartesian product (first axis slowest)
//! key = "controller.kp_scale"
//! log = { from = 0.25, to = 4.0, count = 10 }   # or linear = {...}, or values = [...]
//!
//! [[random]]                    # random axes are drawn once per sample
//! key = "initial.q[0]"
//! uniform = [-0.5, 0.5]         # or normal = [mean, std], or log-uniform = [lo, hi]
//! ```
//!
//! Keys are paths into the scenario file (`section.key`, `[i]` for a list entry, 0-based), plus three scale keys
//! that multiply the scenario's gains: `controller.kp_scale`, `controller.kd_scale`, `controller.gain_scale`.
//!
//! Run ids are `0 .. total`: `id = grid_index * samples + sample`, the grid index in row-major order. A run's noise
//! seed (`effects.seed`) is a hash of the sweep seed and its id; its random draws are a hash of the sweep seed, the
//! sample index and the axis, so every grid point sees the same draws (common random numbers) and any run can be
//! rebuilt alone from the file and its id. Latin-hypercube strata are a seeded permutation per axis.

use crate::metrics::{threshold_key, Metrics, SETTLING_THRESHOLDS};
use crate::scenario::{GainSpec, Scenario, ScenarioError, BUILTIN};
use crate::trajectory::Trajectory;
use crate::SimError;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Errors of a sweep file or a sweep option.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SweepError {
    /// The file cannot be read or parsed.
    #[error("{0}")]
    Parse(String),
    /// A value is invalid; `key` names it (`grid[2].log.count`, `--shard`, ...).
    #[error("{source_name}: `{key}`: {reason}")]
    Invalid {
        /// The sweep file (or `command line`).
        source_name: String,
        /// The key.
        key: String,
        /// Why.
        reason: String,
    },
}

/// The largest number of runs one sweep may hold (ids are `u64`, but a sweep this large is a typo).
pub const MAX_RUNS: u64 = 1 << 40;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    description: String,
    scenario: String,
    #[serde(default)]
    seed: u64,
    samples: Option<u64>,
    sampling: Option<String>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    grid: Vec<GridFile>,
    #[serde(default)]
    random: Vec<RandomFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RangeFile {
    from: f64,
    to: f64,
    count: usize,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    key: String,
    values: Option<Vec<toml::Value>>,
    linear: Option<RangeFile>,
    log: Option<RangeFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
struct RandomFile {
    key: String,
    uniform: Option<[f64; 2]>,
    normal: Option<[f64; 2]>,
    log_uniform: Option<[f64; 2]>,
}

/// One step of a key path.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Seg {
    Key(String),
    Index(usize),
}

/// A parsed key path (`effects.sensors.q_noise_std`, `initial.q[1]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct KeyPath {
    text: String,
    segs: Vec<Seg>,
}

/// Gain-scale keys, applied after the scenario is parsed.
const SCALE_KEYS: [&str; 3] = ["kp_scale", "kd_scale", "gain_scale"];

impl KeyPath {
    /// Parses `a.b[2].c`.
    ///
    /// # Errors
    /// A message when a segment is empty or an index is not a number.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut segs = Vec::new();
        for part in text.split('.') {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            if name.is_empty() {
                return Err(format!("`{text}` has an empty key segment"));
            }
            segs.push(Seg::Key(name.to_string()));
            while !rest.is_empty() {
                let close = rest
                    .find(']')
                    .filter(|_| rest.starts_with('['))
                    .ok_or_else(|| format!("`{text}`: expected `[index]` after `{name}`"))?;
                let idx: usize = rest[1..close]
                    .trim()
                    .parse()
                    .map_err(|_| format!("`{text}`: `{}` is not an index", &rest[1..close]))?;
                segs.push(Seg::Index(idx));
                rest = &rest[close + 1..];
            }
        }
        Ok(Self {
            text: text.to_string(),
            segs,
        })
    }

    /// The path as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    fn scale_key(&self) -> Option<&'static str> {
        match self.segs.as_slice() {
            [Seg::Key(c), Seg::Key(k)] if c == "controller" => {
                SCALE_KEYS.iter().copied().find(|s| *s == k.as_str())
            }
            _ => None,
        }
    }

    /// Sets the value at this path in `root`, creating tables and extending lists (with zeros) as needed.
    fn set(&self, root: &mut toml::Table, value: toml::Value) -> Result<(), String> {
        let (first, rest) = match self.segs.split_first() {
            Some((Seg::Key(k), rest)) => (k, rest),
            _ => return Err(format!("`{}` must start with a key", self.text)),
        };
        if rest.is_empty() {
            root.insert(first.clone(), value);
            return Ok(());
        }
        let slot = root
            .entry(first.clone())
            .or_insert_with(|| empty_for(&rest[0]));
        set_in(slot, rest, value, &self.text, first)
    }
}

fn empty_for(next: &Seg) -> toml::Value {
    match next {
        Seg::Key(_) => toml::Value::Table(toml::Table::new()),
        Seg::Index(_) => toml::Value::Array(Vec::new()),
    }
}

fn set_in(
    slot: &mut toml::Value,
    segs: &[Seg],
    value: toml::Value,
    text: &str,
    parent: &str,
) -> Result<(), String> {
    let (seg, rest) = segs.split_first().expect("set_in gets a non-empty path");
    let child: &mut toml::Value = match (seg, slot) {
        (Seg::Key(k), toml::Value::Table(t)) => {
            if rest.is_empty() {
                t.insert(k.clone(), value);
                return Ok(());
            }
            t.entry(k.clone()).or_insert_with(|| empty_for(&rest[0]))
        }
        (Seg::Index(i), toml::Value::Array(a)) => {
            while a.len() <= *i {
                a.push(toml::Value::Float(0.0));
            }
            if rest.is_empty() {
                a[*i] = value;
                return Ok(());
            }
            if !(a[*i].is_table() || a[*i].is_array()) {
                a[*i] = empty_for(&rest[0]);
            }
            &mut a[*i]
        }
        (Seg::Key(k), other) => {
            return Err(format!(
                "`{text}`: `{parent}` is a {}, not a table, so it has no key `{k}`",
                other.type_str()
            ))
        }
        (Seg::Index(i), other) => {
            return Err(format!(
                "`{text}`: `{parent}` is a {}, not a list, so it has no entry [{i}]",
                other.type_str()
            ))
        }
    };
    let name = match seg {
        Seg::Key(k) => k.clone(),
        Seg::Index(i) => format!("{parent}[{i}]"),
    };
    set_in(child, rest, value, text, &name)
}

/// Merges `patch` into `base`: tables merge key by key (a key may be a whole path, `"a.b[1]"`), anything else
/// replaces.
fn merge(base: &mut toml::Table, patch: &toml::Table) -> Result<(), String> {
    for (k, v) in patch {
        let is_path = k.contains('.') || k.contains('[');
        match (v, base.get_mut(k)) {
            (toml::Value::Table(p), Some(toml::Value::Table(b))) if !is_path => merge(b, p)?,
            _ => KeyPath::parse(k)?.set(base, v.clone())?,
        }
    }
    Ok(())
}

/// How a random axis draws its value from `u` uniform in (0, 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distribution {
    /// Uniform on `[lo, hi]`.
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Normal with this mean and standard deviation.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        std: f64,
    },
    /// `exp` of a uniform on `[ln lo, ln hi]`.
    LogUniform {
        /// Lower bound (> 0).
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
}

impl Distribution {
    /// The value at quantile `u` in (0, 1).
    pub fn quantile(&self, u: f64) -> f64 {
        match *self {
            Distribution::Uniform { lo, hi } => lo + u * (hi - lo),
            Distribution::Normal { mean, std } => mean + std * normal_quantile(u),
            Distribution::LogUniform { lo, hi } => (lo.ln() + u * (hi.ln() - lo.ln())).exp(),
        }
    }
}

/// The standard normal quantile `Phi^-1(u)`, `u` in (0, 1): Acklam's rational approximation (relative error below
/// 1.15e-9, ample for drawing samples).
pub fn normal_quantile(u: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const LOW: f64 = 0.02425;
    if u < LOW {
        let q = (-2.0 * u.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if u <= 1.0 - LOW {
        let q = u - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - u).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// How random axes are sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampling {
    /// Independent uniform quantiles per sample and axis.
    Random,
    /// Latin hypercube: each axis's `samples` strata are used once each, in a seeded random order.
    LatinHypercube,
}

/// One grid axis.
#[derive(Debug, Clone)]
pub struct GridAxis {
    /// The scenario key.
    pub key: KeyPath,
    /// Its values, in order.
    pub values: Vec<toml::Value>,
}

/// One random axis.
#[derive(Debug, Clone)]
pub struct RandomAxis {
    /// The scenario key.
    pub key: KeyPath,
    /// Its distribution.
    pub dist: Distribution,
}

/// A validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// Name (default: the file stem).
    pub name: String,
    /// One line of description.
    pub description: String,
    /// Where the sweep came from (file name).
    pub source: String,
    /// The sweep seed.
    pub seed: u64,
    /// Random draws per grid point (1 without random axes).
    pub samples: u64,
    /// How random axes are sampled.
    pub sampling: Sampling,
    /// Grid axes (first = slowest).
    pub grid: Vec<GridAxis>,
    /// Random axes.
    pub random: Vec<RandomAxis>,
    /// Joint count of the base scenario (every run must keep it).
    pub dof: usize,
    base: toml::Table,
    base_dir: Option<PathBuf>,
    lhs: Vec<Vec<u32>>,
    fingerprint: u64,
    seed_is_an_axis: bool,
}

/// The first output of SplitMix64 seeded with `z`: a bijective 64-bit mix.
fn mix(z: u64) -> u64 {
    armctl_dynamics::sampling::SplitMix64::new(z).next_u64()
}

fn hash3(a: u64, b: u64, c: u64) -> u64 {
    mix(mix(mix(a) ^ b) ^ c)
}

/// Uniform in the open interval (0, 1) from 64 random bits.
fn open_unit(bits: u64) -> f64 {
    ((bits >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

/// Domain tags of the hashes.
const TAG_SEED: u64 = 0x5EED;
const TAG_DRAW: u64 = 0xD4A3;
const TAG_LHS: u64 = 0x1A75;

/// One point of the sweep: its id and the values of every axis (grid axes first).
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Run id.
    pub id: u64,
    /// Axis values, in [`Sweep::param_names`] order.
    pub values: Vec<toml::Value>,
    /// The run's noise seed (`effects.seed`).
    pub seed: u64,
}

/// Run `id` of a sweep with grid axes of `sizes` (first slowest) and `samples` draws per grid point: its grid
/// indices (row-major) and its sample index.
pub fn split_id(id: u64, samples: u64, sizes: &[usize]) -> (Vec<usize>, u64) {
    let sample = id % samples;
    let mut g = id / samples;
    let mut idx = vec![0; sizes.len()];
    for (a, &n) in sizes.iter().enumerate().rev() {
        let n = n as u64;
        idx[a] = (g % n) as usize;
        g /= n;
    }
    (idx, sample)
}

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

/// `--shard K/N`: runs with `id % N == K - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K, from 1 to `count`.
    pub index: u64,
    /// N.
    pub count: u64,
}

impl Shard {
    /// The whole sweep (`1/1`).
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Parses `K/N` with `1 <= K <= N`.
    ///
    /// # Errors
    /// [`SweepError::Invalid`] naming `--shard`.
    pub fn parse(text: &str) -> Result<Self, SweepError> {
        let bad = |reason: String| SweepError::Invalid {
            source_name: "command line".into(),
            key: "--shard".into(),
            reason,
        };
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| bad(format!("`{text}` is not of the form K/N (e.g. 2/8)")))?;
        let k: u64 = k
            .trim()
            .parse()
            .map_err(|_| bad(format!("`{k}` in `{text}` is not a whole number")))?;
        let n: u64 = n
            .trim()
            .parse()
            .map_err(|_| bad(format!("`{n}` in `{text}` is not a whole number")))?;
        if n == 0 {
            return Err(bad(format!(
                "`{text}`: the shard count N must be at least 1"
            )));
        }
        if k == 0 || k > n {
            return Err(bad(format!(
                "`{text}`: the shard index K must be between 1 and {n} (shards are numbered from 1)"
            )));
        }
        Ok(Self { index: k, count: n })
    }

    /// Whether run `id` belongs to this shard.
    pub fn contains(&self, id: u64) -> bool {
        id % self.count == self.index - 1
    }

    /// Runs of this shard among `total`.
    pub fn len(&self, total: u64) -> u64 {
        let r = self.index - 1;
        if total <= r {
            0
        } else {
            (total - 1 - r) / self.count + 1
        }
    }

    /// Whether this shard holds no run of `total`.
    pub fn is_empty(&self, total: u64) -> bool {
        self.len(total) == 0
    }

    /// The ids of this shard among `total`, ascending.
    pub fn ids(&self, total: u64) -> impl Iterator<Item = u64> {
        (self.index - 1..total).step_by(self.count as usize)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

fn num_value(x: f64) -> toml::Value {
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
    /// Reads a sweep file; its `scenario` resolves against the file's folder, else names a built-in scenario.
    ///
    /// # Errors
    /// [`SweepError`] naming the file and the key.
    pub fn from_file(path: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SweepError::Parse(format!("cannot read `{}`: {e}", path.display())))?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        Self::from_toml(&text, &path.display().to_string(), path.parent(), &stem)
    }

    /// Parses a sweep; `dir` is the folder relative scenario paths resolve against, `default_name` the name when
    /// the file gives none.
    ///
    /// # Errors
    /// [`SweepError`] naming `source` and the key.
    pub fn from_toml(
        text: &str,
        source: &str,
        dir: Option<&Path>,
        default_name: &str,
    ) -> Result<Self, SweepError> {
        let file: SweepFile =
            toml::from_str(text).map_err(|e| SweepError::Parse(format!("{source}: {e}")))?;
        let bad = |key: String, reason: String| SweepError::Invalid {
            source_name: source.to_string(),
            key,
            reason,
        };
        // The base scenario.
        let candidate = dir
            .map(|d| d.join(&file.scenario))
            .unwrap_or_else(|| PathBuf::from(&file.scenario));
        let (base_text, base_dir, base_source) = if candidate.exists() {
            let t = std::fs::read_to_string(&candidate).map_err(|e| {
                bad(
                    "scenario".into(),
                    format!("cannot read `{}`: {e}", candidate.display()),
                )
            })?;
            (
                t,
                candidate.parent().map(Path::to_path_buf),
                candidate.display().to_string(),
            )
        } else if let Some((name, t)) = BUILTIN.iter().find(|(n, _)| *n == file.scenario) {
            (t.to_string(), None, format!("built-in scenario `{name}`"))
        } else {
            let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
            return Err(bad(
                "scenario".into(),
                format!(
                    "no file `{}` and no built-in scenario `{}` (built-in: {})",
                    candidate.display(),
                    file.scenario,
                    names.join(", ")
                ),
            ));
        };
        let mut base: toml::Table = toml::from_str(&base_text)
            .map_err(|e| SweepError::Parse(format!("{base_source}: {e}")))?;
        merge(&mut base, &file.set).map_err(|e| bad("set".into(), e))?;

        // Axes.
        let mut grid = Vec::new();
        for (i, g) in file.grid.iter().enumerate() {
            let key = KeyPath::parse(&g.key).map_err(|e| bad(format!("grid[{i}].key"), e))?;
            let given = [g.values.is_some(), g.linear.is_some(), g.log.is_some()];
            if given.iter().filter(|x| **x).count() != 1 {
                return Err(bad(
                    format!("grid[{i}] (`{}`)", g.key),
                    "give exactly one of `values`, `linear` or `log`".into(),
                ));
            }
            let values = if let Some(v) = &g.values {
                if v.is_empty() {
                    return Err(bad(format!("grid[{i}].values"), "the list is empty".into()));
                }
                v.clone()
            } else {
                let (r, log, name) = match (&g.linear, &g.log) {
                    (Some(r), _) => (r, false, "linear"),
                    (None, Some(r)) => (r, true, "log"),
                    _ => unreachable!("checked above"),
                };
                if r.count == 0 {
                    return Err(bad(
                        format!("grid[{i}].{name}.count"),
                        "must be at least 1 (the range is empty)".into(),
                    ));
                }
                if !r.from.is_finite() || !r.to.is_finite() {
                    return Err(bad(
                        format!("grid[{i}].{name}"),
                        "`from` and `to` must be finite numbers".into(),
                    ));
                }
                if r.count > 1 && r.from == r.to {
                    return Err(bad(
                        format!("grid[{i}].{name}"),
                        format!("`from` = `to` = {}: the range is empty", r.from),
                    ));
                }
                if log && !(r.from > 0.0 && r.to > 0.0) {
                    return Err(bad(
                        format!("grid[{i}].log"),
                        "log spacing needs `from` > 0 and `to` > 0".into(),
                    ));
                }
                (0..r.count)
                    .map(|k| {
                        let s = if r.count == 1 {
                            0.0
                        } else {
                            k as f64 / (r.count - 1) as f64
                        };
                        let x = if log {
                            (r.from.ln() + s * (r.to.ln() - r.from.ln())).exp()
                        } else {
                            r.from + s * (r.to - r.from)
                        };
                        // The end points exactly as written.
                        let x = if k == 0 {
                            r.from
                        } else if k + 1 == r.count {
                            r.to
                        } else {
                            x
                        };
                        num_value(x)
                    })
                    .collect()
            };
            grid.push(GridAxis { key, values });
        }
        let mut random = Vec::new();
        for (i, r) in file.random.iter().enumerate() {
            let key = KeyPath::parse(&r.key).map_err(|e| bad(format!("random[{i}].key"), e))?;
            let given = [r.uniform, r.normal, r.log_uniform];
            if given.iter().filter(|x| x.is_some()).count() != 1 {
                return Err(bad(
                    format!("random[{i}] (`{}`)", r.key),
                    "give exactly one of `uniform`, `normal` or `log-uniform`".into(),
                ));
            }
            let dist = if let Some([lo, hi]) = r.uniform {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(bad(
                        format!("random[{i}].uniform"),
                        format!("[{lo}, {hi}] is an empty range (need lo < hi)"),
                    ));
                }
                Distribution::Uniform { lo, hi }
            } else if let Some([mean, std]) = r.normal {
                if !(mean.is_finite() && std.is_finite() && std > 0.0) {
                    return Err(bad(
                        format!("random[{i}].normal"),
                        format!("[{mean}, {std}]: need a finite mean and std > 0"),
                    ));
                }
                Distribution::Normal { mean, std }
            } else {
                let [lo, hi] = r.log_uniform.expect("checked above");
                if !(lo > 0.0 && hi.is_finite() && lo < hi) {
                    return Err(bad(
                        format!("random[{i}].log-uniform"),
                        format!("[{lo}, {hi}]: need 0 < lo < hi"),
                    ));
                }
                Distribution::LogUniform { lo, hi }
            };
            random.push(RandomAxis { key, dist });
        }
        // No key twice.
        let mut keys: Vec<&str> = grid
            .iter()
            .map(|g| g.key.as_str())
            .chain(random.iter().map(|r| r.key.as_str()))
            .collect();
        keys.sort_unstable();
        if let Some(w) = keys.windows(2).find(|w| w[0] == w[1]) {
            return Err(bad(w[0].to_string(), "appears on two axes".into()));
        }
        let samples = match (file.samples, random.is_empty()) {
            (Some(0), _) => return Err(bad("samples".into(), "must be at least 1".into())),
            (Some(s), false) => s,
            (None, false) => {
                return Err(bad(
                    "samples".into(),
                    "random axes need `samples` (draws per grid point)".into(),
                ))
            }
            (Some(_), true) => {
                return Err(bad(
                    "samples".into(),
                    "`samples` needs at least one [[random]] axis".into(),
                ))
            }
            (None, true) => 1,
        };
        let sampling = match file.sampling.as_deref() {
            None | Some("random") => Sampling::Random,
            Some("latin-hypercube") | Some("lhs") => Sampling::LatinHypercube,
            Some(other) => {
                return Err(bad(
                    "sampling".into(),
                    format!("`{other}` is not `random` or `latin-hypercube`"),
                ))
            }
        };
        let mut total: u64 = samples;
        for g in &grid {
            total = total
                .checked_mul(g.values.len() as u64)
                .filter(|t| *t <= MAX_RUNS)
                .ok_or_else(|| bad("grid".into(), format!("more than {MAX_RUNS} runs in all")))?;
        }
        if total > MAX_RUNS {
            return Err(bad("samples".into(), format!("more than {MAX_RUNS} runs")));
        }
        if sampling == Sampling::LatinHypercube && samples > u64::from(u32::MAX) {
            return Err(bad(
                "samples".into(),
                "a Latin hypercube holds at most 2^32 - 1 samples".into(),
            ));
        }
        let lhs = if sampling == Sampling::LatinHypercube {
            (0..random.len())
                .map(|a| {
                    // Fisher-Yates with a seeded stream.
                    let mut p: Vec<u32> = (0..samples as u32).collect();
                    for i in (1..p.len()).rev() {
                        let r = hash3(file.seed ^ TAG_LHS, a as u64, i as u64);
                        let j = (r % (i as u64 + 1)) as usize;
                        p.swap(i, j);
                    }
                    p
                })
                .collect()
        } else {
            Vec::new()
        };
        let fp_text = format!(
            "{}\n{}\n{:?}\n{:?}\n{}\n{:?}\n{:?}",
            toml::to_string(&base).unwrap_or_default(),
            file.seed,
            grid.iter()
                .map(|g| (g.key.as_str().to_string(), g.values.clone()))
                .collect::<Vec<_>>(),
            random
                .iter()
                .map(|r| (r.key.as_str().to_string(), r.dist))
                .collect::<Vec<_>>(),
            samples,
            sampling,
            file.name
        );
        let seed_is_an_axis = keys.contains(&"effects.seed");
        let mut sweep = Sweep {
            name: file
                .name
                .clone()
                .unwrap_or_else(|| default_name.to_string()),
            description: file.description.clone(),
            source: source.to_string(),
            seed: file.seed,
            samples,
            sampling,
            grid,
            random,
            dof: 0,
            base,
            base_dir,
            lhs,
            fingerprint: crate::scenario::fnv1a(fp_text.as_bytes()),
            seed_is_an_axis,
        };
        // Validate: the base alone, then each axis at its first value, must build.
        let scenario = sweep
            .scenario_with(&[])
            .map_err(|e| bad("scenario".into(), e.to_string()))?;
        let setup = scenario.build().map_err(|e| {
            bad(
                "scenario".into(),
                format!("the base scenario is invalid: {e}"),
            )
        })?;
        sweep.dof = setup.dof();
        let first = sweep.point(0).expect("id 0 exists");
        for (a, name) in sweep.param_names().iter().enumerate() {
            let one = [(sweep.axis_key(a).clone(), first.values[a].clone())];
            let sc = sweep
                .scenario_with(&one)
                .map_err(|e| bad(name.clone(), e.to_string()))?;
            let s = sc.build().map_err(|e| bad(name.clone(), e.to_string()))?;
            if s.dof() != sweep.dof {
                return Err(bad(
                    name.clone(),
                    format!(
                        "changes the joint count from {} to {}; every run of a sweep must keep it",
                        sweep.dof,
                        s.dof()
                    ),
                ));
            }
        }
        Ok(sweep)
    }

    /// Number of runs.
    pub fn total(&self) -> u64 {
        self.samples
            * self
                .grid
                .iter()
                .map(|g| g.values.len() as u64)
                .product::<u64>()
    }

    /// A hash of everything that determines the runs (base scenario, axes, seed): outputs of two sweeps can be
    /// merged only when their fingerprints agree.
    pub fn fingerprint(&self) -> String {
        format!("{:016x}", self.fingerprint)
    }

    /// The axis keys, grid axes first.
    pub fn param_names(&self) -> Vec<String> {
        self.grid
            .iter()
            .map(|g| g.key.as_str().to_string())
            .chain(self.random.iter().map(|r| r.key.as_str().to_string()))
            .collect()
    }

    fn axis_key(&self, a: usize) -> &KeyPath {
        if a < self.grid.len() {
            &self.grid[a].key
        } else {
            &self.random[a - self.grid.len()].key
        }
    }

    /// The grid indices of run `id` (one per grid axis) and its sample index.
    pub fn grid_indices(&self, id: u64) -> (Vec<usize>, u64) {
        let sizes: Vec<usize> = self.grid.iter().map(|g| g.values.len()).collect();
        split_id(id, self.samples, &sizes)
    }

    /// The point of run `id`.
    ///
    /// # Errors
    /// A message when `id` is not below [`Sweep::total`].
    pub fn point(&self, id: u64) -> Result<Point, String> {
        let total = self.total();
        if id >= total {
            return Err(format!(
                "run {id} does not exist: the sweep has runs 0 to {}",
                total - 1
            ));
        }
        let (idx, sample) = self.grid_indices(id);
        let mut values: Vec<toml::Value> = self
            .grid
            .iter()
            .zip(&idx)
            .map(|(g, &i)| g.values[i].clone())
            .collect();
        for (a, r) in self.random.iter().enumerate() {
            let bits = hash3(self.seed ^ TAG_DRAW, sample, a as u64);
            let u = match self.sampling {
                Sampling::Random => open_unit(bits),
                Sampling::LatinHypercube => {
                    let stratum = f64::from(self.lhs[a][sample as usize]);
                    (stratum + open_unit(bits)) / self.samples as f64
                }
            };
            values.push(num_value(r.dist.quantile(u)));
        }
        Ok(Point {
            id,
            values,
            seed: hash3(self.seed ^ TAG_SEED, id, 0),
        })
    }

    /// The scenario of `point`.
    ///
    /// # Errors
    /// [`ScenarioError`] naming the key whose value is invalid.
    pub fn scenario(&self, point: &Point) -> Result<Scenario, ScenarioError> {
        let pairs: Vec<(KeyPath, toml::Value)> = point
            .values
            .iter()
            .enumerate()
            .map(|(a, v)| (self.axis_key(a).clone(), v.clone()))
            .collect();
        let mut sc = self.scenario_with(&pairs)?;
        if !self.seed_is_an_axis {
            sc.effects.seed = point.seed;
        }
        Ok(sc)
    }

    fn scenario_with(&self, pairs: &[(KeyPath, toml::Value)]) -> Result<Scenario, ScenarioError> {
        let mut table = self.base.clone();
        let mut scales = [1.0f64; 2];
        for (key, value) in pairs {
            if let Some(s) = key.scale_key() {
                let x = value
                    .as_float()
                    .or_else(|| value.as_integer().map(|i| i as f64))
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| ScenarioError::Invalid {
                        key: key.as_str().to_string(),
                        reason: format!("`{value}` is not a finite number"),
                    })?;
                match s {
                    "kp_scale" => scales[0] *= x,
                    "kd_scale" => scales[1] *= x,
                    _ => {
                        scales[0] *= x;
                        scales[1] *= x;
                    }
                }
                continue;
            }
            key.set(&mut table, value.clone())
                .map_err(|reason| ScenarioError::Invalid {
                    key: key.as_str().to_string(),
                    reason,
                })?;
        }
        let mut sc: Scenario =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    let keys: Vec<&str> = pairs.iter().map(|(k, _)| k.as_str()).collect();
                    ScenarioError::Parse(if keys.is_empty() {
                        format!("{}: {}", self.source, e.message())
                    } else {
                        format!("with {}: {}", keys.join(", "), e.message())
                    })
                })?;
        sc.base_dir = self.base_dir.clone();
        scale_gain(&mut sc.controller.kp, scales[0]);
        scale_gain(&mut sc.controller.kd, scales[1]);
        Ok(sc)
    }

    /// Runs `id` into the reusable `traj` buffer. Never fails: a bad point or a failed run is a record with
    /// status [`Status::Error`] or [`Status::Diverged`] and the reason.
    pub fn run(&self, id: u64, traj: &mut Trajectory) -> RunRecord {
        let point = match self.point(id) {
            Ok(p) => p,
            Err(reason) => {
                return RunRecord {
                    point: Point {
                        id,
                        values: Vec::new(),
                        seed: 0,
                    },
                    status: Status::Error,
                    reason,
                    metrics: None,
                    steps: 0,
                }
            }
        };
        let fail = |point: Point, status: Status, reason: String| RunRecord {
            point,
            status,
            reason: reason.replace(['\n', '\r'], " "),
            metrics: None,
            steps: 0,
        };
        let setup = match self
            .scenario(&point)
            .and_then(|sc| sc.build_reusing_references())
        {
            Ok(s) => s,
            Err(e) => return fail(point, Status::Error, e.to_string()),
        };
        if setup.dof() != self.dof {
            let reason = format!("joint count {} instead of {}", setup.dof(), self.dof);
            return fail(point, Status::Error, reason);
        }
        match setup.simulate_into(traj) {
            Ok(stats) => match setup.metrics_of(traj) {
                Some(m) => RunRecord {
                    point,
                    status: Status::Ok,
                    reason: String::new(),
                    metrics: Some(m),
                    steps: stats.ode.accepted,
                },
                None => fail(point, Status::Error, "no sample was recorded".into()),
            },
            Err(e @ SimError::Diverged { .. }) => fail(point, Status::Diverged, e.to_string()),
            Err(e) => fail(point, Status::Error, e.to_string()),
        }
    }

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

fn scale_gain(g: &mut GainSpec, s: f64) {
    if s == 1.0 {
        return;
    }
    match g {
        GainSpec::Diagonal(v) => v.iter_mut().for_each(|x| *x *= s),
        GainSpec::Full(rows) => rows.iter_mut().flatten().for_each(|x| *x *= s),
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

#[cfg(test)]
mod tests {
    use super::*;

    const TOL: f64 = 1e-9;

    fn sweep(extra: &str) -> Sweep {
        let text = format!("scenario = \"thesis\"\nseed = 3\n{extra}");
        Sweep::from_toml(&text, "test.toml", None, "test").unwrap()
    }

    fn err(extra: &str) -> String {
        let text = format!("scenario = \"thesis\"\n{extra}");
        Sweep::from_toml(&text, "test.toml", None, "test")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn key_paths_set_nested_values_and_list_entries() {
        let mut t: toml::Table = toml::from_str("[a]\nq = [1.0, 2.0]\n").unwrap();
        KeyPath::parse("a.q[1]")
            .unwrap()
            .set(&mut t, toml::Value::Float(5.0))
            .unwrap();
        KeyPath::parse("b.c.d")
            .unwrap()
            .set(&mut t, toml::Value::Integer(4))
            .unwrap();
        KeyPath::parse("a.r[2]")
            .unwrap()
            .set(&mut t, toml::Value::Float(7.0))
            .unwrap();
        assert_eq!(t["a"]["q"][1].as_float(), Some(5.0));
        assert_eq!(t["b"]["c"]["d"].as_integer(), Some(4));
        assert_eq!(t["a"]["r"].as_array().unwrap().len(), 3);
        let e = KeyPath::parse("a.q[0].x")
            .unwrap()
            .set(&mut t, toml::Value::Float(1.0));
        assert!(e.is_ok(), "a number entry is replaced by a table");
        assert!(KeyPath::parse("a..b").is_err());
        assert!(KeyPath::parse("a[x]").is_err());
        let e = KeyPath::parse("b.c.d.e")
            .unwrap()
            .set(&mut t, toml::Value::Float(1.0))
            .unwrap_err();
        assert!(e.contains("not a table"), "{e}");
    }

    #[test]
    fn normal_quantile_matches_reference_values() {
        // Phi^-1 at 0.5, 0.975, 0.999 and 1e-6 (values from the definition, to 12 digits).
        for (u, z) in [
            (0.5, 0.0),
            (0.975, 1.959_963_984_540_054),
            (0.999, 3.090_232_306_167_813),
            (1e-6, -4.753_424_308_822_899),
        ] {
            assert!(
                (normal_quantile(u) - z).abs() < 1e-8 * (1.0 + z.abs()),
                "{u}"
            );
        }
    }

    #[test]
    fn grids_enumerate_row_major_with_exact_end_points() {
        let s = sweep(
            "[[grid]]\nkey = \"controller.kp_scale\"\nlog = { from = 0.25, to = 4.0, count = 5 }\n\
             [[grid]]\nkey = \"controller.type\"\nvalues = [\"pd-gravity\", \"pd\"]\n",
        );
        assert_eq!(s.total(), 10);
        let v = |id: u64| s.point(id).unwrap().values;
        assert_eq!(v(0)[0].as_float(), Some(0.25));
        assert_eq!(v(9)[0].as_float(), Some(4.0));
        assert!((v(4)[0].as_float().unwrap() - 1.0).abs() < TOL);
        assert_eq!(v(1)[1].as_str(), Some("pd"));
        assert_eq!(s.grid_indices(7), (vec![3, 1], 0));
        // The scale multiplies the scenario's gains; the string axis selects the law.
        let sc = s.scenario(&s.point(9).unwrap()).unwrap();
        assert_eq!(sc.controller.kp, GainSpec::Diagonal(vec![3200.0, 2400.0]));
        assert_eq!(sc.controller.kd, GainSpec::Diagonal(vec![140.0, 120.0]));
        assert_eq!(sc.controller.law.name(), "pd");
        assert!(s.point(10).is_err());
    }

    #[test]
    fn random_draws_are_reproducible_and_latin_hypercube_fills_every_stratum() {
        let text = "samples = 10\nsampling = \"latin-hypercube\"\n\
                    [[random]]\nkey = \"initial.q[0]\"\nuniform = [-1.0, 1.0]\n\
                    [[random]]\nkey = \"initial.q[1]\"\nnormal = [0.0, 0.1]\n";
        let a = sweep(text);
        let b = sweep(text);
        let mut strata = [0usize; 10];
        for id in 0..10 {
            let (pa, pb) = (a.point(id).unwrap(), b.point(id).unwrap());
            assert_eq!(pa, pb);
            let x = pa.values[0].as_float().unwrap();
            strata[((x + 1.0) / 0.2).floor() as usize] += 1;
            let sc = a.scenario(&pa).unwrap();
            assert_eq!(sc.initial.q.as_ref().unwrap()[0], x);
            assert_eq!(sc.effects.seed, pa.seed);
        }
        assert_eq!(strata, [1; 10]);
        // Another sweep seed draws other values and seeds.
        let c = Sweep::from_toml(
            &format!("scenario = \"thesis\"\nseed = 4\n{text}"),
            "t",
            None,
            "t",
        )
        .unwrap();
        assert_ne!(a.point(0).unwrap(), c.point(0).unwrap());
        assert_ne!(a.fingerprint(), c.fingerprint());
    }

    #[test]
    fn common_random_numbers_across_grid_points() {
        let s = sweep(
            "samples = 3\n[[grid]]\nkey = \"controller.kp_scale\"\nvalues = [1.0, 2.0]\n\
             [[random]]\nkey = \"initial.q[0]\"\nuniform = [0.0, 0.1]\n",
        );
        assert_eq!(s.total(), 6);
        for k in 0..3 {
            let (p, q) = (s.point(k).unwrap(), s.point(3 + k).unwrap());
            assert_eq!(p.values[1], q.values[1]);
            assert_ne!(p.seed, q.seed);
        }
    }

    #[test]
    fn shards_partition_the_runs() {
        for total in [0u64, 1, 7, 12] {
            let mut seen = vec![0; total as usize];
            for k in 1..=3 {
                let sh = Shard::parse(&format!("{k}/3")).unwrap();
                let ids: Vec<u64> = sh.ids(total).collect();
                assert_eq!(ids.len() as u64, sh.len(total));
                for id in ids {
                    assert!(sh.contains(id));
                    seen[id as usize] += 1;
                }
            }
            assert!(seen.iter().all(|&c| c == 1));
        }
        for bad in ["0/3", "4/3", "1/0", "a/3", "3"] {
            let e = Shard::parse(bad).unwrap_err().to_string();
            assert!(e.contains("--shard"), "{e}");
        }
    }

    #[test]
    fn bad_sweeps_name_the_key() {
        let e = err("[[grid]]\nkey = \"controller.kpp\"\nvalues = [1.0]\n");
        assert!(
            e.contains("controller.kpp") && e.contains("unknown field"),
            "{e}"
        );
        let e = err(
            "[[grid]]\nkey = \"controller.kp_scale\"\nlog = { from = 1.0, to = 2.0, count = 0 }\n",
        );
        assert!(e.contains("grid[0].log.count"), "{e}");
        let e = err("[[grid]]\nkey = \"controller.kp_scale\"\nvalues = []\n");
        assert!(e.contains("grid[0].values") && e.contains("empty"), "{e}");
        let e = err("samples = 4\n[[random]]\nkey = \"initial.q[0]\"\nuniform = [1.0, 1.0]\n");
        assert!(
            e.contains("random[0].uniform") && e.contains("empty"),
            "{e}"
        );
        let e = err("[[random]]\nkey = \"initial.q[0]\"\nuniform = [0.0, 1.0]\n");
        assert!(e.contains("samples"), "{e}");
        let e = err("[[grid]]\nkey = \"initial.q[0]\"\nvalues = [0.0]\n[[grid]]\nkey = \"initial.q[0]\"\nvalues = [1.0]\n");
        assert!(e.contains("two axes"), "{e}");
        let e = err("[[grid]]\nkey = \"initial.q[2]\"\nvalues = [0.0]\n");
        assert!(e.contains("initial.q[2]"), "{e}");
        let e = err("[[grid]]\nkey = \"controller.kp_scale\"\nvalues = [\"x\"]\n");
        assert!(e.contains("controller.kp_scale"), "{e}");
        let e = Sweep::from_toml("scenario = \"nope\"\n", "t.toml", None, "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope") && e.contains("built-in"), "{e}");
        let e = Sweep::from_toml("scenario = \"thesis\"\naxes = 1\n", "t.toml", None, "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("axes"), "{e}");
    }

    #[test]
    fn reused_references_give_the_same_runs_as_fresh_builds() {
        let mut sc = Scenario::thesis();
        sc.simulation.t_end = 0.5;
        let _warm = sc.build_reusing_references().unwrap();
        let mut other = sc.clone();
        other.controller.kp = GainSpec::Diagonal(vec![1600.0, 1200.0]);
        let reused = other.build_reusing_references().unwrap().run().unwrap();
        let fresh = other.build().unwrap().run().unwrap();
        assert_eq!(reused.trajectory, fresh.trajectory);
        assert_eq!(reused.metrics, fresh.metrics);
        // The reference tip path recorded by the first run is reused by the next, exactly.
        let setup = other.build_reusing_references().unwrap();
        let mut buf = Trajectory::default();
        setup.simulate_into(&mut buf).unwrap();
        setup.simulate_into(&mut buf).unwrap();
        assert_eq!(buf, fresh.trajectory);
        // A different circle is a different reference: nothing stale is reused.
        if let crate::scenario::ReferenceSection::Circle { radius, .. } = &mut other.reference {
            *radius = 0.05;
        }
        let reused = other.build_reusing_references().unwrap().run().unwrap();
        let fresh = other.build().unwrap().run().unwrap();
        assert_eq!(reused.trajectory, fresh.trajectory);
        assert_eq!(reused.metrics, fresh.metrics);
    }

    #[test]
    fn a_run_row_has_one_field_per_column_whatever_its_status() {
        let s = sweep("[[grid]]\nkey = \"simulation.t_end\"\nvalues = [0.2, -1.0]\n");
        let mut traj = Trajectory::default();
        let cols = s.columns().len();
        let ok = s.run(0, &mut traj);
        assert_eq!(ok.status, Status::Ok);
        let bad = s.run(1, &mut traj);
        assert_eq!(bad.status, Status::Error);
        assert!(bad.reason.contains("t_end"), "{}", bad.reason);
        for r in [ok, bad] {
            let line = r.csv_line(s.dof, 1);
            let mut quoted = false;
            let n = 1 + line
                .chars()
                .filter(|c| {
                    if *c == '"' {
                        quoted = !quoted;
                    }
                    *c == ',' && !quoted
                })
                .count();
            assert_eq!(n, cols, "{line}");
        }
    }
}
