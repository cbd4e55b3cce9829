//! The simulation loop: integrates the closed loop (csys) to `t_end`, samples it on a uniform
//! output grid by dense output, and measures convergence to the reference equilibrium x*.
//!
//! Metrics, per sample: the distance ‖x − x*‖ (Euclidean over the whole profile), the
//! estimate error ‖x̂ − 1_N ⊗ x‖ (all N² estimates, self-estimates included), and from them
//! the settling time and a fitted exponential rate (see [`metrics`]). The recorder keeps the
//! decisions, not the estimates.

mod digital;
mod driver;
mod hybrid;
mod messages;
pub mod metrics;
mod plant;

pub use digital::{DigitalPlayer, Measurement, SampleClock, Scatter};
pub use hybrid::choose_hybrid_method;
pub use plant::PlantSim;

use crate::closed_loop::{ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::sampled::{ControllerStats, NetworkStats, Sampling};
use crate::solve::{
    Integrator, Method, OdeSystem, SolveError, SolverConfig, SolverStats, with_integrator,
};
use driver::{Driver, Regime, drive};
use std::sync::atomic::AtomicBool;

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
    /// Record every player's estimates x̂ at each sample ([`SimResult::estimates`]).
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

/// What an observer of a run sees at each recorded sample.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    /// The sample's time.
    pub t: f64,
    /// The run's final time.
    pub t_end: f64,
    /// The full closed-loop state at `t`.
    pub state: &'a [f64],
    /// ‖x(t) − x*‖.
    pub distance: f64,
    /// Integrator steps so far.
    pub steps: usize,
}

/// An observer's answer: go on, or stop the run here ([`StopReason::Stopped`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// Stop, keeping what was recorded.
    Stop,
}

/// Watches a run sample by sample (progress, logging, early stop); it reads the sample and
/// cannot change the run otherwise. Closures `FnMut(&Sample) -> Flow` are observers.
pub trait Observe: Send {
    /// Called at every recorded sample after the first.
    fn observe(&mut self, sample: &Sample<'_>) -> Flow;
}

impl<F: FnMut(&Sample<'_>) -> Flow + Send> Observe for F {
    fn observe(&mut self, sample: &Sample<'_>) -> Flow {
        self(sample)
    }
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
    /// An observer asked the run to stop ([`Flow::Stop`]).
    Stopped {
        /// Time reached.
        t: f64,
    },
    /// The integrator took `simulation.max_steps` steps before t_end.
    StepLimit {
        /// Time reached.
        t: f64,
        /// The cap.
        steps: usize,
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
            StopReason::StepLimit { t, steps } => {
                write!(
                    f,
                    "reached the cap of {steps} steps (simulation.max_steps) at t = {t}"
                )
            }
            StopReason::Interrupted { t } => write!(f, "interrupted at t = {t}"),
            StopReason::Stopped { t } => write!(f, "stopped by its observer at t = {t}"),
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
    /// The step cap was reached.
    StepLimit,
    /// Interrupted.
    Interrupted,
    /// Stopped by an observer.
    Stopped,
    /// The state became NaN or infinite.
    NonFinite,
}

impl StopKind {
    /// The name scripts read: `finished`, `solver_failed`, `diverged`,
    /// `step_size_too_small`, `step_limit`, `interrupted`, `stopped`, `non_finite`.
    /// # Examples
    ///
    /// ```
    /// use nashflow::sim::{StopKind, StopReason};
    ///
    /// let stop = StopReason::Diverged { t: 1.0, norm: 1e12 };
    /// assert_eq!(stop.kind(), StopKind::Diverged);
    /// assert_eq!(stop.kind().name(), "diverged");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            StopKind::Finished => "finished",
            StopKind::SolverFailed => "solver_failed",
            StopKind::Diverged => "diverged",
            StopKind::StepSizeTooSmall => "step_size_too_small",
            StopKind::StepLimit => "step_limit",
            StopKind::Interrupted => "interrupted",
            StopKind::Stopped => "stopped",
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
            StopReason::StepLimit { .. } => StopKind::StepLimit,
            StopReason::Interrupted { .. } => StopKind::Interrupted,
            StopReason::Stopped { .. } => StopKind::Stopped,
            StopReason::NonFinite { .. } => StopKind::NonFinite,
        }
    }

    /// A likely cause and what to try, for failures.
    pub fn hint(&self, method: Method) -> Option<String> {
        match self {
            StopReason::Finished | StopReason::Interrupted { .. } | StopReason::Stopped { .. } => {
                None
            }
            StopReason::Diverged { .. } | StopReason::NonFinite { .. } => Some(
                "the closed loop is unstable with these gains or this start: run `nashflow check` \
                 (do the sufficient conditions hold? is the spectral abscissa negative?) or `nashflow tune`"
                    .into(),
            ),
            StopReason::StepLimit { steps, .. } => Some(if method.is_stiff() {
                format!(
                    "raise simulation.max_steps (now {steps}) or shorten simulation.t_end; a rate this slow may mean loose gains: see `nashflow check`"
                )
            } else {
                format!(
                    "raise simulation.max_steps (now {steps}), or, if the steps are tiny, the problem is stiff for an explicit method: try simulation.solver = \"bdf\" (or \"auto\")"
                )
            }),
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
    /// With [`SimConfig::record_estimates`]: x̂ at each sample, samples × (N·N·m), row-major
    /// by holder i, then the player j estimated, then the component.
    pub estimates: Option<Vec<f64>>,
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
    /// What the network carried, for a run with messages or a digital controller.
    pub network: Option<NetworkStats>,
    /// What the digital controller did, if there is one.
    pub controller: Option<ControllerStats>,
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
/// it against the reference equilibrium `x_star`. A run that stops early (diverged, step
/// size collapsed, …) is not an error: it returns what it recorded with the reason in
/// [`SimResult::stop`].
///
/// # Errors
/// [`SolveError::Setup`] when the integrator cannot be set up.
/// # Examples
///
/// ```
/// use nashflow::prelude::*;
///
/// let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)])?;
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
///     MarketPrice { p0: 10.0, p1: 0.1 },
///     1,
/// )?;
/// let law = StateLaw::new(Gains::new(2.0, 1.0, 5.0, 2.0), HurwitzPolynomial::binomial(1, 1.0))?;
/// let cl = ClosedLoop::new(graph, game, Integrator::new(2)?, law)?;
/// let eq = solve_equilibrium(cl.game(), &NewtonOptions::default())?;
/// let y0 = cl.initial_state().decisions(&[0.0, 0.0])?.build();
/// let run = simulate(&cl, &y0, &eq.x, &SimConfig::new(60.0).samples(61))?;
/// assert!(run.stop.is_finished() && run.times.len() == 61);
/// assert!(run.relative_distance()[60] < 1e-3); // at the Nash equilibrium
/// # Ok::<(), nashflow::Error>(())
/// ```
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

/// [`simulate`], showing every recorded sample to `observer`, which may stop the run early
/// ([`StopReason::Stopped`]).
///
/// # Errors
/// As [`simulate`].
///
/// # Examples
///
/// ```
/// use nashflow::prelude::*;
///
/// let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)])?;
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
///     MarketPrice { p0: 10.0, p1: 0.1 },
///     1,
/// )?;
/// let law = StateLaw::new(Gains::new(2.0, 1.0, 5.0, 2.0), HurwitzPolynomial::binomial(1, 1.0))?;
/// let cl = ClosedLoop::new(graph, game, Integrator::new(2)?, law)?;
/// let eq = solve_equilibrium(cl.game(), &NewtonOptions::default())?;
/// let y0 = cl.initial_state().decisions(&[0.0, 0.0])?.build();
/// // stop as soon as the distance to the NE is below 1 % of where it started
/// let d0 = eq.x.iter().map(|v| v * v).sum::<f64>().sqrt();
/// let mut seen = 0;
/// let run = simulate_observed(&cl, &y0, &eq.x, &SimConfig::new(100.0), &mut |s: &Sample<'_>| {
///     seen += 1;
///     if s.distance < 0.01 * d0 { Flow::Stop } else { Flow::Continue }
/// })?;
/// assert!(matches!(run.stop, StopReason::Stopped { .. }));
/// assert_eq!(run.times.len(), seen + 1);
/// assert!(*run.distance.last().unwrap() < 0.01 * d0);
/// # Ok::<(), nashflow::Error>(())
/// ```
pub fn simulate_observed<G: Game, D: PlayerDynamics>(
    closed_loop: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    observer: &mut dyn Observe,
) -> Result<SimResult, SolveError> {
    let stop = AtomicBool::new(false);
    simulate_with(closed_loop, initial, x_star, config, &stop, observer)
}

/// Observes nothing.
fn unobserved(_: &Sample<'_>) -> Flow {
    Flow::Continue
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
    simulate_with(closed_loop, initial, x_star, config, stop, &mut unobserved)
}

/// The general form: [`simulate_until`] (stopped when `stop` is set) with an `observer` of
/// every recorded sample, as [`simulate_observed`].
///
/// # Errors
/// As [`simulate`].
pub fn simulate_with<G: Game, D: PlayerDynamics>(
    closed_loop: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    stop: &AtomicBool,
    observer: &mut dyn Observe,
) -> Result<SimResult, SolveError> {
    let mut run = || simulate_here(closed_loop, initial, x_star, config, stop, observer);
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
    observer: &mut dyn Observe,
) -> Result<SimResult, SolveError> {
    if !config.sampling.is_continuous() {
        return hybrid::simulate(closed_loop, initial, x_star, config, stop, observer);
    }
    let layout = *closed_loop.layout();
    let mut driver = Driver::new((layout, x_star), config, initial, stop, observer);
    // A right-hand side that is already non-finite at t = 0 (a model's NaN) would only show up
    // as a collapsing step size later: name its block now.
    if let Some(stop) = non_finite_at_start(closed_loop, initial, &layout) {
        let ended = (initial.to_vec(), stop, SolverStats::default());
        return Ok(driver.finish(ended, None));
    }
    let ended = with_integrator(closed_loop, initial, &config.solver, |integ| {
        let mut regime = Continuous {
            integ,
            layout,
            last: initial.to_vec(),
        };
        let stop = drive(&mut regime, &mut driver);
        (regime.last, stop, regime.integ.stats())
    })?;
    Ok(driver.finish(ended, None))
}

/// The paper's continuous loop (csys)/(csys1): one integration to t_end, the grid sampled by
/// dense output; no events between.
struct Continuous<'i> {
    integ: &'i mut dyn Integrator,
    layout: StateLayout,
    /// The last recorded sample (returned as the final state).
    last: Vec<f64>,
}

impl Regime for Continuous<'_> {
    fn at_event(&mut self, _: f64, _: &mut Driver<'_>) -> Result<(), StopReason> {
        Ok(())
    }

    fn next_event(&self) -> f64 {
        f64::INFINITY
    }

    fn advance(&mut self, _: f64, t_end: f64, driver: &mut Driver<'_>) -> Result<(), StopReason> {
        let integ = &mut *self.integ;
        integ.set_stop_time(t_end).map_err(failed)?;
        while driver.next_time().is_some() {
            integ.step().map_err(failed)?;
            let t = integ.t();
            driver.check(t, integ.state(), |k| self.layout.block_of(k).to_string())?;
            while let Some(tk) = driver.next_time().filter(|&g| g <= t) {
                if tk >= t {
                    self.last.copy_from_slice(integ.state());
                } else {
                    integ.interpolate_into(tk, &mut self.last).map_err(failed)?;
                }
                driver.record(&self.last, integ.stats().steps)?;
            }
        }
        Ok(())
    }
}

/// A right-hand side already non-finite at the start (a model's NaN), named by block.
fn non_finite_at_start<S: OdeSystem>(
    system: &S,
    state: &[f64],
    layout: &StateLayout,
) -> Option<StopReason> {
    let mut rate = vec![0.0; state.len()];
    system.rhs_into(0.0, state, &mut rate);
    let bad = rate.iter().position(|v| !v.is_finite())?;
    Some(StopReason::NonFinite {
        t: 0.0,
        block: format!("the time derivative of the {}", layout.block_of(bad)),
    })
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
        SolveError::StepLimit { t, steps, .. } => StopReason::StepLimit { t, steps },
        SolveError::Step { t, message, .. } => StopReason::SolverFailed { t, message },
        SolveError::Setup { message, .. } => StopReason::SolverFailed { t: 0.0, message },
    }
}

/// Keeps decisions and metrics of each sample, and the estimates when asked (N²·m per sample:
/// too much at scale to keep by default): what a run records on its output grid, also for a
/// run assembled from separate processes' traces.
pub struct Recorder<'a> {
    layout: StateLayout,
    x_star: &'a [f64],
    times: Vec<f64>,
    decisions: Vec<f64>,
    distance: Vec<f64>,
    estimate_error: Vec<f64>,
    estimates: Option<Vec<f64>>,
}

impl<'a> Recorder<'a> {
    /// A recorder for states of `layout` measured against `x_star`, with room for `samples`
    /// samples, keeping the estimates if `estimates`.
    pub fn new(layout: StateLayout, x_star: &'a [f64], samples: usize, estimates: bool) -> Self {
        let nm = layout.players() * layout.dim();
        Recorder {
            layout,
            x_star,
            times: Vec::with_capacity(samples),
            decisions: Vec::with_capacity(samples * nm),
            distance: Vec::with_capacity(samples),
            estimate_error: Vec::with_capacity(samples),
            estimates: estimates.then(|| Vec::with_capacity(samples * layout.players() * nm)),
        }
    }

    /// Records the closed-loop state `state` at `t`.
    pub fn record(&mut self, t: f64, state: &[f64]) {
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
        if let Some(estimates) = &mut self.estimates {
            let start = l.estimates_offset();
            let len = l.players() * l.players() * l.dim();
            estimates.extend_from_slice(&state[start..start + len]);
        }
    }

    /// The recorded run, ending at `final_state` for `stop`.
    pub fn finish(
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
            estimates: self.estimates,
            final_state,
            stop,
            method,
            stats,
            wall_seconds,
            network: None,
            controller: None,
        }
    }
}
