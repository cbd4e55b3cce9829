//! The simulation loop: integrates the closed loop (csys) to `t_end`, samples it on a uniform
//! output grid by dense output, and measures convergence to the reference equilibrium x*.
//!
//! Metrics, per sample: the distance ‖x − x*‖ (Euclidean over the whole profile), the
//! estimate error ‖x̂ − 1_N ⊗ x‖ (all N² estimates, self-estimates included), and from them
//! the settling time and a fitted exponential rate (see [`metrics`]). The recorder keeps the
//! decisions, not the estimates.

pub mod metrics;

use crate::closed_loop::{ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::solve::{Method, SolveError, SolverConfig, SolverStats, with_integrator};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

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
}

/// Why a run stopped.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum StopReason {
    /// Reached t_end.
    Finished,
    /// The integrator failed (e.g. its step size collapsed).
    SolverFailed {
        /// Time reached.
        t: f64,
        /// What the integrator said.
        message: String,
    },
    /// The state grew past the divergence bound.
    Diverged {
        /// Time reached.
        t: f64,
        /// max |state entry| at that time.
        norm: f64,
    },
    /// The step size collapsed.
    StepSizeTooSmall {
        /// Time reached.
        t: f64,
        /// The last step size.
        h: f64,
    },
    /// The run was interrupted (Ctrl-C, SIGTERM) at the next step after the request.
    Interrupted {
        /// Time reached.
        t: f64,
    },
    /// The state became NaN or infinite.
    NonFinite {
        /// Time reached.
        t: f64,
        /// The first non-finite entry, named.
        block: String,
    },
}

impl StopReason {
    /// True for [`StopReason::Finished`].
    pub fn is_finished(&self) -> bool {
        matches!(self, StopReason::Finished)
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::Finished => f.write_str("finished"),
            StopReason::SolverFailed { t, message } => {
                write!(f, "solver failed at t = {t}: {message}")
            }
            StopReason::NonFinite { t, block } => {
                write!(f, "state became non-finite at t = {t}: {block}")
            }
            StopReason::Diverged { t, norm } => {
                write!(
                    f,
                    "diverged at t = {t}: max |state| = {norm:e} passed the divergence bound"
                )
            }
            StopReason::StepSizeTooSmall { t, h } => {
                write!(f, "step size collapsed to h = {h:e} at t = {t}")
            }
            StopReason::Interrupted { t } => write!(f, "interrupted at t = {t}"),
        }
    }
}

/// The kind of a [`StopReason`], without its data: what `summary.json`'s `stop_kind` holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum StopKind {
    /// Reached t_end.
    Finished,
    /// The integrator failed.
    SolverFailed,
    /// The state grew past the divergence bound.
    Diverged,
    /// The step size collapsed.
    StepSizeTooSmall,
    /// Interrupted.
    Interrupted,
    /// The state became NaN or infinite.
    NonFinite,
}

impl StopKind {
    /// The name scripts read: `finished`, `solver_failed`, `diverged`,
    /// `step_size_too_small`, `interrupted`, `non_finite`.
    pub fn name(self) -> &'static str {
        match self {
            StopKind::Finished => "finished",
            StopKind::SolverFailed => "solver_failed",
            StopKind::Diverged => "diverged",
            StopKind::StepSizeTooSmall => "step_size_too_small",
            StopKind::Interrupted => "interrupted",
            StopKind::NonFinite => "non_finite",
        }
    }
}

impl std::fmt::Display for StopKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl StopReason {
    /// The kind, for scripts.
    pub fn kind(&self) -> StopKind {
        match self {
            StopReason::Finished => StopKind::Finished,
            StopReason::SolverFailed { .. } => StopKind::SolverFailed,
            StopReason::Diverged { .. } => StopKind::Diverged,
            StopReason::StepSizeTooSmall { .. } => StopKind::StepSizeTooSmall,
            StopReason::Interrupted { .. } => StopKind::Interrupted,
            StopReason::NonFinite { .. } => StopKind::NonFinite,
        }
    }

    /// A likely cause and what to try, for failures.
    pub fn hint(&self, method: Method) -> Option<String> {
        match self {
            StopReason::Finished | StopReason::Interrupted { .. } => None,
            StopReason::Diverged { .. } | StopReason::NonFinite { .. } => Some(
                "the closed loop is unstable with these gains or this start: run `nashflow check` \
                 (do the sufficient conditions hold? is the spectral abscissa negative?) or `nashflow tune`"
                    .into(),
            ),
            StopReason::StepSizeTooSmall { .. } | StopReason::SolverFailed { .. } => {
                Some(if method.is_stiff() {
                    "the solution may blow up: check the gains with `nashflow check`, or loosen rtol/atol".into()
                } else {
                    "an explicit method on a stiff problem? try simulation.solver = \"bdf\" (or \"auto\")".into()
                })
            }
        }
    }
}

/// The recorded run.
#[derive(Clone, Debug, PartialEq)]
pub struct SimResult {
    /// N.
    pub players: usize,
    /// m.
    pub dim: usize,
    /// Sample times (a prefix of the grid when the run stopped early).
    pub times: Vec<f64>,
    /// Decisions x at each sample, samples × (N·m), row-major.
    pub decisions: Vec<f64>,
    /// ‖x − x*‖ at each sample.
    pub distance: Vec<f64>,
    /// ‖x̂ − 1_N ⊗ x‖ at each sample.
    pub estimate_error: Vec<f64>,
    /// The full closed-loop state at the last sample.
    pub final_state: Vec<f64>,
    /// Why the run stopped.
    pub stop: StopReason,
    /// The method used.
    pub method: Method,
    /// Integrator counters.
    pub stats: SolverStats,
    /// Wall-clock time of the integration.
    pub wall_seconds: f64,
}

impl SimResult {
    /// Decisions at sample `k` (N·m values).
    pub fn decisions_at(&self, k: usize) -> &[f64] {
        let nm = self.players * self.dim;
        &self.decisions[k * nm..(k + 1) * nm]
    }

    /// ‖x(0) − x*‖.
    pub fn initial_distance(&self) -> f64 {
        self.distance[0]
    }

    /// Distances relative to the initial one (the distances themselves when x(0) = x*).
    pub fn relative_distance(&self) -> Vec<f64> {
        let d0 = self.initial_distance();
        let scale = if d0 > 0.0 { d0 } else { 1.0 };
        self.distance.iter().map(|d| d / scale).collect()
    }
}

/// Integrates `closed_loop` from `initial` (a full state, see [`StateLayout`]) and measures
/// it against the reference equilibrium `x_star`. Never fails: a run that stops early returns
/// what it recorded with the reason in [`SimResult::stop`].
pub fn simulate<G: Game, D: PlayerDynamics>(
    closed_loop: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
) -> Result<SimResult, SolveError> {
    simulate_until(
        closed_loop,
        initial,
        x_star,
        config,
        &AtomicBool::new(false),
    )
}

/// [`simulate`], stopping at the next step once `stop` is set (e.g. by a signal handler), with
/// [`StopReason::Interrupted`] and everything recorded so far.
///
/// A run large enough for parallel passes (right-hand side, stage arithmetic) executes on one
/// of rayon's worker threads, so that those passes are forks of that worker, not jobs sent
/// from outside the pool, each of which would cost a sleep and a wake-up of the calling
/// thread. Smaller runs stay in the calling thread.
pub fn simulate_until<G: Game, D: PlayerDynamics>(
    closed_loop: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    stop: &AtomicBool,
) -> Result<SimResult, SolveError> {
    let run = || simulate_here(closed_loop, initial, x_star, config, stop);
    if initial.len() >= crate::solve::stage::PARALLEL_LEN {
        rayon::scope(|_| run())
    } else {
        run()
    }
}

/// [`simulate_until`] in the calling thread.
fn simulate_here<G: Game, D: PlayerDynamics>(
    closed_loop: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    stop: &AtomicBool,
) -> Result<SimResult, SolveError> {
    let layout = *closed_loop.layout();
    let recorder = Recorder::new(layout, x_star, config.samples);
    let started = Instant::now();
    let mut recorder = recorder;
    recorder.record(0.0, initial);
    let grid = |k: usize| config.t_end * k as f64 / (config.samples - 1) as f64;
    // A right-hand side that is already non-finite at t = 0 (a model's NaN) would only show up
    // as a collapsing step size later: name its block now.
    let mut rate = vec![0.0; layout.len()];
    closed_loop.rhs_into(0.0, initial, &mut rate);
    if let Some(bad) = rate.iter().position(|v| !v.is_finite()) {
        let stop = StopReason::NonFinite {
            t: 0.0,
            block: format!("the time derivative of the {}", layout.block_of(bad)),
        };
        let stats = SolverStats::default();
        return Ok(recorder.finish(initial.to_vec(), stop, config.solver.method, stats, 0.0));
    }
    drop(rate); // at scale every state-sized vector counts: the integrator needs nine

    let (stop, stats, final_state) =
        with_integrator(closed_loop, initial, &config.solver, |integ| {
            // the last recorded sample (returned as the final state)
            let mut last = initial.to_vec();
            let mut next = 1;
            if let Err(e) = integ.set_stop_time(config.t_end) {
                return (failed(e), integ.stats(), last);
            }
            while next < config.samples {
                if let Err(e) = integ.step() {
                    return (failed(e), integ.stats(), last);
                }
                let t = integ.t();
                if stop.load(Ordering::Relaxed) {
                    return (StopReason::Interrupted { t }, integ.stats(), last);
                }
                let norm = max_abs(integ.state());
                if !norm.is_finite() {
                    let bad = integ.state().iter().position(|v| !v.is_finite());
                    let stop = StopReason::NonFinite {
                        t,
                        block: layout.block_of(bad.unwrap_or(0)).to_string(),
                    };
                    return (stop, integ.stats(), last);
                }
                if norm > config.divergence_bound {
                    return (StopReason::Diverged { t, norm }, integ.stats(), last);
                }
                while next < config.samples && grid(next) <= t {
                    let tk = if next == config.samples - 1 {
                        config.t_end
                    } else {
                        grid(next)
                    };
                    if tk >= t {
                        last.copy_from_slice(integ.state());
                    } else if let Err(e) = integ.interpolate_into(tk, &mut last) {
                        return (failed(e), integ.stats(), last);
                    }
                    recorder.record(tk, &last);
                    next += 1;
                }
            }
            (StopReason::Finished, integ.stats(), last)
        })?;
    Ok(recorder.finish(
        final_state,
        stop,
        config.solver.method,
        stats,
        started.elapsed().as_secs_f64(),
    ))
}

/// max_i |v_i|, or NaN when an entry is not finite, in one pass with four lanes.
fn max_abs(v: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 4];
    let mut finite = true;
    let mut quads = v.chunks_exact(4);
    for q in &mut quads {
        for (m, x) in lanes.iter_mut().zip(q) {
            let a = x.abs();
            finite &= a <= f64::MAX;
            *m = if a > *m { a } else { *m };
        }
    }
    for x in quads.remainder() {
        let a = x.abs();
        finite &= a <= f64::MAX;
        lanes[0] = if a > lanes[0] { a } else { lanes[0] };
    }
    if finite {
        lanes.into_iter().fold(0.0, f64::max)
    } else {
        f64::NAN
    }
}

fn failed(e: SolveError) -> StopReason {
    match e {
        SolveError::StepSizeTooSmall { t, h, .. } => StopReason::StepSizeTooSmall { t, h },
        SolveError::Step { t, message, .. } => StopReason::SolverFailed { t, message },
        SolveError::Setup { message, .. } => StopReason::SolverFailed { t: 0.0, message },
    }
}

/// Keeps decisions and metrics of each sample (not the estimates: N²·m per sample is too much
/// at scale).
struct Recorder<'a> {
    layout: StateLayout,
    x_star: &'a [f64],
    times: Vec<f64>,
    decisions: Vec<f64>,
    distance: Vec<f64>,
    estimate_error: Vec<f64>,
}

impl<'a> Recorder<'a> {
    fn new(layout: StateLayout, x_star: &'a [f64], samples: usize) -> Self {
        let nm = layout.players() * layout.dim();
        Recorder {
            layout,
            x_star,
            times: Vec::with_capacity(samples),
            decisions: Vec::with_capacity(samples * nm),
            distance: Vec::with_capacity(samples),
            estimate_error: Vec::with_capacity(samples),
        }
    }

    fn record(&mut self, t: f64, state: &[f64]) {
        let l = &self.layout;
        let mut dist2 = 0.0;
        let mut est2 = 0.0;
        for i in Player::all(l.players()) {
            let xi = &state[l.decision(i)];
            self.decisions.extend_from_slice(xi);
            let m = l.dim();
            for (k, &v) in xi.iter().enumerate() {
                dist2 += (v - self.x_star[i.index() * m + k]).powi(2);
            }
            for j in Player::all(l.players()) {
                let xj = &state[l.decision(j)];
                for (e, x) in state[l.estimate(i, j)].iter().zip(xj) {
                    est2 += (e - x).powi(2);
                }
            }
        }
        self.times.push(t);
        self.distance.push(dist2.sqrt());
        self.estimate_error.push(est2.sqrt());
    }

    fn finish(
        self,
        final_state: Vec<f64>,
        stop: StopReason,
        method: Method,
        stats: SolverStats,
        wall_seconds: f64,
    ) -> SimResult {
        SimResult {
            players: self.layout.players(),
            dim: self.layout.dim(),
            times: self.times,
            decisions: self.decisions,
            distance: self.distance,
            estimate_error: self.estimate_error,
            final_state,
            stop,
            method,
            stats,
            wall_seconds,
        }
    }
}
