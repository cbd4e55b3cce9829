//! What a run is asked to do: its final time, output grid, solver, divergence bound and
//! sampling (messages, a digital controller).

use crate::sampled::Sampling;
use crate::solve::{Method, SolverConfig};

/// What the simulation is asked to do.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// Final time (> 0).
    pub t_end: f64,
    /// Points of the output grid, t_k = t_end·k/(samples − 1), including 0 and t_end (≥ 2).
    pub samples: usize,
    /// Integration method and tolerances.
    pub solver: SolverConfig,
    /// The run stops as diverged when any state entry exceeds this in absolute value.
    pub divergence_bound: f64,
    /// Record every player's estimates x̂ at each sample (kept as the result's `estimates`).
    pub record_estimates: bool,
    /// Messages and a digital controller (default: neither, the paper's continuous loop).
    pub sampling: Sampling,
}

impl Default for SimConfig {
    /// t_end = 10, 2001 samples, [`SolverConfig::default`], divergence bound 10¹⁰.
    fn default() -> Self {
        SimConfig {
            t_end: 10.0,
            samples: 2001,
            solver: SolverConfig::default(),
            divergence_bound: 1e10,
            record_estimates: false,
            sampling: Sampling::default(),
        }
    }
}

impl SimConfig {
    /// The time of output sample k of `samples` on the uniform grid over [0, t_end] (the last
    /// one exactly t_end).
    pub fn sample_time(&self, k: usize) -> f64 {
        if k + 1 >= self.samples {
            self.t_end
        } else {
            self.t_end * k as f64 / (self.samples - 1) as f64
        }
    }

    /// The defaults with final time `t_end`.
    /// # Examples
    ///
    /// ```
    /// use nashflow::sim::SimConfig;
    /// use nashflow::solve::Method;
    ///
    /// let c = SimConfig::new(50.0).samples(11).method(Method::BdfKrylov).tolerances(1e-6, 1e-9);
    /// assert_eq!((c.t_end, c.samples, c.solver.rtol), (50.0, 11, 1e-6));
    /// assert_eq!(SimConfig::default().solver.method, Method::Dopri5);
    /// ```
    pub fn new(t_end: f64) -> Self {
        SimConfig {
            t_end,
            ..SimConfig::default()
        }
    }

    /// With `samples` points on the output grid.
    pub fn samples(mut self, samples: usize) -> Self {
        self.samples = samples;
        self
    }

    /// With the integration method `method`.
    pub fn method(mut self, method: Method) -> Self {
        self.solver.method = method;
        self
    }

    /// With relative and absolute tolerances.
    pub fn tolerances(mut self, rtol: f64, atol: f64) -> Self {
        self.solver.rtol = rtol;
        self.solver.atol = vec![atol];
        self
    }
}
