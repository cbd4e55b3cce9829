//! The simulation loop: integrates the closed loop (csys) to `t_end`, samples it on a uniform
//! output grid by dense output, and measures convergence to the reference equilibrium x*.
//!
//! Metrics, per sample: the distance ‖x − x*‖ (Euclidean over the whole profile), the
//! estimate error ‖x̂ − 1_N ⊗ x‖ (all N² estimates, self-estimates included), and from them
//! the settling time and a fitted exponential rate (see [`metrics`]). The recorder keeps the
//! decisions, not the estimates.

mod config;
mod continuous;
mod digital;
mod driver;
mod hybrid;
mod messages;
pub mod metrics;
mod outcome;
mod plant;
mod record;

pub use config::SimConfig;
pub use digital::{DigitalPlayer, Measurement, PlayerSnapshot, SampleClock, Scatter};
pub use driver::{Regime, drive};
pub use hybrid::choose_hybrid_method;
pub use outcome::{SimResult, StopKind, StopReason};
pub use plant::PlantSim;
pub use record::{Flow, Observe, Recorder, Sample};

use crate::closed_loop::ClosedLoop;
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::solve::SolveError;
use std::sync::atomic::AtomicBool;

/// Integrates `closed_loop` from `initial` (a full state, see [`StateLayout`](crate::closed_loop::StateLayout)) and measures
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
    if !config.sampling.is_continuous() && closed_loop.layout().full_information() {
        // no estimates, no messages: nothing for a network or a controller to hold
        return Err(SolveError::Setup {
            method: config.solver.method,
            message: format!(
                "the law `{}` reads every player's true decision and sends no messages: \
                 [network] and [controller] do not apply to it",
                closed_loop.law().name()
            ),
        });
    }
    let mut run = || {
        if config.sampling.is_continuous() {
            continuous::simulate(closed_loop, initial, x_star, config, stop, observer)
        } else {
            hybrid::simulate(closed_loop, initial, x_star, config, stop, observer)
        }
    };
    if initial.len() >= crate::solve::stage::PARALLEL_LEN {
        rayon::scope(|_| run())
    } else {
        run()
    }
}

impl crate::closed_loop::DynClosedLoop {
    /// [`simulate`] of the type-erased loop, compiled once here
    /// ([`crate::closed_loop::DynClosedLoop`]).
    ///
    /// # Errors
    /// As [`simulate`].
    pub fn simulate(
        &self,
        initial: &[f64],
        x_star: &[f64],
        config: &SimConfig,
    ) -> Result<SimResult, SolveError> {
        simulate(self, initial, x_star, config)
    }
}
