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
        let src = crate::schema::locate(&file.scenario, dir)
            .map_err(|e| bad("scenario".into(), e.to_string()))?;
        let (base_text, base_dir, base_source) = (src.text, src.dir, src.label);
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
            fingerprint: crate::fnv1a(fp_text.as_bytes()),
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
        SweepTable::new(&params, self.dof)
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
        sc.controller.kp.scale(scales[0]);
        sc.controller.kd.scale(scales[1]);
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
