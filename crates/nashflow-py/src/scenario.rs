//! `nashflow._nashflow._Scenario`: a validated scenario ([`Problem`]), shared and immutable;
//! every change makes a new one.

use crate::errors::{run_error, scenario_error};
use crate::game::{Callables, PythonGame};
use crate::interrupt::{Progress, Shared, interruptible};
use nashflow::report::{self, RunError, Summary};
use nashflow::scenario::{MAX_SCENARIO_BYTES, Problem};
use nashflow::sim::{Flow, Sample, SimResult};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::Arc;

/// The most keys one `set` changes.
const MAX_CHANGES: usize = 10_000;

/// A validated scenario.
#[pyclass(name = "_Scenario", module = "nashflow._nashflow", frozen)]
pub struct NativeScenario {
    problem: Arc<Problem>,
    /// The Python game in place of the scenario's, kept across `set`.
    game: Option<Arc<Callables>>,
}

impl NativeScenario {
    /// The problem.
    pub fn problem(&self) -> &Arc<Problem> {
        &self.problem
    }

    fn wrap(problem: Problem) -> Self {
        NativeScenario {
            problem: Arc::new(problem),
            game: None,
        }
    }

    /// `problem` with the Python game `game` in place of its own, when there is one.
    fn attach(py: Python<'_>, problem: Problem, game: Option<Arc<Callables>>) -> PyResult<Self> {
        let problem = match &game {
            None => problem,
            Some(game) => {
                let model: Arc<dyn nashflow::game::Game> = game.clone();
                problem
                    .with_game(model)
                    .map_err(|e| scenario_error(py, &e, None))?
            }
        };
        Ok(NativeScenario {
            problem: Arc::new(problem),
            game,
        })
    }

    /// The exception the Python game raised during the last computation, if any.
    pub fn game_failure(&self) -> Option<PyErr> {
        self.game.as_ref().and_then(|g| g.take_failure())
    }
}

/// Reports every sample's time to `shared` and stops the run once it is asked to.
pub fn watcher(shared: &Shared) -> impl FnMut(&Sample<'_>) -> Flow + Send + '_ {
    |s: &Sample<'_>| {
        shared.reached(s.t);
        Flow::Continue
    }
}

#[pymethods]
impl NativeScenario {
    /// Reads and validates the scenario file at `path`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let built = py.detach(|| Problem::load(&path, &[]));
        built.map(Self::wrap).map_err(|e| {
            let text = nashflow::scenario::read_text(&path, MAX_SCENARIO_BYTES).ok();
            scenario_error(py, &e, text.as_deref())
        })
    }

    /// Validates scenario text.
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &str) -> PyResult<Self> {
        let built = py.detach(|| Problem::from_toml(text));
        built
            .map(Self::wrap)
            .map_err(|e| scenario_error(py, &e, Some(text)))
    }

    /// Validates a scenario given as a dict of sections (the TOML file's structure).
    #[staticmethod]
    fn from_dict(py: Python<'_>, sections: &Bound<'_, PyDict>) -> PyResult<Self> {
        let table = crate::value::to_table(sections, "")?;
        let text = toml::to_string(&table)
            .map_err(|e| PyValueError::new_err(format!("the dict is not a scenario: {e}")))?;
        Self::from_toml(py, &text)
    }

    /// The resolved scenario (every default, draw and generated edge written out).
    fn to_toml(&self) -> String {
        self.problem.to_toml()
    }

    /// This scenario with each `(key, value)` of `changes` set at once (dotted keys, as for
    /// `--set`).
    fn set(&self, py: Python<'_>, changes: Vec<(String, Bound<'_, PyAny>)>) -> PyResult<Self> {
        if changes.len() > MAX_CHANGES {
            return Err(PyValueError::new_err(format!(
                "{} keys set at once, above the limit of {MAX_CHANGES}",
                changes.len()
            )));
        }
        let arguments = changes
            .iter()
            .map(|(key, value)| Ok(format!("{key}={}", crate::value::to_toml(value, key)?)))
            .collect::<PyResult<Vec<String>>>()?;
        let problem = Arc::clone(&self.problem);
        let built = py.detach(move || problem.set(&arguments));
        let problem = built.map_err(|e| scenario_error(py, &e, None))?;
        Self::attach(py, problem, self.game.clone())
    }

    /// This scenario with `game` in place of its `[game]` (same N and m).
    fn with_game(&self, py: Python<'_>, game: PyRef<'_, PythonGame>) -> PyResult<Self> {
        Self::attach(py, (*self.problem).clone(), Some(game.model()))
    }

    /// `[scenario] name`.
    #[getter]
    fn name(&self) -> String {
        self.problem.name().to_owned()
    }

    /// N.
    #[getter]
    fn players(&self) -> usize {
        self.problem.closed_loop().layout().players()
    }

    /// m.
    #[getter]
    fn dim(&self) -> usize {
        self.problem.closed_loop().layout().dim()
    }

    /// n.
    #[getter]
    fn order(&self) -> usize {
        self.problem.closed_loop().layout().order()
    }

    /// `"state"` or `"output"`, or the `algorithm.kind` of a baseline law.
    #[getter]
    fn algorithm(&self) -> &'static str {
        report::algorithm_name(&self.problem)
    }

    /// `simulation.t_end`.
    #[getter]
    fn t_end(&self) -> f64 {
        self.problem.sim().t_end
    }

    /// The reference Nash equilibrium, flat (N·m values).
    fn equilibrium<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let problem = Arc::clone(&self.problem);
        let eq = py.detach(move || report::equilibrium(&problem));
        if let Some(e) = self.game_failure() {
            return Err(e);
        }
        eq.map(|eq| PyArray1::from_vec(py, eq.x))
            .map_err(|e| scenario_error(py, &e, None))
    }

    /// Runs the scenario: a dict of the arrays, the `summary.json` text and `rust_seconds`,
    /// the wall time of the run's Rust part.
    fn run<'py>(&self, py: Python<'py>, progress: bool) -> PyResult<Bound<'py, PyDict>> {
        let problem = Arc::clone(&self.problem);
        let line = progress.then(|| Progress {
            label: problem.name().to_owned(),
            t_end: problem.sim().t_end,
        });
        let ran = interruptible(py, line.as_ref(), |shared| {
            let started = std::time::Instant::now();
            report::run(&problem, &shared.stop, &mut watcher(shared)).map(|ran| {
                let summary = Summary::new(&problem, &ran.equilibrium, &ran.result).to_json();
                (ran, summary, started.elapsed().as_secs_f64())
            })
        })?;
        if let Some(e) = self.game_failure() {
            return Err(e);
        }
        let (ran, summary, seconds) = ran.map_err(|e| match e {
            RunError::Equilibrium(e) => scenario_error(py, &e, None),
            e => run_error(e),
        })?;
        let out = arrays(py, ran.result, ran.equilibrium.x, summary)?;
        // what the run cost in Rust (equilibrium, simulation, summary), for the overhead bench
        out.set_item("rust_seconds", seconds)?;
        Ok(out)
    }

    /// This scenario under the law `law` (`KIND` or `KIND:APPLY`), keeping only the keys of
    /// `[algorithm]` that law reads; a Python game is kept.
    fn for_law(&self, py: Python<'_>, law: &str) -> PyResult<Self> {
        let choice = nashflow::scenario::LawChoice::parse(law)
            .map_err(|e| PyValueError::new_err(format!("law `{law}`: {e}")))?;
        let problem = Arc::clone(&self.problem);
        let built = py.detach(move || problem.for_law(&choice));
        let problem = built.map_err(|e| scenario_error(py, &e, None))?;
        Self::attach(py, problem, self.game.clone())
    }

    /// The law as tables name it, resolved (`KIND`, or `KIND:APPLY`).
    fn law_label(&self) -> String {
        self.problem.law_label()
    }

    /// One row of `compare --laws` as JSON: the run, and `check`'s local picture of it.
    fn law_row(&self, py: Python<'_>, progress: bool) -> PyResult<String> {
        let problem = Arc::clone(&self.problem);
        let line = progress.then(|| Progress {
            label: problem.name().to_owned(),
            t_end: problem.sim().t_end,
        });
        let row = interruptible(py, line.as_ref(), |shared| {
            report::run(&problem, &shared.stop, &mut watcher(shared)).map(|ran| {
                let summary = Summary::new(&problem, &ran.equilibrium, &ran.result);
                let options = nashflow::check::CheckOptions::default()
                    .with_sampling(problem.sim().sampling.clone(), false);
                let checked = problem.closed_loop().check(&options);
                report::law_row(&problem, &summary, &checked)
            })
        })?;
        if let Some(e) = self.game_failure() {
            return Err(e);
        }
        let row = row.map_err(|e| match e {
            RunError::Equilibrium(e) => scenario_error(py, &e, None),
            e => run_error(e),
        })?;
        Ok(row.to_json())
    }

    /// `check --json`'s text, after a confirming run with `run`.
    fn check(&self, py: Python<'_>, run: bool, region: f64, limits: bool) -> PyResult<String> {
        if !(region.is_finite() && region > 0.0) {
            return Err(PyValueError::new_err(format!(
                "region {region}: must be finite and > 0"
            )));
        }
        let problem = Arc::clone(&self.problem);
        let options = nashflow::check::CheckOptions::default()
            .with_region(region)
            .with_sampling(problem.sim().sampling.clone(), limits);
        let checked = interruptible(py, None, |shared| {
            report::check_problem(
                &problem,
                None,
                &options,
                run,
                &shared.stop,
                &mut watcher(shared),
            )
        })?;
        if let Some(e) = self.game_failure() {
            return Err(e);
        }
        checked.map(|c| c.to_json(&problem)).map_err(run_error)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}: {} players, m = {}, order {}, {}-based law)",
            self.problem.name(),
            self.players(),
            self.dim(),
            self.order(),
            self.algorithm()
        )
    }
}

/// The arrays of a run, moved (not copied) into numpy: `t` (T,), `x` (T, N, m), `distance`,
/// `relative_distance`, `estimate_error` (T,), `x_star` (N, m), `estimates` (T, N, N, m) when
/// recorded, and `summary` (the text of `summary.json`).
fn arrays<'py>(
    py: Python<'py>,
    result: SimResult,
    x_star: Vec<f64>,
    summary: String,
) -> PyResult<Bound<'py, PyDict>> {
    let (t, n, m) = (result.times.len(), result.players, result.dim);
    let out = PyDict::new(py);
    out.set_item(
        "relative_distance",
        PyArray1::from_vec(py, result.relative_distance()),
    )?;
    out.set_item("t", PyArray1::from_vec(py, result.times))?;
    out.set_item(
        "x",
        PyArray1::from_vec(py, result.decisions).reshape([t, n, m])?,
    )?;
    out.set_item("distance", PyArray1::from_vec(py, result.distance))?;
    out.set_item(
        "estimate_error",
        PyArray1::from_vec(py, result.estimate_error),
    )?;
    out.set_item("x_star", PyArray1::from_vec(py, x_star).reshape([n, m])?)?;
    if let Some(estimates) = result.estimates {
        out.set_item(
            "estimates",
            PyArray1::from_vec(py, estimates).reshape([t, n, n, m])?,
        )?;
    }
    out.set_item("summary", summary)?;
    Ok(out)
}

/// Refuses one law given twice to `compare` under any spelling: `laws` as given, `labels`
/// the laws the scenario resolved them to ([`nashflow::scenario::distinct_laws`]).
#[pyfunction]
#[pyo3(name = "_distinct_laws")]
pub fn distinct_laws(laws: Vec<String>, labels: Vec<String>) -> PyResult<()> {
    nashflow::scenario::distinct_laws(&laws, &labels)
        .map_err(|e| PyValueError::new_err(format!("compare: {e}")))
}
