//! A game whose pseudo-gradient is a Python callable (`nashflow.Game.from_python`): the slow
//! path, for models that exist only in Python.
//!
//! Player i's gradient ∇_{x_i}J_i is `gradient(i, x)` with i 0-based and x the (N, m)
//! profile as player i sees it (its own decision and its estimates of the others, eq.
//! (s.alga)); the directional derivative the stiff integrators and the equilibrium solver
//! need is a central difference of two such calls. Each call takes the GIL and allocates: a
//! right-hand-side evaluation costs N Python calls. The first exception a callable raises
//! (or a result of the wrong shape) is kept, every later evaluation
//! returns NaN so that the run stops, and the exception is raised when the run returns.

use nashflow::game::{Game, View};
use nashflow::graph::Player;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// A Python game, as `Scenario.with_game` takes it.
#[pyclass(name = "_PythonGame", module = "nashflow._nashflow", frozen)]
pub struct PythonGame {
    model: std::sync::Arc<Callables>,
}

impl PythonGame {
    /// The game, for the closed loop.
    pub fn model(&self) -> std::sync::Arc<Callables> {
        std::sync::Arc::clone(&self.model)
    }
}

#[pymethods]
impl PythonGame {
    /// `players` players with decisions in R^`dim`, gradient `gradient(i, x)` and, when
    /// given, cost `cost(i, x)`.
    #[new]
    #[pyo3(signature = (players, dim, gradient, cost=None))]
    fn new(
        players: usize,
        dim: usize,
        gradient: Bound<'_, PyAny>,
        cost: Option<Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let max = nashflow::scenario::MAX_PLAYERS;
        if players == 0 || i64::try_from(players).map_or(true, |p| p > max) {
            return Err(PyValueError::new_err(format!(
                "players = {players}: must be between 1 and {max}"
            )));
        }
        if dim == 0 || dim > MAX_DIM {
            return Err(PyValueError::new_err(format!(
                "dim = {dim}: must be between 1 and {MAX_DIM}"
            )));
        }
        for (name, f) in [("gradient", Some(&gradient)), ("cost", cost.as_ref())] {
            if let Some(f) = f
                && !f.is_callable()
            {
                return Err(PyTypeError::new_err(format!("{name} must be callable")));
            }
        }
        Ok(PythonGame {
            model: std::sync::Arc::new(Callables {
                players,
                dim,
                gradient: gradient.unbind(),
                cost: cost.map(Bound::unbind),
                failure: Mutex::new(None),
                calls: AtomicU64::new(0),
            }),
        })
    }

    /// Calls of the gradient so far.
    #[getter]
    fn calls(&self) -> u64 {
        self.model.calls.load(Ordering::Relaxed)
    }
}

/// The largest decision dimension of a Python game (as the scenario's bound on states).
const MAX_DIM: usize = 1 << 16;

/// The callables and what their calls did.
pub struct Callables {
    players: usize,
    dim: usize,
    gradient: Py<PyAny>,
    cost: Option<Py<PyAny>>,
    failure: Mutex<Option<PyErr>>,
    calls: AtomicU64,
}

impl Callables {
    /// The first exception a callable raised, taken (so that a rerun starts clean).
    pub fn take_failure(&self) -> Option<PyErr> {
        self.failure
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
    }

    fn failed(&self) -> bool {
        self.failure
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some()
    }

    fn fail(&self, err: PyErr) {
        let mut slot = self.failure.lock().unwrap_or_else(|e| e.into_inner());
        slot.get_or_insert(err);
    }

    /// The profile player `i` sees, flat: its own decision, its estimates of the others.
    fn profile(&self, view: &View<'_>) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.players * self.dim);
        for j in Player::all(self.players) {
            x.extend_from_slice(view.decision(j));
        }
        x
    }

    /// `gradient(i, x)` into `out`, or the failure kept and NaN written.
    fn call_gradient(&self, player: Player, x: Vec<f64>, out: &mut [f64]) {
        if self.failed() {
            out.fill(f64::NAN);
            return;
        }
        self.calls.fetch_add(1, Ordering::Relaxed);
        let outcome = Python::attach(|py| -> PyResult<()> {
            let x = PyArray1::from_vec(py, x).reshape([self.players, self.dim])?;
            let g = self.gradient.bind(py).call1((player.index(), x))?;
            let values: Vec<f64> = match g.extract::<PyReadonlyArray1<'_, f64>>() {
                Ok(array) => array.as_slice()?.to_vec(),
                Err(_) => g.extract().map_err(|_| {
                    PyTypeError::new_err(format!(
                        "gradient({}, x) returned {}: expected {} floats",
                        player.index(),
                        g.get_type().name().map_or("?".into(), |n| n.to_string()),
                        self.dim
                    ))
                })?,
            };
            if values.len() != self.dim {
                return Err(PyValueError::new_err(format!(
                    "gradient({}, x) returned {} values, expected m = {}",
                    player.index(),
                    values.len(),
                    self.dim
                )));
            }
            out.copy_from_slice(&values);
            Ok(())
        });
        if let Err(e) = outcome {
            self.fail(e);
            out.fill(f64::NAN);
        }
    }
}

impl Game for Callables {
    fn players(&self) -> usize {
        self.players
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn cost(&self, view: &View<'_>) -> f64 {
        let Some(cost) = &self.cost else {
            return f64::NAN;
        };
        let x = self.profile(view);
        let outcome = Python::attach(|py| -> PyResult<f64> {
            let x = PyArray1::from_vec(py, x).reshape([self.players, self.dim])?;
            cost.bind(py).call1((view.player().index(), x))?.extract()
        });
        outcome.unwrap_or_else(|e| {
            self.fail(e);
            f64::NAN
        })
    }

    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
        self.call_gradient(view.player(), self.profile(view), out);
    }

    fn gradient_jvp_into(&self, view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
        // central difference: error O(h²) relative to the curvature, h scaled to x and d
        let x = self.profile(view);
        let d = self.profile(direction);
        // diffsol finds the Jacobian's sparsity by JVPs along NaN directions: the entries a
        // NaN reaches depend on it. Python's gradient is opaque, so every entry does.
        if d.iter().any(|v| !v.is_finite()) {
            out.fill(f64::NAN);
            return;
        }
        let scale = |v: &[f64]| v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let (xs, ds) = (scale(&x).max(1.0), scale(&d));
        if ds == 0.0 {
            out.fill(0.0);
            return;
        }
        let h = f64::EPSILON.cbrt() * xs / ds;
        let shifted =
            |sign: f64| -> Vec<f64> { x.iter().zip(&d).map(|(x, d)| x + sign * h * d).collect() };
        let mut minus = vec![0.0; self.dim];
        self.call_gradient(view.player(), shifted(1.0), out);
        self.call_gradient(view.player(), shifted(-1.0), &mut minus);
        for (o, m) in out.iter_mut().zip(&minus) {
            *o = (*o - m) / (2.0 * h);
        }
    }

    fn kind(&self) -> &'static str {
        "python"
    }
}
