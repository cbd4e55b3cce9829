//! `_run_many`: scenarios run in parallel (the points of `nashflow.sweep`), off the GIL.

use crate::interrupt::interruptible;
use crate::scenario::{NativeScenario, watcher};
use nashflow::report::{self, Summary};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::time::Instant;

/// The most threads a sweep runs on (as `nashflow sweep --jobs`).
const MAX_JOBS: usize = 256;

/// One point's outcome: `summary.json`'s text or the error that stopped the run before it
/// started, and the wall seconds.
type Outcome = (Option<String>, Option<String>, f64);

/// Runs every scenario on `jobs` threads; for each, `(summary.json text or None, error
/// message or None, wall seconds)`.
#[pyfunction]
#[pyo3(name = "_run_many")]
pub fn run_many(
    py: Python<'_>,
    scenarios: Vec<PyRef<'_, NativeScenario>>,
    jobs: usize,
) -> PyResult<Vec<Outcome>> {
    if jobs == 0 || jobs > MAX_JOBS {
        return Err(PyValueError::new_err(format!(
            "jobs = {jobs}: must be between 1 and {MAX_JOBS}"
        )));
    }
    let problems: Vec<_> = scenarios.iter().map(|s| s.problem().clone()).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| PyValueError::new_err(format!("jobs = {jobs}: {e}")))?;
    let outcomes = interruptible(py, None, |shared| {
        use rayon::prelude::*;
        pool.install(|| {
            problems
                .par_iter()
                .map(|problem| {
                    let started = Instant::now();
                    let outcome = report::run(problem, &shared.stop, &mut watcher(shared));
                    let wall = started.elapsed().as_secs_f64();
                    match outcome {
                        Ok(ran) => (
                            Some(Summary::new(problem, &ran.equilibrium, &ran.result).to_json()),
                            None,
                            wall,
                        ),
                        Err(e) => (None, Some(e.to_string()), wall),
                    }
                })
                .collect()
        })
    })?;
    // a Python game's exception ends the sweep: the points it touched are not results
    if let Some(e) = scenarios.iter().find_map(|s| s.game_failure()) {
        return Err(e);
    }
    Ok(outcomes)
}
