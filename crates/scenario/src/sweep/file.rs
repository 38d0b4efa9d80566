//! Sweep files: parsing and validation, and the scenario of each run.

use super::keypath::{merge, KeyPath};
use super::plan::{
    hash3, open_unit, split_id, Distribution, GridAxis, Point, RandomAxis, Sampling, TAG_DRAW,
    TAG_LHS, TAG_SEED,
};
use super::table::{num_value, RunRecord, Status, SweepTable};
use super::{Sweep, SweepError, MAX_RUNS};
use crate::schema::Scenario;
use crate::{BuildCache, ScenarioError};
use armctl_sim::trajectory::Trajectory;
use armctl_sim::SimError;
use serde::Deserialize;
use std::path::Path;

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

impl Sweep {
    /// Reads a sweep file; its `scenario` resolves against the file's folder, else names a built-in scenario.
    ///
    /// # Errors
    /// [`SweepError`] naming the file and the key.
    pub fn from_file(path: &Path) -> Result<Self, SweepError> {
        let text = armctl_dynamics::read_text(path)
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
        // The base scenario, with `[set]` merged in.
        let src = crate::schema::locate(&file.scenario, dir)
            .map_err(|e| bad("scenario".into(), e.to_string()))?;
        let mut base: toml::Table = toml::from_str(&src.text)
            .map_err(|e| SweepError::Parse(format!("{}: {e}", src.label)))?;
        merge(&mut base, &file.set).map_err(|e| bad("set".into(), e))?;
        let grid = file
            .grid
            .iter()
            .enumerate()
            .map(|(i, g)| grid_axis(i, g).map_err(|(k, r)| bad(k, r)))
            .collect::<Result<Vec<_>, _>>()?;
        let random = file
            .random
            .iter()
            .enumerate()
            .map(|(i, r)| random_axis(i, r).map_err(|(k, r)| bad(k, r)))
            .collect::<Result<Vec<_>, _>>()?;
        // No two axes may set the same value: equal keys, or one inside the other.
        let keys: Vec<&KeyPath> = grid
            .iter()
            .map(|g| &g.key)
            .chain(random.iter().map(|r| &r.key))
            .collect();
        for (i, a) in keys.iter().enumerate() {
            if let Some(b) = keys[i + 1..].iter().find(|b| a.overlaps(b)) {
                return Err(bad(
                    b.as_str().to_string(),
                    format!(
                        "overlaps the axis `{}`: both would set the same value, and the table would show values \
                         that never ran",
                        a.as_str()
                    ),
                ));
            }
        }
        let (samples, sampling) =
            sample_plan(&file, !random.is_empty()).map_err(|(k, r)| bad(k, r))?;
        let mut total: u64 = samples;
        for g in &grid {
            total = total
                .checked_mul(g.values.len() as u64)
                .filter(|t| *t <= MAX_RUNS)
                .ok_or_else(|| bad("grid".into(), format!("more than {MAX_RUNS} runs in all")))?;
        }
        let lhs = if sampling == Sampling::LatinHypercube {
            latin_hypercube(file.seed, random.len(), samples)
        } else {
            Vec::new()
        };
        let files = read_files(&base, src.dir.as_deref(), &grid).map_err(|(k, r)| bad(k, r))?;
        let fp_text = format!(
            "{}\n{}\n{:?}\n{:?}\n{}\n{:?}\n{:?}{}",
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
            file.name,
            files
        );
        let seed_is_an_axis = keys.iter().any(|k| k.as_str() == "effects.seed");
        // A name from the file's stem is made safe; a name the file gives must already be.
        let name = file.name.clone().unwrap_or_else(|| {
            let safe: String = default_name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '+') {
                        c
                    } else {
                        '_'
                    }
                })
                .take(crate::schema::MAX_NAME_LEN)
                .collect();
            if safe.is_empty() {
                "sweep".into()
            } else {
                safe
            }
        });
        crate::schema::check_name(&name).map_err(|e| bad("name".into(), e))?;
        let mut sweep = Sweep {
            name,
            description: file.description.clone(),
            source: source.to_string(),
            seed: file.seed,
            samples,
            sampling,
            grid,
            random,
            dof: 0,
            base,
            base_dir: src.dir,
            lhs,
            fingerprint: crate::fnv1a(fp_text.as_bytes()),
            seed_is_an_axis,
        };
        sweep.dof = sweep.validate().map_err(|(k, r)| bad(k, r))?;
        Ok(sweep)
    }

    /// Builds the base alone, then each axis at its first value; returns the joint count every run must keep.
    fn validate(&self) -> Result<usize, (String, String)> {
        let scenario = self
            .scenario_with(&[])
            .map_err(|e| ("scenario".to_string(), e.to_string()))?;
        let dof = scenario
            .build()
            .map_err(|e| {
                (
                    "scenario".to_string(),
                    format!("the base scenario is invalid: {e}"),
                )
            })?
            .dof();
        let first = self.point(0).map_err(|e| ("scenario".to_string(), e))?;
        for (a, name) in self.param_names().iter().enumerate() {
            let one = [(self.axis_key(a).clone(), first.values[a].clone())];
            let sc = self
                .scenario_with(&one)
                .map_err(|e| (name.clone(), e.to_string()))?;
            let s = sc.build().map_err(|e| (name.clone(), e.to_string()))?;
            if s.dof() != dof {
                return Err((
                    name.clone(),
                    format!(
                        "changes the joint count from {dof} to {}; every run of a sweep must keep it",
                        s.dof()
                    ),
                ));
            }
        }
        Ok(dof)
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

    /// The results table of this sweep (its columns; one row per run).
    pub fn table(&self) -> SweepTable {
        let params: Vec<(String, bool)> = self
            .grid
            .iter()
            .map(|g| {
                let numeric = g.values.iter().all(|v| v.is_float() || v.is_integer());
                (g.key.as_str().to_string(), numeric)
            })
            .chain(
                self.random
                    .iter()
                    .map(|r| (r.key.as_str().to_string(), true)),
            )
            .collect();
        SweepTable::new(&params, self.dof, &self.fingerprint())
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
        let mut sc = super::keypath::edit(&self.base, pairs, &self.source)?;
        sc.base_dir = self.base_dir.clone();
        Ok(sc)
    }

    /// Runs `id` into the reusable `traj` buffer, building through the worker's `cache` (see [`BuildCache`]).
    /// Never fails: a bad point or a failed run is a record with status [`Status::Error`] or [`Status::Diverged`]
    /// and the reason.
    pub fn run(&self, id: u64, traj: &mut Trajectory, cache: &mut BuildCache) -> RunRecord {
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
        let setup = match self.scenario(&point).and_then(|sc| sc.build_with(cache)) {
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
}

/// The largest number of values a `linear` or `log` grid axis may hold.
pub const MAX_AXIS_VALUES: usize = 1_000_000;

/// The largest number of samples of a Latin hypercube (its strata are kept in memory, 4 bytes each per axis).
pub const MAX_LHS_SAMPLES: u64 = 10_000_000;

/// One `[[grid]]` axis; errors as `(key, reason)`.
fn grid_axis(i: usize, g: &GridFile) -> Result<GridAxis, (String, String)> {
    let key = KeyPath::parse(&g.key).map_err(|e| (format!("grid[{i}].key"), e))?;
    let given = [g.values.is_some(), g.linear.is_some(), g.log.is_some()];
    if given.iter().filter(|x| **x).count() != 1 {
        return Err((
            format!("grid[{i}] (`{}`)", g.key),
            "give exactly one of `values`, `linear` or `log`".into(),
        ));
    }
    if let Some(v) = &g.values {
        if v.is_empty() {
            return Err((format!("grid[{i}].values"), "the list is empty".into()));
        }
        return Ok(GridAxis {
            key,
            values: v.clone(),
        });
    }
    let (r, log, name) = match (&g.linear, &g.log) {
        (Some(r), _) => (r, false, "linear"),
        (None, Some(r)) => (r, true, "log"),
        _ => unreachable!("exactly one is given"),
    };
    if r.count == 0 {
        return Err((
            format!("grid[{i}].{name}.count"),
            "must be at least 1 (the range is empty)".into(),
        ));
    }
    if r.count > MAX_AXIS_VALUES {
        return Err((
            format!("grid[{i}].{name}.count"),
            format!(
                "{} values; an axis holds at most {MAX_AXIS_VALUES}",
                r.count
            ),
        ));
    }
    if !r.from.is_finite() || !r.to.is_finite() {
        return Err((
            format!("grid[{i}].{name}"),
            "`from` and `to` must be finite numbers".into(),
        ));
    }
    if r.count > 1 && r.from == r.to {
        return Err((
            format!("grid[{i}].{name}"),
            format!("`from` = `to` = {}: the range is empty", r.from),
        ));
    }
    if log && !(r.from > 0.0 && r.to > 0.0) {
        return Err((
            format!("grid[{i}].log"),
            "log spacing needs `from` > 0 and `to` > 0".into(),
        ));
    }
    let values = (0..r.count)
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
        .collect();
    Ok(GridAxis { key, values })
}

/// One `[[random]]` axis; errors as `(key, reason)`.
fn random_axis(i: usize, r: &RandomFile) -> Result<RandomAxis, (String, String)> {
    let key = KeyPath::parse(&r.key).map_err(|e| (format!("random[{i}].key"), e))?;
    let given = [r.uniform, r.normal, r.log_uniform];
    if given.iter().filter(|x| x.is_some()).count() != 1 {
        return Err((
            format!("random[{i}] (`{}`)", r.key),
            "give exactly one of `uniform`, `normal` or `log-uniform`".into(),
        ));
    }
    let dist = if let Some([lo, hi]) = r.uniform {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err((
                format!("random[{i}].uniform"),
                format!("[{lo}, {hi}] is an empty range (need lo < hi)"),
            ));
        }
        Distribution::Uniform { lo, hi }
    } else if let Some([mean, std]) = r.normal {
        if !(mean.is_finite() && std.is_finite() && std > 0.0) {
            return Err((
                format!("random[{i}].normal"),
                format!("[{mean}, {std}]: need a finite mean and std > 0"),
            ));
        }
        Distribution::Normal { mean, std }
    } else {
        let [lo, hi] = r.log_uniform.expect("exactly one is given");
        if !(lo > 0.0 && hi.is_finite() && lo < hi) {
            return Err((
                format!("random[{i}].log-uniform"),
                format!("[{lo}, {hi}]: need 0 < lo < hi"),
            ));
        }
        Distribution::LogUniform { lo, hi }
    };
    Ok(RandomAxis { key, dist })
}

/// `samples` and `sampling` of the file; errors as `(key, reason)`.
fn sample_plan(file: &SweepFile, has_random: bool) -> Result<(u64, Sampling), (String, String)> {
    let samples = match (file.samples, has_random) {
        (Some(0), _) => return Err(("samples".into(), "must be at least 1".into())),
        (Some(s), true) if s > MAX_RUNS => {
            return Err(("samples".into(), format!("more than {MAX_RUNS} runs")))
        }
        (Some(s), true) => s,
        (None, true) => {
            return Err((
                "samples".into(),
                "random axes need `samples` (draws per grid point)".into(),
            ))
        }
        (Some(_), false) => {
            return Err((
                "samples".into(),
                "`samples` needs at least one [[random]] axis".into(),
            ))
        }
        (None, false) => 1,
    };
    let sampling = match file.sampling.as_deref() {
        None | Some("random") => Sampling::Random,
        Some("latin-hypercube") | Some("lhs") => Sampling::LatinHypercube,
        Some(other) => {
            return Err((
                "sampling".into(),
                format!("`{other}` is not `random` or `latin-hypercube`"),
            ))
        }
    };
    if sampling == Sampling::LatinHypercube && samples > MAX_LHS_SAMPLES {
        return Err((
            "samples".into(),
            format!("a Latin hypercube holds at most {MAX_LHS_SAMPLES} samples (its strata are kept in memory)"),
        ));
    }
    Ok((samples, sampling))
}

/// A seeded permutation of the `samples` strata per random axis (Fisher-Yates).
fn latin_hypercube(seed: u64, axes: usize, samples: u64) -> Vec<Vec<u32>> {
    (0..axes)
        .map(|a| {
            let mut p: Vec<u32> = (0..samples as u32).collect();
            for i in (1..p.len()).rev() {
                let r = hash3(seed ^ TAG_LHS, a as u64, i as u64);
                let j = (r % (i as u64 + 1)) as usize;
                p.swap(i, j);
            }
            p
        })
        .collect()
}

/// The contents of every file the runs read (the base scenario's robot file, and each robot file a grid axis
/// names), as `path = FNV-1a` lines for the fingerprint: editing a URDF changes the sweep.
fn read_files(
    base: &toml::Table,
    dir: Option<&Path>,
    grid: &[GridAxis],
) -> Result<String, (String, String)> {
    let mut names: Vec<(String, String)> = Vec::new();
    let robot = base.get("robot").and_then(|r| r.as_table());
    for key in ["urdf", "dh"] {
        if let Some(f) = robot.and_then(|r| r.get(key)).and_then(|v| v.as_str()) {
            names.push((format!("robot.{key}"), f.to_string()));
        }
    }
    for g in grid {
        if matches!(g.key.as_str(), "robot.urdf" | "robot.dh") {
            for v in &g.values {
                if let Some(f) = v.as_str() {
                    names.push((g.key.as_str().to_string(), f.to_string()));
                }
            }
        }
    }
    let mut out = String::new();
    for (key, f) in names {
        let path = match dir {
            Some(d) if Path::new(&f).is_relative() => d.join(&f),
            _ => std::path::PathBuf::from(&f),
        };
        // A file that cannot be read is the build's error to report (naming the key); it adds nothing here.
        if let Ok(bytes) = std::fs::read(&path) {
            out.push_str(&format!(
                "\n{key} {} {:016x}",
                path.display(),
                crate::fnv1a(&bytes)
            ));
        }
    }
    Ok(out)
}
