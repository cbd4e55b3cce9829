//! `nashflow._nashflow`, the native half of the Python package `nashflow`: a thin layer over
//! the library's [`nashflow::Problem`] and [`nashflow::report`], so that Python gets exactly
//! what the `nashflow` tool computes and writes (`summary.json`, `check --json`), with the
//! trajectories as numpy arrays. The Python half (`python/nashflow/__init__.py`) holds the
//! documented API; names starting with `_` here are its private plumbing.
//!
//! Runs release the GIL and integrate on a worker thread while the calling thread polls for
//! signals ([`interrupt`]), so Ctrl-C stops a run within one poll.

mod errors;
mod game;
mod interrupt;
mod scenario;
mod sweep;
mod value;

use pyo3::prelude::*;

/// The module `nashflow._nashflow`.
#[pymodule]
fn _nashflow(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<scenario::NativeScenario>()?;
    m.add_class::<game::PythonGame>()?;
    m.add_function(wrap_pyfunction!(sweep::run_many, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::distinct_laws, m)?)?;
    m.add("ScenarioError", py.get_type::<errors::ScenarioError>())?;
    m.add("RunError", py.get_type::<errors::RunError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("_SWEEP_COLUMNS", nashflow::report::SWEEP_COLUMNS.to_vec())?;
    Ok(())
}
