//! `summary.json`: what one run of a [`Problem`] came to.

use super::{SETTLING_TOLERANCE, algorithm_name, distributed, rows};
use crate::game::Equilibrium;
use crate::scenario::Problem;
use crate::sim::{SimResult, StopKind, metrics};
use serde::Serialize;

/// `summary.json`: the scenario, the reference equilibrium, the final state, convergence, the
/// gains, the solver's statistics and, for sampled loops, what the network and the controller
/// did. The keys are a contract (the README's "Output folders"): extend, never rename.
#[derive(Serialize, Debug, Clone)]
pub struct Summary {
    /// `[scenario] name`.
    pub scenario: String,
    /// `"state"` or `"output"`, or the `algorithm.kind` of another law.
    pub algorithm: String,
    /// False for a law that reads every player's true decision (`gradient-play`, the
    /// full-information reference), which is not distributed.
    pub distributed: bool,
    /// N.
    pub players: usize,
    /// m.
    pub dim: usize,
    /// n, the order of the dynamics.
    pub order: usize,
    /// `simulation.t_end`.
    pub t_end: f64,
    /// The reference Nash equilibrium x*, N rows of m.
    pub equilibrium: Vec<Vec<f64>>,
    /// ‖F(x*)‖ at the solved equilibrium.
    pub equilibrium_residual: f64,
    /// ‖x(0) − x*‖.
    pub initial_distance: f64,
    /// The last sample.
    #[serde(rename = "final")]
    pub last: Final,
    /// The run finished and settled (relative distance ≤ [`SETTLING_TOLERANCE`] for good).
    pub converged: bool,
    /// When the relative distance fell below [`SETTLING_TOLERANCE`] for good.
    pub settling_time: Option<f64>,
    /// The exponential rate fitted to the distance (1/time unit).
    pub convergence_rate: Option<f64>,
    /// Why the run stopped, in words.
    pub stop_reason: String,
    /// Why the run stopped, as a word scripts can match.
    pub stop_kind: StopKind,
    /// What to try when the run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hint: Option<String>,
    /// The gains the law ran with.
    pub gains: GainsSummary,
    /// The integrator and its statistics.
    pub solver: Solver,
    /// With `[network]` or `[controller]`: what the network carried.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub network: Option<crate::sampled::NetworkStats>,
    /// With `[controller]`: what the digital controller did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller: Option<crate::sampled::ControllerStats>,
    /// A run of separate agent processes (`nashflow launch`): each agent's own counters.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agents: Option<serde_json::Value>,
}

/// `summary.json`'s `final`: the last sample.
#[derive(Serialize, Debug, Clone)]
pub struct Final {
    /// Its time.
    pub t: f64,
    /// The decisions, N rows of m.
    pub x: Vec<Vec<f64>>,
    /// ‖x − x*‖.
    pub distance: f64,
    /// ‖x − x*‖ / ‖x(0) − x*‖.
    pub relative_distance: f64,
    /// ‖x̂ − 1⊗x‖, how far the estimates are from the true profile.
    pub estimate_error: f64,
}

/// `summary.json`'s `gains`.
#[derive(Serialize, Debug, Clone)]
pub struct GainsSummary {
    /// How a first-order law drives the players (`direct` | `cascade`), for such a law.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub apply: Option<String>,
    /// α1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha1: Option<f64>,
    /// α2 (the paper's laws).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha2: Option<f64>,
    /// α3.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha3: Option<f64>,
    /// ε (the paper's laws, and a cascade).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eps: Option<f64>,
    /// The coefficients k of the Hurwitz polynomial (the paper's laws).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k: Option<Vec<f64>>,
    /// μ of the observer (o.al).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    /// β of the observer (o.al), when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub beta: Option<Vec<f64>>,
}

/// `summary.json`'s `solver`.
#[derive(Serialize, Debug, Clone)]
pub struct Solver {
    /// The method that ran (`auto` resolved).
    pub method: String,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Accepted steps.
    pub steps: usize,
    /// Rejected steps.
    pub rejected_steps: usize,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Jacobian evaluations.
    pub jacobian_evaluations: usize,
    /// Jacobian-vector products.
    pub jvp_evaluations: usize,
    /// Wall time of the integration.
    pub wall_seconds: f64,
}

impl Summary {
    /// The summary of `result` for `scenario` against the reference `eq`.
    pub fn new(scenario: &Problem, eq: &Equilibrium, result: &SimResult) -> Summary {
        let last = result.times.len() - 1;
        let rel = result.relative_distance();
        let settling_time = metrics::settling_time(&result.times, &rel, SETTLING_TOLERANCE);
        let cl = scenario.closed_loop();
        let g = &scenario.spec().algorithm;
        Summary {
            scenario: scenario.spec().scenario.name.clone(),
            algorithm: algorithm_name(scenario).into(),
            distributed: distributed(scenario),
            players: result.players,
            dim: result.dim,
            order: cl.law().order(),
            t_end: scenario.sim().t_end,
            equilibrium: rows(&eq.x, result.dim),
            equilibrium_residual: eq.residual,
            initial_distance: result.initial_distance(),
            last: Final {
                t: result.times[last],
                x: rows(result.decisions_at(last), result.dim),
                distance: result.distance[last],
                relative_distance: rel[last],
                estimate_error: result.estimate_error[last],
            },
            converged: result.stop.is_finished() && settling_time.is_some(),
            settling_time,
            convergence_rate: metrics::convergence_rate(&result.times, &result.distance),
            stop_reason: result.stop.to_string(),
            stop_kind: result.stop.kind(),
            hint: result.stop.hint(result.method),
            gains: GainsSummary {
                apply: g.apply.clone(),
                alpha1: g.alpha1,
                alpha2: g.alpha2,
                alpha3: g.alpha3,
                eps: g.eps,
                k: g.k.clone(),
                mu: cl.observer().map(|o| o.mu()),
                beta: scenario.spec().algorithm.beta.clone(),
            },
            solver: Solver {
                method: result.method.name().into(),
                rtol: scenario.sim().solver.rtol,
                atol: scenario.sim().solver.atol[0],
                steps: result.stats.steps,
                rejected_steps: result.stats.rejected_steps,
                rhs_evaluations: result.stats.rhs_evaluations,
                jacobian_evaluations: result.stats.jacobian_evaluations,
                jvp_evaluations: result.stats.jvp_evaluations,
                wall_seconds: result.wall_seconds,
            },
            network: result.network,
            controller: result.controller,
            agents: None,
        }
    }

    /// The text of `summary.json` (pretty JSON, ending in a newline).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a summary serialises") + "\n"
    }
}
