//! The `armctl._armctl` extension module behind the `armctl` Python package (see `python/armctl/__init__.py`).
//!
//! Every number it returns is computed by the same Rust code as the `armctl` command line: `Model` wraps
//! `armctl_dynamics`, `Scenario` and `Run` wrap `armctl_scenario` and `armctl_report`, `certify` wraps
//! `armctl_analysis`. Errors become the exceptions of `armctl.errors`; a Rust panic becomes `armctl.InternalError`.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod errors;
pub mod model;
pub mod scenario;

use pyo3::prelude::*;

/// Panics on purpose, inside the boundary guard: the test that a Rust panic reaches Python as
/// `armctl.InternalError` and never aborts the interpreter.
#[pyfunction]
fn _panic_for_test(py: Python<'_>) -> PyResult<()> {
    scenario::guarded(py, || panic!("a deliberate panic for the boundary test"))
}

#[pymodule]
fn _armctl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<model::PyModel>()?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<scenario::PyRun>()?;
    m.add_function(wrap_pyfunction!(scenario::certify, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::check_model, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::tune, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
