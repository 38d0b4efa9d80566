//! `armctl.Model`: a robot model and its per-state algorithms on numpy arrays, one state `(nv,)` or a batch
//! `(N, nv)` per call (batches release the GIL and run on every core).

use crate::errors;
use armctl_dynamics::algorithms::aba::aba;
use armctl_dynamics::algorithms::coriolis::{coriolis_matrix, mass_matrix_dot};
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::ik::{solve_position, IkFailure, IkOptions};
use armctl_dynamics::algorithms::jacobian::frame_jacobian_at;
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::urdf::{self, MimicMode, UrdfOptions};
use armctl_dynamics::model::{dh, Data, JointType, Model};
use armctl_dynamics::planar2::{ElbowBranch, Planar2, Planar2Params, Planar2Workspace};
use armctl_dynamics::{Dynamics, DynamicsError};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use numpy::{AllowTypeChange, PyArray1, PyArrayLikeDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use std::sync::Arc;

/// The model behind an `armctl.Model`: a general kinematic tree (URDF, DH) or the closed-form thesis arm.
#[derive(Clone)]
pub enum Kind {
    /// URDF or DH: the general algorithms of `armctl_dynamics::algorithms`.
    Tree(Arc<Model>),
    /// The planar 2-link arm in closed form (rotations about the world x axis, the arm in the y-z plane).
    Planar2(Arc<Planar2>),
}

/// A workspace for one thread.
pub enum Ws {
    /// For a tree.
    Tree(Box<Data>),
    /// For the planar arm.
    Planar2(Planar2Workspace),
}

impl Kind {
    fn workspace(&self) -> Ws {
        match self {
            Kind::Tree(m) => Ws::Tree(Box::new(Data::new(m))),
            Kind::Planar2(_) => Ws::Planar2(Planar2Workspace::default()),
        }
    }

    fn nv(&self) -> usize {
        match self {
            Kind::Tree(m) => m.nv(),
            Kind::Planar2(_) => 2,
        }
    }
}

/// The per-state algorithms.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Algo {
    Rnea,
    Crba,
    Aba,
    Gravity,
    Nle,
    Coriolis,
    MassDot,
    Jacobian,
    Fk,
}

impl Algo {
    /// Names of the joint-space inputs, each of length nv.
    fn inputs(self) -> &'static [&'static str] {
        match self {
            Algo::Rnea => &["q", "v", "a"],
            Algo::Aba => &["q", "v", "tau"],
            Algo::Crba | Algo::Gravity | Algo::Jacobian | Algo::Fk => &["q"],
            Algo::Nle | Algo::Coriolis | Algo::MassDot => &["q", "v"],
        }
    }

    /// The shape of one state's result.
    fn out_shape(self, n: usize) -> Vec<usize> {
        match self {
            Algo::Rnea | Algo::Aba | Algo::Gravity | Algo::Nle => vec![n],
            Algo::Crba | Algo::Coriolis | Algo::MassDot => vec![n, n],
            Algo::Jacobian => vec![6, n],
            // position (3) then the rotation (3 x 3, row-major)
            Algo::Fk => vec![12],
        }
    }
}

fn copy_matrix2(m: &Matrix2<f64>, out: &mut [f64]) {
    for i in 0..2 {
        for j in 0..2 {
            out[i * 2 + j] = m[(i, j)];
        }
    }
}

/// Rotation about the world x axis by `angle`.
fn rot_x(angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// One state of `algo` into `out` (row-major).
fn eval(
    kind: &Kind,
    ws: &mut Ws,
    algo: Algo,
    frame: &str,
    x: &[&[f64]],
    out: &mut [f64],
) -> Result<(), DynamicsError> {
    match (kind, ws) {
        (Kind::Tree(m), Ws::Tree(d)) => {
            let r: &[f64] = match algo {
                Algo::Rnea => rnea(m, d, x[0], x[1], x[2])?,
                Algo::Crba => crba(m, d, x[0])?,
                Algo::Aba => aba(m, d, x[0], x[1], x[2])?,
                Algo::Gravity => gravity(m, d, x[0])?,
                Algo::Nle => nonlinear_effects(m, d, x[0], x[1])?,
                Algo::Coriolis => coriolis_matrix(m, d, x[0], x[1])?,
                Algo::MassDot => mass_matrix_dot(m, d, x[0], x[1])?,
                Algo::Jacobian => frame_jacobian_at(m, d, x[0], frame)?,
                Algo::Fk => {
                    m.frame_or_err(frame)?;
                    forward_kinematics(m, d, x[0])?;
                    let p = frame_pose(m, d, frame).expect("the frame exists");
                    out[..3].copy_from_slice(p.pos.as_slice());
                    for i in 0..3 {
                        for j in 0..3 {
                            out[3 + i * 3 + j] = p.rot[(i, j)];
                        }
                    }
                    return Ok(());
                }
            };
            out.copy_from_slice(r);
        }
        (Kind::Planar2(arm), Ws::Planar2(w)) => {
            let arm: &Planar2 = arm;
            let v2 = |k: usize| Vector2::new(x[k][0], x[k][1]);
            let q = v2(0);
            match algo {
                Algo::Rnea => {
                    let (v, a) = (v2(1), v2(2));
                    let tau = arm.mass_matrix(w, &q) * a
                        + arm.coriolis_matrix(w, &q, &v) * v
                        + Dynamics::gravity(arm, w, &q);
                    out.copy_from_slice(tau.as_slice());
                }
                Algo::Crba => copy_matrix2(&arm.mass_matrix(w, &q), out),
                Algo::Aba => {
                    let (v, tau) = (v2(1), v2(2));
                    let rhs =
                        tau - arm.coriolis_matrix(w, &q, &v) * v - Dynamics::gravity(arm, w, &q);
                    let a = arm
                        .mass_matrix(w, &q)
                        .cholesky()
                        .map(|c| c.solve(&rhs))
                        .ok_or_else(|| DynamicsError::InvalidParameter {
                            name: "M(q)".into(),
                            value: f64::NAN,
                            reason: "the mass matrix is not positive definite".into(),
                        })?;
                    out.copy_from_slice(a.as_slice());
                }
                Algo::Gravity => out.copy_from_slice(Dynamics::gravity(arm, w, &q).as_slice()),
                Algo::Nle => {
                    let v = v2(1);
                    let n = arm.coriolis_matrix(w, &q, &v) * v + Dynamics::gravity(arm, w, &q);
                    out.copy_from_slice(n.as_slice());
                }
                Algo::Coriolis => copy_matrix2(&arm.coriolis_matrix(w, &q, &v2(1)), out),
                Algo::MassDot => copy_matrix2(&arm.mass_dot(&q, &v2(1)), out),
                Algo::Jacobian | Algo::Fk => {
                    let (elbow, tip) = arm.forward_kinematics(&q);
                    let point = if frame == "elbow" { elbow } else { tip };
                    if algo == Algo::Fk {
                        out[..3].copy_from_slice(&[0.0, point[0], point[1]]);
                        let angle = if frame == "elbow" { q[0] } else { q[0] + q[1] };
                        let r = rot_x(angle);
                        for i in 0..3 {
                            for j in 0..3 {
                                out[3 + i * 3 + j] = r[(i, j)];
                            }
                        }
                    } else {
                        // Linear rows: d(x, y, z)/dq with x = 0; angular rows: both joints turn about +x.
                        let j = if frame == "elbow" {
                            let (s1, c1) = q[0].sin_cos();
                            let l1 = arm.params().l1;
                            Matrix2::new(-l1 * s1, 0.0, l1 * c1, 0.0)
                        } else {
                            arm.jacobian(&q)
                        };
                        out.fill(0.0);
                        out[2..4].copy_from_slice(&[j[(0, 0)], j[(0, 1)]]);
                        out[4..6].copy_from_slice(&[j[(1, 0)], j[(1, 1)]]);
                        out[6] = 1.0;
                        out[7] = if frame == "elbow" { 0.0 } else { 1.0 };
                    }
                }
            }
        }
        _ => unreachable!("a workspace is made for its own model"),
    }
    Ok(())
}

/// One argument as `f64` values: the data (row-major), its shape.
struct Arg {
    data: Vec<f64>,
    shape: Vec<usize>,
}

fn arg(py: Python<'_>, name: &str, x: &Bound<'_, PyAny>) -> PyResult<Arg> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = x.extract().map_err(|_| {
        errors::shape(
            py,
            format!("`{name}` must be an array of numbers (a list, a tuple or a numpy array)"),
        )
    })?;
    let shape = arr.shape().to_vec();
    let data: Vec<f64> = match arr.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => arr.as_array().iter().copied().collect(),
    };
    if let Some(i) = data.iter().position(|x| !x.is_finite()) {
        let at = if shape.len() == 2 {
            format!("row {}, entry {}", i / shape[1], i % shape[1])
        } else {
            format!("entry {i}")
        };
        return Err(errors::shape(
            py,
            format!("`{name}` is not finite at {at}: {}", data[i]),
        ));
    }
    Ok(Arg { data, shape })
}

/// A robot model (immutable) with its own workspace for single-state calls.
///
/// Conventions: `q`, `v`, `a`, `tau` are the independent coordinates (nv; joints driven by a `<mimic>` follow
/// their source), SI units (rad or m, N m or N), matrices row-major numpy arrays. `M(q) a + C(q, v) v + G(q) = tau`
/// without joint friction (as Pinocchio), the Coriolis matrix Christoffel-consistent (`Mdot = C + C^T`).
///
/// Threads: a `Model` owns one workspace, so a call on it from a second Python thread while a batch runs (the GIL
/// is released then) raises `RuntimeError` ("already borrowed"); give each thread its own `Model` (loading is
/// cheap) or use one batch call, which runs on every core by itself.
#[pyclass(name = "Model", module = "armctl")]
pub struct PyModel {
    pub kind: Kind,
    ws: Ws,
    tip: String,
    joint_names: Vec<String>,
    label: String,
}

impl PyModel {
    /// A model from its kind.
    pub fn new(kind: Kind, tip: Option<String>, label: String) -> Result<Self, String> {
        let (tip, joint_names) = match &kind {
            Kind::Tree(m) => {
                let tip = match tip {
                    Some(t) => {
                        m.frame_or_err(&t).map_err(|e| e.to_string())?;
                        t
                    }
                    None => m
                        .default_tip()
                        .map(str::to_string)
                        .unwrap_or_else(|| m.frames[0].name.clone()),
                };
                let names = m.coordinate_joints().map(|j| j.name.clone()).collect();
                (tip, names)
            }
            Kind::Planar2(_) => {
                let tip = tip.unwrap_or_else(|| "tip".into());
                if tip != "tip" && tip != "elbow" {
                    return Err(format!(
                        "no frame `{tip}` on the planar arm (frames: elbow, tip)"
                    ));
                }
                (tip, vec!["joint1".into(), "joint2".into()])
            }
        };
        let ws = kind.workspace();
        Ok(Self {
            kind,
            ws,
            tip,
            joint_names,
            label,
        })
    }

    /// The fast path of one state given as contiguous float64 numpy arrays of length nv: no copies of the inputs,
    /// the result written straight into a new array. `None` for anything else (lists, other dtypes, batches,
    /// strided views, wrong lengths), which the general path of [`PyModel::call`] handles and checks.
    fn single(
        &mut self,
        py: Python<'_>,
        algo: Algo,
        xs: &[&Bound<'_, PyAny>],
    ) -> PyResult<Option<Py<PyAny>>> {
        let n = self.kind.nv();
        let mut slices: [&[f64]; 3] = [&[]; 3];
        for (k, x) in xs.iter().enumerate() {
            let Ok(arr) = x.cast::<PyArray1<f64>>() else {
                return Ok(None);
            };
            if !arr.is_contiguous() || arr.len() != n {
                return Ok(None);
            }
            // SAFETY: the GIL is held for the whole call and nothing here runs Python code, so no one can resize
            // or write the array while this slice is alive.
            let s = unsafe { arr.as_slice() }.map_err(|e| errors::shape(py, e.to_string()))?;
            if s.iter().any(|x| !x.is_finite()) {
                return Ok(None);
            }
            slices[k] = s;
        }
        if matches!(algo, Algo::Jacobian | Algo::Fk) {
            return Ok(None);
        }
        let shape = algo.out_shape(n);
        let out = match shape.as_slice() {
            [k] => unsafe { PyArray1::<f64>::new(py, *k, false) }.into_any(),
            [r, c] => unsafe { numpy::PyArray2::<f64>::new(py, [*r, *c], false) }.into_any(),
            _ => return Ok(None),
        };
        let arr = out
            .cast::<numpy::PyArrayDyn<f64>>()
            .expect("a float64 array");
        // SAFETY: the array was just created here, is contiguous and no one else holds it.
        let o = unsafe { arr.as_slice_mut() }.expect("a new array is contiguous");
        eval(&self.kind, &mut self.ws, algo, "", &slices[..xs.len()], o)
            .map_err(|e| errors::err(py, "ModelError", e.to_string()))?;
        Ok(Some(out.unbind()))
    }

    fn call(
        &mut self,
        py: Python<'_>,
        algo: Algo,
        frame: Option<&str>,
        xs: &[&Bound<'_, PyAny>],
    ) -> PyResult<Py<PyAny>> {
        if let Some(r) = self.single(py, algo, xs)? {
            return Ok(r);
        }
        let frame = frame.unwrap_or(&self.tip).to_string();
        let n = self.kind.nv();
        let names = algo.inputs();
        let args: Vec<Arg> = names
            .iter()
            .zip(xs)
            .map(|(name, x)| arg(py, name, x))
            .collect::<PyResult<_>>()?;
        let ndim = args[0].shape.len();
        for (a, name) in args.iter().zip(names) {
            let ok = match a.shape.as_slice() {
                [k] => *k == n && ndim == 1,
                [rows, k] => *k == n && ndim == 2 && *rows == args[0].shape[0],
                _ => false,
            };
            if !ok {
                let want = if ndim == 2 {
                    format!("({}, {n})", args[0].shape[0])
                } else {
                    format!("({n},) or (N, {n})")
                };
                return Err(errors::shape(
                    py,
                    format!(
                        "`{name}` has shape {:?}; the model has nv = {n}, so it must be {want}",
                        a.shape
                    ),
                ));
            }
        }
        let shape = algo.out_shape(n);
        let len: usize = shape.iter().product();
        let fail = |py: Python<'_>, row: Option<usize>, e: DynamicsError| {
            let e = match row {
                Some(r) => format!("state {r}: {e}"),
                None => e.to_string(),
            };
            errors::err(py, "ModelError", e)
        };
        if matches!(algo, Algo::Jacobian | Algo::Fk) {
            if let Kind::Tree(m) = &self.kind {
                m.frame_or_err(&frame)
                    .map_err(|e| errors::dynamics(py, &e))?;
            }
        }
        if ndim == 1 {
            let mut out = vec![0.0; len];
            let x: Vec<&[f64]> = args.iter().map(|a| a.data.as_slice()).collect();
            eval(&self.kind, &mut self.ws, algo, &frame, &x, &mut out)
                .map_err(|e| fail(py, None, e))?;
            return shaped(py, out, &shape);
        }
        let rows = args[0].shape[0];
        let mut out = vec![0.0; rows * len];
        let kind = self.kind.clone();
        let result: Result<(), (usize, DynamicsError)> = py.detach(|| {
            out.par_chunks_mut(len).enumerate().try_for_each_init(
                || kind.workspace(),
                |ws, (r, o)| {
                    let mut x: [&[f64]; 3] = [&[]; 3];
                    for (slot, a) in x.iter_mut().zip(&args) {
                        *slot = &a.data[r * n..(r + 1) * n];
                    }
                    eval(&kind, ws, algo, &frame, &x[..args.len()], o).map_err(|e| (r, e))
                },
            )
        });
        result.map_err(|(r, e)| fail(py, Some(r), e))?;
        let mut full = vec![rows];
        full.extend(shape);
        shaped(py, out, &full)
    }
}

/// `data` as a numpy array of `shape` (moved, not copied).
fn shaped(py: Python<'_>, data: Vec<f64>, shape: &[usize]) -> PyResult<Py<PyAny>> {
    let arr = PyArray1::from_vec(py, data);
    Ok(arr.reshape(shape.to_vec())?.into_any().unbind())
}

fn gravity_vector(py: Python<'_>, g: Option<Vec<f64>>) -> PyResult<Vector3<f64>> {
    let g = g.unwrap_or_else(|| armctl_dynamics::GRAVITY_Z_UP.as_slice().to_vec());
    if g.len() != 3 || g.iter().any(|x| !x.is_finite()) {
        return Err(errors::shape(
            py,
            format!("`gravity` must be 3 finite numbers (m/s^2), got {g:?}"),
        ));
    }
    Ok(Vector3::new(g[0], g[1], g[2]))
}

fn read(py: Python<'_>, path: &str) -> PyResult<String> {
    armctl_dynamics::read_text(std::path::Path::new(path))
        .map_err(|e| errors::err(py, "ModelError", format!("cannot read `{path}`: {e}")))
}

#[pymethods]
impl PyModel {
    /// `Model.from_urdf(path, gravity=(0, 0, -9.81), tip=None, mimic="coupled", strict_inertia=False)`: a URDF
    /// file. `tip` is the default frame of `jacobian`/`fk` (default: the last link of the longest chain);
    /// `mimic="independent"` gives every mimic joint its own coordinate; `strict_inertia` turns inertia warnings
    /// into errors. Raises `UrdfError` naming the element.
    #[staticmethod]
    #[pyo3(signature = (path, gravity=None, tip=None, mimic="coupled", strict_inertia=false))]
    fn from_urdf(
        py: Python<'_>,
        path: &str,
        gravity: Option<Vec<f64>>,
        tip: Option<String>,
        mimic: &str,
        strict_inertia: bool,
    ) -> PyResult<Self> {
        let g = gravity_vector(py, gravity)?;
        let mimic =
            MimicMode::parse(mimic).map_err(|e| errors::err(py, "UrdfError", e.to_string()))?;
        let text = read(py, path)?;
        let opts = UrdfOptions {
            strict_inertia,
            mimic,
        };
        let model = urdf::parse_with(&text, g, &opts)
            .map_err(|e| errors::err(py, "UrdfError", format!("`{path}`: {e}")))?;
        Self::new(Kind::Tree(Arc::new(model)), tip, path.to_string())
            .map_err(|e| errors::err(py, "ModelError", format!("`{path}`: {e}")))
    }

    /// `Model.from_dh(path, gravity=(0, 0, -9.81), tip=None)`: a DH table (TOML, the format of `armctl`'s
    /// `robot.dh` files). Raises `DhError` naming the link and key.
    #[staticmethod]
    #[pyo3(signature = (path, gravity=None, tip=None))]
    fn from_dh(
        py: Python<'_>,
        path: &str,
        gravity: Option<Vec<f64>>,
        tip: Option<String>,
    ) -> PyResult<Self> {
        let g = gravity_vector(py, gravity)?;
        let text = read(py, path)?;
        let model = dh::parse(&text, g)
            .map_err(|e| errors::err(py, "DhError", format!("`{path}`: {e}")))?;
        Self::new(Kind::Tree(Arc::new(model)), tip, path.to_string())
            .map_err(|e| errors::err(py, "ModelError", format!("`{path}`: {e}")))
    }

    /// `Model.planar2(**params)`: the thesis's planar 2-link arm in closed form (defaults: the thesis's Table
    /// 5.1). Keyword parameters: `l1, l2, lc1, lc2` (m), `m1, m2` (kg), `i1, i2` (kg m^2), `g` (m/s^2, along -z).
    /// Frames: `elbow`, `tip` (the default). Raises `ModelError` naming the parameter.
    #[staticmethod]
    #[pyo3(signature = (**params))]
    fn planar2(py: Python<'_>, params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut p = Planar2Params::default();
        if let Some(d) = params {
            for (k, v) in d.iter() {
                let key: String = k.extract()?;
                let x: f64 = v.extract().map_err(|_| {
                    errors::err(py, "ModelError", format!("`{key}` must be a number"))
                })?;
                let slot = match key.as_str() {
                    "l1" => &mut p.l1,
                    "l2" => &mut p.l2,
                    "lc1" => &mut p.lc1,
                    "lc2" => &mut p.lc2,
                    "m1" => &mut p.m1,
                    "m2" => &mut p.m2,
                    "i1" => &mut p.i1,
                    "i2" => &mut p.i2,
                    "g" => &mut p.g,
                    other => {
                        return Err(errors::err(
                            py,
                            "ModelError",
                            format!(
                                "unknown planar2 parameter `{other}` (known: l1, l2, lc1, lc2, m1, m2, i1, i2, g)"
                            ),
                        ))
                    }
                };
                *slot = x;
            }
        }
        let arm = Planar2::new(p).map_err(|e| errors::dynamics(py, &e))?;
        Self::new(Kind::Planar2(Arc::new(arm)), None, "planar2".into())
            .map_err(|e| errors::err(py, "ModelError", e))
    }

    /// Number of position coordinates (equal to `nv`: every joint is revolute or prismatic).
    #[getter]
    fn nq(&self) -> usize {
        self.kind.nv()
    }

    /// Number of independent coordinates.
    #[getter]
    fn nv(&self) -> usize {
        self.kind.nv()
    }

    /// The names of the coordinates' joints, in coordinate order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.joint_names.clone()
    }

    /// The joint types per coordinate: `"revolute"`, `"continuous"` or `"prismatic"`.
    #[getter]
    fn joint_types(&self) -> Vec<&'static str> {
        match &self.kind {
            Kind::Tree(m) => m
                .coordinate_joints()
                .map(|j| match (j.kind, j.continuous) {
                    (JointType::Revolute, false) => "revolute",
                    (JointType::Revolute, true) => "continuous",
                    (JointType::Prismatic, _) => "prismatic",
                })
                .collect(),
            Kind::Planar2(_) => vec!["continuous", "continuous"],
        }
    }

    /// The frames `jacobian` and `fk` accept (link names; `elbow`, `tip` on the planar arm).
    #[getter]
    fn frames(&self) -> Vec<String> {
        match &self.kind {
            Kind::Tree(m) => m.frames.iter().map(|f| f.name.clone()).collect(),
            Kind::Planar2(_) => vec!["elbow".into(), "tip".into()],
        }
    }

    /// The default frame of `jacobian` and `fk`.
    #[getter]
    fn tip(&self) -> String {
        self.tip.clone()
    }

    /// Joint limits per coordinate, numpy arrays of length nv: `lower`, `upper` (rad or m), `velocity`
    /// (rad/s or m/s), `effort` (N m or N); `-inf`/`inf` where the robot file states none.
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = self.kind.nv();
        let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
        let (mut vel, mut eff) = (vec![f64::INFINITY; n], vec![f64::INFINITY; n]);
        if let Kind::Tree(m) = &self.kind {
            for (k, j) in m.coordinate_joints().enumerate() {
                if let Some((a, b)) = j.limits {
                    lo[k] = a;
                    hi[k] = b;
                }
                vel[k] = j.velocity.unwrap_or(f64::INFINITY);
                eff[k] = j.effort.unwrap_or(f64::INFINITY);
            }
        }
        let d = PyDict::new(py);
        d.set_item("lower", PyArray1::from_vec(py, lo))?;
        d.set_item("upper", PyArray1::from_vec(py, hi))?;
        d.set_item("velocity", PyArray1::from_vec(py, vel))?;
        d.set_item("effort", PyArray1::from_vec(py, eff))?;
        Ok(d)
    }

    /// Total mass (kg).
    #[getter]
    fn mass(&self) -> f64 {
        match &self.kind {
            Kind::Tree(m) => m.mass(),
            Kind::Planar2(a) => a.params().m1 + a.params().m2,
        }
    }

    /// The import warnings of the robot file (inertias, massless joints), one sentence each.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        match &self.kind {
            Kind::Tree(m) => m.warnings.clone(),
            Kind::Planar2(_) => Vec::new(),
        }
    }

    /// Inverse dynamics `tau = M(q) a + C(q, v) v + G(q)` (RNEA). Shapes `(nv,)` -> `(nv,)`, or `(N, nv)` ->
    /// `(N, nv)`.
    fn rnea(
        &mut self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        v: &Bound<'_, PyAny>,
        a: &Bound<'_, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::Rnea, None, &[q, v, a])
    }

    /// The joint-space inertia `M(q)` (CRBA), symmetric positive definite: `(nv,)` -> `(nv, nv)`, or `(N, nv)` ->
    /// `(N, nv, nv)`.
    fn crba(&mut self, py: Python<'_>, q: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::Crba, None, &[q])
    }

    /// Forward dynamics `a = M(q)^-1 (tau - C(q, v) v - G(q))` (ABA). Shapes as `rnea`. Raises `ModelError` when a
    /// coordinate has no inertia (a massless chain), naming the joint.
    fn aba(
        &mut self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        v: &Bound<'_, PyAny>,
        tau: &Bound<'_, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::Aba, None, &[q, v, tau])
    }

    /// Generalized gravity `G(q)` (the torques that hold the arm still). `(nv,)` -> `(nv,)`, `(N, nv)` -> `(N, nv)`.
    fn gravity(&mut self, py: Python<'_>, q: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::Gravity, None, &[q])
    }

    /// Nonlinear effects `C(q, v) v + G(q)`. Shapes as `rnea`.
    fn nle(
        &mut self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        v: &Bound<'_, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::Nle, None, &[q, v])
    }

    /// The Christoffel-consistent Coriolis matrix `C(q, v)` (`Mdot - 2C` skew-symmetric): `(nv, nv)` per state.
    fn coriolis(
        &mut self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        v: &Bound<'_, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::Coriolis, None, &[q, v])
    }

    /// `Mdot(q, v) = dM/dt` along `v` (equal to `C + C^T`): `(nv, nv)` per state.
    fn mass_dot(
        &mut self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        v: &Bound<'_, PyAny>,
    ) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::MassDot, None, &[q, v])
    }

    /// The frame Jacobian at the frame origin in world axes (Pinocchio's `LOCAL_WORLD_ALIGNED`), `(6, nv)` per
    /// state: rows 0-2 the linear velocity of the origin (m/s per unit rate), rows 3-5 the angular velocity.
    #[pyo3(signature = (q, frame=None))]
    fn jacobian(
        &mut self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<Py<PyAny>> {
        self.call(py, Algo::Jacobian, frame, &[q])
    }

    /// Forward kinematics of a frame: `(position (3,), rotation (3, 3))` in world coordinates (m), or for a batch
    /// `(positions (N, 3), rotations (N, 3, 3))`. The rotation's columns are the frame's axes.
    #[pyo3(signature = (q, frame=None))]
    fn fk(
        &mut self,
        py: Python<'_>,
        q: &Bound<'_, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
        let flat = self.call(py, Algo::Fk, frame, &[q])?;
        let np = py.import("numpy")?;
        let flat = flat.bind(py);
        let ndim: usize = flat.getattr("ndim")?.extract()?;
        let (pos, rot) = if ndim == 1 {
            (
                flat.get_item(pyo3::types::PySlice::new(py, 0, 3, 1))?,
                flat.get_item(pyo3::types::PySlice::new(py, 3, 12, 1))?
                    .call_method1("reshape", ((3, 3),))?,
            )
        } else {
            let n: usize = flat.getattr("shape")?.get_item(0)?.extract()?;
            let parts = np.call_method1("split", (flat, vec![3], 1))?;
            (
                np.call_method1("ascontiguousarray", (parts.get_item(0)?,))?,
                np.call_method1("ascontiguousarray", (parts.get_item(1)?,))?
                    .call_method1("reshape", ((n, 3, 3),))?,
            )
        };
        Ok((
            np.call_method1("ascontiguousarray", (pos,))?.unbind(),
            rot.unbind(),
        ))
    }

    /// Inverse kinematics of a frame's origin: joint positions `q` (nv) that put it at `target` (3, m). The
    /// planar arm is solved in closed form (`target`'s y and z; `elbow="down"` is the thesis's branch `q2 > 0`,
    /// `"up"` the other); trees by damped least squares from `q0` (default zeros) within the joint limits. Raises
    /// `UnreachableError` or `IkError` with the residual.
    #[pyo3(signature = (target, q0=None, frame=None, elbow="down", tolerance=1e-12, max_iterations=200))]
    #[allow(clippy::too_many_arguments)]
    fn ik<'py>(
        &mut self,
        py: Python<'py>,
        target: Vec<f64>,
        q0: Option<Vec<f64>>,
        frame: Option<&str>,
        elbow: &str,
        tolerance: f64,
        max_iterations: usize,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        if target.len() != 3 || target.iter().any(|x| !x.is_finite()) {
            return Err(errors::shape(
                py,
                format!("`target` must be 3 finite numbers (m), got {target:?}"),
            ));
        }
        let frame = frame.unwrap_or(&self.tip).to_string();
        match (&self.kind, &mut self.ws) {
            (Kind::Planar2(arm), _) => {
                if frame != "tip" {
                    return Err(errors::err(
                        py,
                        "ModelError",
                        "the planar arm's inverse kinematics places the `tip`",
                    ));
                }
                let branch = match elbow {
                    "down" => ElbowBranch::ElbowDown,
                    "up" => ElbowBranch::ElbowUp,
                    other => {
                        return Err(errors::shape(
                            py,
                            format!("`elbow` must be \"down\" or \"up\", got {other:?}"),
                        ))
                    }
                };
                let q = arm
                    .inverse_kinematics(&Vector2::new(target[1], target[2]), branch)
                    .map_err(|e| errors::dynamics(py, &e))?;
                Ok(PyArray1::from_slice(py, q.as_slice()))
            }
            (Kind::Tree(m), Ws::Tree(d)) => {
                let n = m.nv();
                let mut q = q0.unwrap_or_else(|| vec![0.0; n]);
                if q.len() != n || q.iter().any(|x| !x.is_finite()) {
                    return Err(errors::shape(
                        py,
                        format!("`q0` must be {n} finite numbers, got {q:?}"),
                    ));
                }
                if !(tolerance > 0.0) || max_iterations == 0 || max_iterations > 1_000_000 {
                    return Err(errors::shape(
                        py,
                        "`tolerance` must be positive and `max_iterations` in 1..=1000000",
                    ));
                }
                let opts = IkOptions {
                    tolerance,
                    max_iterations,
                    ..IkOptions::default()
                };
                let t = Vector3::new(target[0], target[1], target[2]);
                match solve_position(m, d, &frame, &t, &mut q, &opts)
                    .map_err(|e| errors::dynamics(py, &e))?
                {
                    Ok(()) => Ok(PyArray1::from_vec(py, q)),
                    Err(f) => Err(errors::err(
                        py,
                        "IkError",
                        match f {
                            IkFailure::NoConvergence(r) => format!(
                                "no convergence to {target:?} for frame `{frame}` in {max_iterations} iterations: \
                                 residual {r:e} m"
                            ),
                            IkFailure::Singular(s) => format!(
                                "singular Jacobian for frame `{frame}` (smallest singular value {s:e})"
                            ),
                            IkFailure::Unreachable(r) => {
                                format!("target unreachable for frame `{frame}`: residual {r:e}")
                            }
                        },
                    )),
                }
            }
            _ => unreachable!("a workspace is made for its own model"),
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "armctl.Model({}, nv={}, tip={:?})",
            self.label,
            self.kind.nv(),
            self.tip
        )
    }
}

/// The model of a built scenario's plant, for `Scenario.model()`.
pub fn from_setup(setup: &armctl_scenario::Setup) -> Result<PyModel, String> {
    if let Some(p) = setup.planar2() {
        return PyModel::new(Kind::Planar2(Arc::new(p.clone())), None, "planar2".into());
    }
    struct Tree;
    impl armctl_scenario::ArmVisitor for Tree {
        type Output = Option<(Model, String)>;
        fn arm<const N: usize, D: Dynamics<N>>(
            self,
            arm: &armctl_scenario::ArmSetup<N, D>,
        ) -> Self::Output {
            arm.plant
                .tree()
                .map(|(m, tip)| (m.clone(), tip.to_string()))
        }
    }
    let (m, tip) = setup
        .visit(Tree)
        .ok_or_else(|| "this scenario's robot is not a tree model".to_string())?;
    PyModel::new(Kind::Tree(Arc::new(m)), Some(tip), "scenario".into())
}
