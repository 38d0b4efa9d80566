//! Rust errors as the Python exceptions of `armctl.errors` (a pure-Python hierarchy, so that each class can derive
//! from both `armctl.ArmctlError` and the matching built-in: `ScenarioError(ArmctlError, ValueError)`, ...).

use pyo3::prelude::*;
use pyo3::types::PyType;

fn class<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyType>> {
    Ok(py
        .import("armctl.errors")?
        .getattr(name)?
        .cast_into::<PyType>()?)
}

/// `armctl.errors.<name>(message)`.
pub fn err(py: Python<'_>, name: &str, message: impl Into<String>) -> PyErr {
    match class(py, name) {
        Ok(cls) => PyErr::from_type(cls, message.into()),
        Err(e) => e,
    }
}

/// `armctl.DivergedError(message, t, state)`: a simulation left the finite numbers at time `t` (s) with `state`.
pub fn diverged(py: Python<'_>, message: String, t: f64, state: Vec<f64>) -> PyErr {
    match class(py, "DivergedError").and_then(|cls| cls.call1((message, t, state))) {
        Ok(obj) => PyErr::from_value(obj),
        Err(e) => e,
    }
}

/// A shape or value error of an argument (`armctl.ShapeError`, a `ValueError`).
pub fn shape(py: Python<'_>, message: impl Into<String>) -> PyErr {
    err(py, "ShapeError", message)
}

/// A robot-model error (`armctl.ModelError`; URDF problems are `armctl.UrdfError`).
pub fn dynamics(py: Python<'_>, e: &armctl_dynamics::DynamicsError) -> PyErr {
    use armctl_dynamics::DynamicsError as D;
    let class = match e {
        D::Urdf { .. } => "UrdfError",
        D::Dh { .. } => "DhError",
        D::Dimension { .. } => "ShapeError",
        D::Unreachable { .. } => "UnreachableError",
        _ => "ModelError",
    };
    err(py, class, e.to_string())
}

/// A scenario error (`armctl.ScenarioError`), with the message chain of its causes as the CLI prints it.
pub fn scenario(py: Python<'_>, context: &str, e: &dyn std::error::Error) -> PyErr {
    err(py, "ScenarioError", chain(context, e))
}

/// `context: error: cause: ...` without repeating a cause the previous message already ends with.
pub fn chain(context: &str, e: &dyn std::error::Error) -> String {
    let mut s = if context.is_empty() {
        e.to_string()
    } else {
        format!("{context}: {e}")
    };
    let mut src = e.source();
    while let Some(c) = src {
        let text = c.to_string();
        if !s.ends_with(&text) {
            s.push_str(": ");
            s.push_str(&text);
        }
        src = c.source();
    }
    s
}
