//! The exceptions: `ScenarioError` (a `ValueError`: bad input, what the tool exits 2 for)
//! with the error's dotted `key` and 1-based `line` when known, and `RunError` (a
//! `RuntimeError`: a run that could not start, or stopped early when asked to raise).

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

pyo3::create_exception!(
    nashflow,
    ScenarioError,
    PyValueError,
    "A scenario that cannot be used; `key` and `line` say where (None when unknown)."
);
pyo3::create_exception!(
    nashflow,
    RunError,
    PyRuntimeError,
    "A run that could not start, or that stopped before t_end."
);

/// The `ScenarioError` of `error`, located in `text` (the scenario text it was found in,
/// when known) for a line or key its message lacks.
pub fn scenario_error(
    py: Python<'_>,
    error: &nashflow::scenario::ScenarioError,
    text: Option<&str>,
) -> PyErr {
    let at = error.location(text);
    let err = ScenarioError::new_err(error.to_string());
    let value = err.value(py);
    // setting attributes on a fresh exception instance cannot fail
    let _ = value.setattr("key", at.key);
    let _ = value.setattr("line", at.line);
    err
}

/// A `RunError` with `message`.
pub fn run_error(message: impl std::fmt::Display) -> PyErr {
    RunError::new_err(message.to_string())
}
