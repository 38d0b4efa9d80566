//! `armctl.Scenario`, `armctl.Run` and `armctl.certify`: scenarios as the command line reads them, runs as the
//! command line writes them.

use crate::errors;
use crate::model::{from_setup, PyModel};
use armctl_analysis::certificate::Knobs;
use armctl_analysis::certify::{certify_scenario, CertifyOptions};
use armctl_report::files::{trajectory_csv, trajectory_header, trajectory_row, TipColumns};
use armctl_report::html::Kind;
use armctl_report::run_folder::{
    lock_folder, run_health, write_outputs, write_report, MetricsFile, SolverInfo, Staging,
};
use armctl_scenario::sweep::{edit, KeyPath};
use armctl_scenario::{RunOutput, Scenario, Setup};
use armctl_sim::SimError;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Python value -> TOML value (numbers, strings, booleans, lists, tuples, dicts, numpy arrays and scalars).
pub fn to_toml(key: &str, x: &Bound<'_, PyAny>) -> Result<toml::Value, String> {
    if x.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(
            x.extract().map_err(|e: PyErr| e.to_string())?,
        ));
    }
    if x.is_instance_of::<PyInt>() {
        return match x.extract::<i64>() {
            Ok(i) => Ok(toml::Value::Integer(i)),
            Err(_) => Err(format!("`{key}`: the integer {x} does not fit in 64 bits")),
        };
    }
    if x.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(
            x.extract().map_err(|e: PyErr| e.to_string())?,
        ));
    }
    if x.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(
            x.extract().map_err(|e: PyErr| e.to_string())?,
        ));
    }
    if let Ok(d) = x.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| format!("`{key}`: table keys must be strings, got {k}"))?;
            let path = if key.is_empty() {
                k.clone()
            } else {
                format!("{key}.{k}")
            };
            t.insert(k, to_toml(&path, &v)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if x.is_instance_of::<PyList>() || x.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, v) in x.try_iter().map_err(|e| e.to_string())?.enumerate() {
            let v = v.map_err(|e| e.to_string())?;
            out.push(to_toml(&format!("{key}[{i}]"), &v)?);
        }
        return Ok(toml::Value::Array(out));
    }
    // numpy arrays and scalars
    if x.hasattr("tolist").unwrap_or(false) {
        let v = x.call_method0("tolist").map_err(|e| e.to_string())?;
        if !v.is(x) {
            return to_toml(key, &v);
        }
    }
    if x.is_none() {
        return Err(format!(
            "`{key}`: None is not a value (leave the key out for its default)"
        ));
    }
    Err(format!(
        "`{key}`: cannot use a value of type `{}` in a scenario",
        x.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    ))
}

/// TOML or JSON-like data -> a Python object (through `json.loads`).
fn to_python<T: serde::Serialize>(py: Python<'_>, value: &T) -> PyResult<Py<PyAny>> {
    let text = serde_json::to_string(value)
        .map_err(|e| errors::err(py, "InternalError", e.to_string()))?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// The shorthand keyword arguments of `Scenario.with_` and the key paths they set.
const SHORTHANDS: [(&str, &str); 14] = [
    ("kp", "controller.kp"),
    ("kd", "controller.kd"),
    ("controller", "controller.type"),
    ("t_end", "simulation.t_end"),
    ("integrator", "simulation.integrator"),
    ("rtol", "simulation.rtol"),
    ("atol", "simulation.atol"),
    ("dt", "simulation.dt"),
    ("record_dt", "simulation.record_dt"),
    ("control_rate", "simulation.control_rate_hz"),
    ("effects", "effects"),
    ("reference", "reference"),
    ("robot", "robot"),
    ("name", "name"),
];

/// A scenario: robot, reference, controller and gains, initial state, integrator, effects (the schema of
/// `armctl`'s scenario files, `docs/SCENARIOS.md`-style keys). Immutable: `with_` returns an edited copy.
#[pyclass(name = "Scenario", module = "armctl", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    pub sc: Scenario,
    source: String,
}

fn scenario_err(py: Python<'_>, context: &str, e: &dyn std::error::Error) -> PyErr {
    errors::scenario(py, context, e)
}

/// Runs `f`, turning a Rust panic into `armctl.InternalError`.
pub fn guarded<T>(py: Python<'_>, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let what = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(errors::err(
                py,
                "InternalError",
                format!("armctl panicked (a bug; please report it): {what}"),
            ))
        }
    }
}

impl PyScenario {
    fn build(&self, py: Python<'_>) -> PyResult<Setup> {
        let sc = &self.sc;
        py.detach(|| sc.build())
            .map_err(|e| scenario_err(py, &format!("scenario `{}` is invalid", sc.name), &e))
    }
}

fn sim_err(py: Python<'_>, name: &str, e: SimError) -> PyErr {
    match &e {
        SimError::Diverged { t, state, .. } => errors::diverged(
            py,
            format!("scenario `{name}` failed: {e}"),
            *t,
            state.clone(),
        ),
        _ => errors::err(
            py,
            "ScenarioError",
            format!("scenario `{name}` failed: {e}"),
        ),
    }
}

#[pymethods]
impl PyScenario {
    /// `Scenario.load(path_or_name)`: a scenario file (relative paths inside it resolve against its folder), or a
    /// built-in scenario by name (`"thesis"`). Raises `ScenarioError` naming the file, line and key.
    #[staticmethod]
    fn load(py: Python<'_>, path: &str) -> PyResult<Self> {
        let sc = Scenario::load(path).map_err(|e| scenario_err(py, "", &e))?;
        Ok(Self {
            sc,
            source: path.to_string(),
        })
    }

    /// The built-in thesis scenario (the one `armctl run` runs without arguments).
    #[staticmethod]
    fn thesis() -> Self {
        Self {
            sc: Scenario::thesis(),
            source: "thesis".into(),
        }
    }

    /// `Scenario.from_toml(text, base_dir=None)`: a scenario from TOML text; relative robot paths resolve against
    /// `base_dir` (default: the current folder).
    #[staticmethod]
    #[pyo3(signature = (text, base_dir=None))]
    fn from_toml(py: Python<'_>, text: &str, base_dir: Option<PathBuf>) -> PyResult<Self> {
        let mut sc = Scenario::from_toml(text, "<toml>").map_err(|e| scenario_err(py, "", &e))?;
        sc.base_dir = base_dir;
        Ok(Self {
            sc,
            source: "<toml>".into(),
        })
    }

    /// `Scenario.from_dict(d, base_dir=None)`: a scenario from a dict of the file's tables (`{"name": ...,
    /// "robot": {...}, "controller": {...}, ...}`); numpy arrays are accepted wherever a list is.
    #[staticmethod]
    #[pyo3(signature = (d, base_dir=None))]
    fn from_dict(
        py: Python<'_>,
        d: &Bound<'_, PyDict>,
        base_dir: Option<PathBuf>,
    ) -> PyResult<Self> {
        let table = match to_toml("", d.as_any()) {
            Ok(toml::Value::Table(t)) => t,
            Ok(_) => unreachable!("a dict becomes a table"),
            Err(e) => return Err(errors::err(py, "ScenarioError", e)),
        };
        let mut sc = edit(&table, &[], "<dict>").map_err(|e| scenario_err(py, "", &e))?;
        sc.base_dir = base_dir;
        Ok(Self {
            sc,
            source: "<dict>".into(),
        })
    }

    /// The scenario's name (also its default output folder name).
    #[getter]
    fn name(&self) -> String {
        self.sc.name.clone()
    }

    /// The scenario as a dict of its tables (every default filled in), the inverse of `from_dict`.
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        // Through TOML, which leaves unset optional keys out (JSON would write them as null).
        let table = toml::Value::try_from(&self.sc)
            .map_err(|e| errors::err(py, "InternalError", e.to_string()))?;
        to_python(py, &table)
    }

    /// The scenario as TOML text (every default filled in); `armctl run` accepts it as a file.
    fn to_toml(&self, py: Python<'_>) -> PyResult<String> {
        toml::to_string(&self.sc).map_err(|e| errors::err(py, "InternalError", e.to_string()))
    }

    /// An edited copy: `scenario.with_(kp=[900, 700], controller="computed-torque", t_end=2.0,
    /// effects={"saturation": {"limits": [50, 30]}}, **{"initial.q[1]": 0.2})`. Keywords: `kp`, `kd` (a list for a
    /// diagonal, a list of rows for a full matrix), `controller`, `t_end`, `integrator`, `rtol`, `atol`, `dt`,
    /// `record_dt`, `control_rate` (Hz), `q0`, `v0` (the initial state, no longer on the reference), and the
    /// tables `effects`, `reference`, `robot` (replaced whole), `name`; any other key is a dotted key path as in
    /// sweep files (`"simulation.t_end"`, `"robot.m2"`, `"controller.kp_scale"`). Raises `ScenarioError` naming the
    /// key.
    #[pyo3(signature = (**changes))]
    fn with_(&self, py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut pairs: Vec<(KeyPath, toml::Value)> = Vec::new();
        let mut push = |path: &str, v: toml::Value| -> PyResult<()> {
            let key = KeyPath::parse(path)
                .map_err(|e| errors::err(py, "ScenarioError", format!("`{path}`: {e}")))?;
            pairs.push((key, v));
            Ok(())
        };
        if let Some(d) = changes {
            for (k, v) in d.iter() {
                let k: String = k.extract()?;
                let value = to_toml(&k, &v).map_err(|e| errors::err(py, "ScenarioError", e))?;
                match k.as_str() {
                    "q0" | "v0" => {
                        push(if k == "q0" { "initial.q" } else { "initial.v" }, value)?;
                        push("initial.on_reference", toml::Value::Boolean(false))?;
                    }
                    other => {
                        let path = SHORTHANDS
                            .iter()
                            .find(|(s, _)| *s == other)
                            .map_or(other, |(_, p)| p);
                        push(path, value)?;
                    }
                }
            }
        }
        let base = match toml::Value::try_from(&self.sc) {
            Ok(toml::Value::Table(t)) => t,
            _ => return Err(errors::err(py, "InternalError", "a scenario is a table")),
        };
        let mut sc = edit(&base, &pairs, &self.source).map_err(|e| scenario_err(py, "", &e))?;
        sc.base_dir = self.sc.base_dir.clone();
        Ok(Self {
            sc,
            source: self.source.clone(),
        })
    }

    /// Checks every key (as `armctl run` does before it runs) and returns the robot's import warnings; raises
    /// `ScenarioError` naming the key.
    fn validate(&self, py: Python<'_>) -> PyResult<Vec<String>> {
        Ok(self.build(py)?.model_warnings().to_vec())
    }

    /// The plant of this scenario as an `armctl.Model` (with the scenario's gravity and tip).
    fn model(&self, py: Python<'_>) -> PyResult<PyModel> {
        let setup = self.build(py)?;
        from_setup(&setup).map_err(|e| errors::err(py, "ModelError", e))
    }

    /// Simulates the scenario (the GIL is released meanwhile) and returns the `Run`: the same numbers, bit for
    /// bit, as `armctl run` writes for this scenario. Raises `ScenarioError` for an invalid scenario and
    /// `DivergedError` (with `t` and `state`) when the run leaves the finite numbers.
    fn run(&self, py: Python<'_>) -> PyResult<PyRun> {
        guarded(py, || {
            let mut setup = self.build(py)?;
            // A lone run: it records on a second core where one is free (the same numbers to the bit).
            setup.set_parallel_recording(true);
            let start = Instant::now();
            let out = py
                .detach(|| setup.run())
                .map_err(|e| sim_err(py, &self.sc.name, e))?;
            let wall = start.elapsed().as_secs_f64();
            Ok(PyRun {
                setup,
                out,
                wall,
                name: self.sc.name.clone(),
            })
        })
    }

    /// The certificate of this scenario; see `armctl.certify`.
    #[pyo3(signature = (simulate=false, optimize=false, scale=None, alpha=None, theta=None, mu=None, c=None, velocity_limit=None, rigor_boxes=None))]
    #[allow(clippy::too_many_arguments)]
    fn certify(
        &self,
        py: Python<'_>,
        simulate: bool,
        optimize: bool,
        scale: Option<f64>,
        alpha: Option<f64>,
        theta: Option<f64>,
        mu: Option<f64>,
        c: Option<f64>,
        velocity_limit: Option<f64>,
        rigor_boxes: Option<usize>,
    ) -> PyResult<Py<PyAny>> {
        certify(
            py,
            self,
            simulate,
            optimize,
            scale,
            alpha,
            theta,
            mu,
            c,
            velocity_limit,
            rigor_boxes,
        )
    }

    fn __repr__(&self) -> String {
        format!("armctl.Scenario({:?})", self.sc.name)
    }
}

/// `certify(scenario, simulate=False, optimize=False, scale=None, alpha=None, theta=None, mu=None, c=None,
/// velocity_limit=None, rigor_boxes=None)`: the corrected Lyapunov certificate of the scenario's gains (docs/theory.md),
/// a dict with the keys of `armctl certify --json` (`status`, `result`, `statements`, `reasons`, `certificate` with
/// the radii `r1`, `r2` ...). `simulate=True` adds the simulation evidence; `scale` multiplies both gains; the knobs
/// `alpha`, `theta`, `mu`, `c` default as on the command line. Raises `CertifyError` for knobs out of range and
/// `ScenarioError` for an invalid scenario.
#[pyfunction]
#[pyo3(signature = (scenario, simulate=false, optimize=false, scale=None, alpha=None, theta=None, mu=None, c=None, velocity_limit=None, rigor_boxes=None))]
#[allow(clippy::too_many_arguments)]
pub fn certify(
    py: Python<'_>,
    scenario: &PyScenario,
    simulate: bool,
    optimize: bool,
    scale: Option<f64>,
    alpha: Option<f64>,
    theta: Option<f64>,
    mu: Option<f64>,
    c: Option<f64>,
    velocity_limit: Option<f64>,
    rigor_boxes: Option<usize>,
) -> PyResult<Py<PyAny>> {
    guarded(py, || {
        let mut sc = scenario.sc.clone();
        if let Some(s) = scale {
            if !(s > 0.0 && s.is_finite()) {
                return Err(errors::err(
                    py,
                    "CertifyError",
                    format!("`scale` must be positive, got {s}"),
                ));
            }
            sc.controller.scale_gains(s);
        }
        let knobs =
            Knobs::checked(alpha, theta, mu, c).map_err(|e| errors::err(py, "CertifyError", e))?;
        let defaults = CertifyOptions::default();
        if let Some(n) = rigor_boxes {
            armctl_analysis::rigorous::check_budget(n)
                .map_err(|e| errors::err(py, "CertifyError", format!("`rigor_boxes`: {e}")))?;
        }
        let opts = CertifyOptions {
            knobs,
            optimize,
            simulate,
            velocity_limit,
            rigor: armctl_analysis::rigorous::RigorOptions {
                max_boxes: rigor_boxes.unwrap_or(defaults.rigor.max_boxes),
                ..Default::default()
            },
            ..defaults
        };
        let report = py
            .detach(|| certify_scenario(&sc, &opts))
            .map_err(|e| scenario_err(py, &format!("scenario `{}`", sc.name), &e))?;
        to_python(py, &report)
    })
}

/// A finished run: its samples as numpy arrays (one row per recorded sample), its metrics, and the files
/// `armctl run` writes.
#[pyclass(name = "Run", module = "armctl", frozen)]
pub struct PyRun {
    setup: Setup,
    out: RunOutput,
    wall: f64,
    name: String,
}

impl PyRun {
    fn cols<'py>(&self, py: Python<'py>, data: &[f64]) -> PyResult<Bound<'py, PyAny>> {
        let n = self.out.trajectory.n;
        let rows = self.out.trajectory.len();
        Ok(PyArray1::from_slice(py, data)
            .reshape([rows, n])?
            .into_any())
    }

    fn diff<'py>(&self, py: Python<'py>, a: &[f64], b: &[f64]) -> PyResult<Bound<'py, PyAny>> {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        self.cols(py, &d)
    }

    fn points<'py>(&self, py: Python<'py>, p: &[[f64; 3]]) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = p.iter().flatten().copied().collect();
        Ok(PyArray1::from_vec(py, flat)
            .reshape([p.len(), 3])?
            .into_any())
    }

    fn metrics_file(&self) -> MetricsFile<'_> {
        MetricsFile {
            metrics: &self.out.metrics,
            run: &self.out.info,
            solver: SolverInfo::new(&self.out.stats, &self.out.info.integrator, self.wall),
            health: run_health(&self.setup, &self.out),
        }
    }

    fn tip_columns(&self) -> TipColumns {
        if self.setup.planar2().is_some() {
            TipColumns::PlanarYz
        } else {
            TipColumns::Spatial
        }
    }
}

#[pymethods]
impl PyRun {
    /// Sample times `(N,)` (s).
    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.out.trajectory.t)
    }

    /// Joint positions `q` `(N, nv)` (rad or m).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cols(py, &self.out.trajectory.q)
    }

    /// Desired positions `q_d` `(N, nv)`.
    #[getter]
    fn qd<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cols(py, &self.out.trajectory.q_ref)
    }

    /// Joint velocities `q'` `(N, nv)`.
    #[getter]
    fn v<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cols(py, &self.out.trajectory.v)
    }

    /// Joint velocities `q'` `(N, nv)` under `trajectory.csv`'s name (`dq`); the same as `v`.
    #[getter]
    fn dq<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cols(py, &self.out.trajectory.v)
    }

    /// Desired velocities `q_d'` `(N, nv)` under `trajectory.csv`'s name (`dqd`); the same as `vd`.
    #[getter]
    fn dqd<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cols(py, &self.out.trajectory.v_ref)
    }

    /// Desired velocities `q_d'` `(N, nv)`.
    #[getter]
    fn vd<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cols(py, &self.out.trajectory.v_ref)
    }

    /// Tracking error `e = q - q_d` `(N, nv)`.
    #[getter]
    fn e<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = &self.out.trajectory;
        self.diff(py, &t.q, &t.q_ref)
    }

    /// Velocity error `e' = q' - q_d'` `(N, nv)`.
    #[getter]
    fn de<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let t = &self.out.trajectory;
        self.diff(py, &t.v, &t.v_ref)
    }

    /// Applied joint torques `(N, nv)` (N m or N).
    #[getter]
    fn tau<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.cols(py, &self.out.trajectory.tau)
    }

    /// Tip position in the world `(N, 3)` (m).
    #[getter]
    fn tip<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.points(py, &self.out.trajectory.tip)
    }

    /// Tip position of the reference configuration `FK(q_d)` `(N, 3)` (m).
    #[getter]
    fn tip_ref<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.points(py, &self.out.trajectory.tip_ref)
    }

    /// The Lyapunov function `V` of the run (docs/theory.md, with the run's `alpha`) `(N,)`.
    #[getter(V)]
    fn lyapunov<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.out.trajectory.lyapunov)
    }

    /// The content of `metrics.json` as a dict (settling times, steady window, peaks, `run`, `solver`, `health`).
    #[getter]
    fn metrics(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        to_python(py, &self.metrics_file())
    }

    /// What looks wrong with the run (not tracking, growing error, torques over the effort limits), one sentence
    /// each; empty when nothing does. The command line prints these as warnings.
    #[getter]
    fn health(&self) -> Vec<String> {
        run_health(&self.setup, &self.out)
    }

    /// The simulation's wall time (s).
    #[getter]
    fn wall_time_s(&self) -> f64 {
        self.wall
    }

    /// `trajectory.csv` as `armctl run` writes it (text).
    fn csv(&self, py: Python<'_>) -> PyResult<String> {
        trajectory_csv(
            &self.out.trajectory,
            self.tip_columns(),
            Path::new("trajectory.csv"),
        )
        .map_err(|e| errors::err(py, "OutputError", e.to_string()))
    }

    /// The samples as a pandas DataFrame with the columns (names and order) of `trajectory.csv`: `t`, `q1..`,
    /// `qd1..`, `dq1..`, `dqd1..`, `e1..`, `de1..`, `tau1..`, the tip and its reference (`y, z, yd, zd` for the
    /// planar arm, else `x, y, z, xd, yd, zd`), `V`. Needs pandas.
    fn to_pandas(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let pd = py.import("pandas").map_err(|_| {
            errors::err(
                py,
                "ArmctlError",
                "Run.to_pandas needs pandas (pip install pandas)",
            )
        })?;
        let tip = self.tip_columns();
        let header = trajectory_header(self.out.trajectory.n, tip);
        let names: Vec<&str> = header.split(',').collect();
        let t = &self.out.trajectory;
        let mut data = Vec::with_capacity(t.len() * names.len());
        for i in 0..t.len() {
            trajectory_row(t, tip, i, &mut data);
        }
        let matrix = PyArray1::from_vec(py, data).reshape([t.len(), names.len()])?;
        let kw = PyDict::new(py);
        kw.set_item("columns", names)?;
        Ok(pd.call_method("DataFrame", (matrix,), Some(&kw))?.unbind())
    }

    /// Writes the files of `armctl run` into `out` (default `out/<scenario name>`): `trajectory.csv`,
    /// `metrics.json`, the figures (unless `figures=False`) and `report.html`; returns their paths. Each file is
    /// written atomically, under the folder's lock. Raises `OutputError`.
    #[pyo3(signature = (out=None, figures=true))]
    fn write(&self, py: Python<'_>, out: Option<PathBuf>, figures: bool) -> PyResult<Vec<PathBuf>> {
        let dir = out.unwrap_or_else(|| PathBuf::from("out").join(&self.name));
        let oerr = |e: armctl_report::ReportError| errors::err(py, "OutputError", e.to_string());
        let _lock = lock_folder(&dir).map_err(oerr)?;
        py.detach(|| {
            // Staged, as `armctl run`: a write that is interrupted leaves the previous run's files as they were.
            let stage = Staging::begin(&dir)?;
            write_outputs(&self.setup, &self.out, self.wall, stage.path(), figures)?;
            write_report(
                Kind::Run,
                &[("run", &self.setup, &self.out)],
                None,
                stage.path(),
            )?;
            stage.commit()
        })
        .map_err(oerr)
    }

    /// The run's `report.html` (self-contained: figures with hover read-outs, the arm animated).
    fn report_html(&self) -> String {
        armctl_report::run_folder::report_html(Kind::Run, &[("run", &self.setup, &self.out)], None)
    }

    /// Jupyter shows a run as its report, inline.
    fn _repr_html_(&self) -> String {
        let html = self.report_html();
        let escaped = html
            .replace('&', "&amp;")
            .replace('"', "&quot;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        format!(
            "<iframe srcdoc=\"{escaped}\" style=\"width:100%;height:720px;border:0\" \
             title=\"armctl run {}\"></iframe>",
            self.name.replace('"', "")
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "armctl.Run({:?}, {} samples, {} joints)",
            self.name,
            self.out.trajectory.len(),
            self.out.trajectory.n
        )
    }
}

/// `_sweep(path, out, threads, resume, shard, figures, progress)`: runs a sweep file into its folder exactly as
/// `armctl sweep` does (same journal, table, figures, report and manifest; crash-safe and resumable) and returns
/// `(results.csv path, sweep.json as a dict)`. `progress(done, todo)` is called at most every 0.1 s. The Python
/// wrapper `armctl.sweep` turns the table into a DataFrame or a dict of arrays.
#[pyfunction]
#[pyo3(signature = (path, out=None, threads=None, resume=false, shard=None, figures=true, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn _sweep(
    py: Python<'_>,
    path: PathBuf,
    out: Option<PathBuf>,
    threads: Option<usize>,
    resume: bool,
    shard: Option<&str>,
    figures: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<(PathBuf, Py<PyAny>)> {
    use armctl_report::sweep_exec::{execute, SweepOptions};
    use armctl_scenario::sweep::{Shard, Sweep};
    guarded(py, || {
        let sweep =
            Sweep::from_file(&path).map_err(|e| errors::err(py, "ScenarioError", e.to_string()))?;
        let shard = match shard {
            Some(s) => {
                Shard::parse(s).map_err(|e| errors::err(py, "ScenarioError", e.to_string()))?
            }
            None => Shard::ALL,
        };
        let threads = threads.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        if threads == 0 {
            return Err(errors::err(
                py,
                "ScenarioError",
                "`threads` must be at least 1",
            ));
        }
        let dir = out.unwrap_or_else(|| PathBuf::from("out").join("sweeps").join(&sweep.name));
        let oerr = |e: armctl_report::ReportError| errors::err(py, "OutputError", e.to_string());
        let _lock = lock_folder(&dir).map_err(oerr)?;
        let opts = SweepOptions {
            threads,
            shard,
            resume,
            figures,
        };
        let mut last = Instant::now();
        let outcome = py
            .detach(|| {
                execute(&sweep, &path, &dir, &opts, &mut |done, todo| {
                    if let Some(cb) = &progress {
                        if done == todo || last.elapsed().as_secs_f64() >= 0.1 {
                            last = Instant::now();
                            // A failing progress callback never stops the sweep.
                            Python::attach(|py| {
                                let _ = cb.call1(py, (done, todo));
                            });
                        }
                    }
                })
            })
            .map_err(oerr)?;
        let manifest = to_python(py, &outcome.manifest)?;
        Ok((dir.join("results.csv"), manifest))
    })
}

/// `check_model(scenario, samples=2000, seed=1, rigor_boxes=1000, control_rate=None, max_delay=16)`: the model
/// properties the certificate relies on (M symmetric positive definite, Mdot - 2C skew, the Christoffel identity,
/// G = dU/dq, passivity), each with its worst residual over seeded random states, the robot constants (labelled
/// EXACT, RIGOROUS or ESTIMATE) and, at a control rate (default: the scenario's), the sampled-data analysis: the
/// dict `armctl check-model --json` prints. Raises `ScenarioError`.
#[pyfunction]
#[pyo3(signature = (
    scenario,
    samples = armctl_analysis::studies::DEFAULT_SAMPLES,
    seed = armctl_analysis::studies::DEFAULT_SEED,
    rigor_boxes = armctl_analysis::rigorous::DEFAULT_MAX_BOXES,
    control_rate = None,
    max_delay = armctl_analysis::studies::DEFAULT_MAX_DELAY,
))]
pub fn check_model(
    py: Python<'_>,
    scenario: &PyScenario,
    samples: usize,
    seed: u64,
    rigor_boxes: usize,
    control_rate: Option<f64>,
    max_delay: usize,
) -> PyResult<Py<PyAny>> {
    use armctl_analysis::studies::{check_setup, CheckModelOptions};
    guarded(py, || {
        armctl_analysis::rigorous::check_budget(rigor_boxes)
            .map_err(|e| errors::err(py, "ScenarioError", format!("`rigor_boxes`: {e}")))?;
        if samples == 0 || samples > 10_000_000 {
            return Err(errors::err(
                py,
                "ScenarioError",
                format!("`samples` must be in 1..=10000000, got {samples}"),
            ));
        }
        let setup = scenario.build(py)?;
        let opts = CheckModelOptions {
            samples,
            seed,
            rigor: armctl_analysis::rigorous::RigorOptions {
                max_boxes: rigor_boxes,
                ..Default::default()
            },
            control_rate_hz: control_rate.or(scenario.sc.simulation.control_rate_hz),
            max_delay,
        };
        let report = py
            .detach(|| check_setup(&setup, &opts))
            .map_err(|e| errors::err(py, "ScenarioError", e.to_string()))?;
        to_python(py, &report)
    })
}

/// `tune(scenario, alpha=None, target_r1=None, poles=None, bandwidth=None, at=None)`: the smallest uniform scale
/// of the scenario's gains that certifies (docs/theory.md 11.1), the scale reaching an ultimate bound `target_r1`
/// (rad), and pole placement on the model linearised at `at` (default: the initial `q`) for `poles` (one entry per
/// joint: a pair of real poles `(a, b)` or a complex pole `re + im j`, taken with its conjugate) or a critically
/// damped `bandwidth` (rad/s): the dict `armctl tune --json` prints (`kp`, `kd` row by row, `achieved_poles`, ...).
/// Raises `ScenarioError` naming the argument.
#[pyfunction]
#[pyo3(signature = (scenario, alpha=None, target_r1=None, poles=None, bandwidth=None, at=None))]
pub fn tune(
    py: Python<'_>,
    scenario: &PyScenario,
    alpha: Option<f64>,
    target_r1: Option<f64>,
    poles: Option<Vec<Bound<'_, PyAny>>>,
    bandwidth: Option<f64>,
    at: Option<Vec<f64>>,
) -> PyResult<Py<PyAny>> {
    use armctl_analysis::studies::{tune_setup, TuneOptions};
    use armctl_analysis::tune::PolePair;
    guarded(py, || {
        let poles = match poles {
            None => None,
            Some(list) => {
                let mut out = Vec::new();
                for (k, p) in list.iter().enumerate() {
                    if let Ok(z) = p.cast::<pyo3::types::PyComplex>() {
                        out.push(PolePair::Complex(z.real(), z.imag().abs()));
                    } else if let Ok((a, b)) = p.extract::<(f64, f64)>() {
                        out.push(PolePair::Real(a, b));
                    } else {
                        return Err(errors::err(
                            py,
                            "ScenarioError",
                            format!(
                                "`poles`[{k}]: expected a pair of real poles (a, b) or a complex pole, got {p}"
                            ),
                        ));
                    }
                }
                Some(out)
            }
        };
        let setup = scenario.build(py)?;
        let opts = TuneOptions {
            alpha,
            target_r1,
            poles,
            bandwidth,
            at,
        };
        let report = py
            .detach(|| tune_setup(&setup, &opts))
            .map_err(|e| errors::err(py, "ScenarioError", e.to_string()))?;
        to_python(py, &report)
    })
}
