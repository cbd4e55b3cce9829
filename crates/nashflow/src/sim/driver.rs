//! The one event loop every run goes through, and the seam where runs differ.
//!
//! A run is a sequence of event instants 0 = t_0 < t_1 < … ≤ t_end. At each instant a
//! [`Regime`] does what is due there (sends, arrivals, switches of the topology, a digital
//! controller's samples), says when its next event is, and advances the loop to it; the loop
//! is smooth in between. The [`Driver`] owns what is the same for every regime: the uniform
//! output grid and the [`Recorder`] of its samples, the observer that may stop the run, the
//! interrupt flag, the divergence bound, and the assembly of the [`SimResult`].
//!
//! The regimes: the paper's continuous loop (one event, at t_end), a synchronous network
//! integrated as one system, players integrated apart between their own events, and digital
//! controllers (the hybrid and held-message modules beside this one).

use super::config::SimConfig;
use super::outcome::{SimResult, StopReason};
use super::record::{Flow, Observe, Recorder, Sample, max_abs};
use crate::closed_loop::StateLayout;
use crate::sampled::{HeldInbox, Post};
use crate::solve::{OdeSystem, SolverStats};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What differs between runs: the events and how the loop advances between them, given the
/// context `C` that records what happens (the in-process `Driver`; an agent's own trace).
pub trait Regime<C: ?Sized> {
    /// Why a run stops before its end.
    type Stop;

    /// Does everything due at `t`: the start (t = 0), then each instant [`Regime::advance`]
    /// reached. Records the grid points up to `t` that are known once it is done.
    ///
    /// # Errors
    /// Why the run stops here.
    fn at_event(&mut self, t: f64, context: &mut C) -> Result<(), Self::Stop>;

    /// The time of the next event after the instant just done (∞ when there is none).
    fn next_event(&self) -> f64;

    /// Advances the loop from the event at `t` to the next one at `t_next`, recording the
    /// grid points it passes.
    ///
    /// # Errors
    /// Why the run stops before `t_next`.
    fn advance(&mut self, t: f64, t_next: f64, context: &mut C) -> Result<(), Self::Stop>;

    /// The time of the first event: t = 0 for a run from its start; later for one resumed
    /// from a checkpoint (an agent back after a kill), whose state is already there.
    fn start(&self) -> f64 {
        0.0
    }
}

/// The one event loop: runs `regime` from [`Regime::start`] (t = 0 unless resumed) to
/// `t_end`, event by event (the last one at `t_end` itself).
///
/// # Errors
/// Why the regime stopped before `t_end`.
pub fn drive<C: ?Sized, R: Regime<C>>(
    regime: &mut R,
    context: &mut C,
    t_end: f64,
) -> Result<(), R::Stop> {
    let mut t = regime.start();
    loop {
        regime.at_event(t, context)?;
        if t >= t_end {
            return Ok(());
        }
        let t_next = regime.next_event().min(t_end);
        regime.advance(t, t_next, context)?;
        t = t_next;
    }
}

/// [`drive`] in process: why the run stopped ([`StopReason::Finished`] at t_end).
pub(super) fn drive_run<'r, R>(regime: &mut R, driver: &mut Driver<'r>) -> StopReason
where
    R: Regime<Driver<'r>, Stop = StopReason>,
{
    let t_end = driver.config.t_end;
    match drive(regime, driver, t_end) {
        Ok(()) => StopReason::Finished,
        Err(stop) => stop,
    }
}

/// What every run shares: the output grid and its recorder, the observer, the interrupt flag
/// and the divergence bound.
pub(super) struct Driver<'r> {
    config: &'r SimConfig,
    recorder: Recorder<'r>,
    observer: &'r mut dyn Observe,
    stop: &'r AtomicBool,
    started: Instant,
    /// The first grid point not recorded yet.
    next: usize,
}

impl<'r> Driver<'r> {
    /// A run of `config` for states of `layout` from `initial` (recorded as the first grid
    /// point), measured against `x_star`, stopped when `stop` is set or `observer` says so.
    pub(super) fn new(
        (layout, x_star): (StateLayout, &'r [f64]),
        config: &'r SimConfig,
        initial: &[f64],
        stop: &'r AtomicBool,
        observer: &'r mut dyn Observe,
    ) -> Self {
        let mut recorder = Recorder::new(layout, x_star, config.samples, config.record_estimates);
        let started = Instant::now();
        recorder.record(0.0, initial);
        Driver {
            config,
            recorder,
            observer,
            stop,
            started,
            next: 1,
        }
    }

    /// The run's configuration.
    pub(super) fn config(&self) -> &'r SimConfig {
        self.config
    }

    /// The interrupt flag.
    pub(super) fn stop_flag(&self) -> &'r AtomicBool {
        self.stop
    }

    /// The time of the first grid point not recorded yet (none when all are).
    pub(super) fn next_time(&self) -> Option<f64> {
        (self.next < self.config.samples).then(|| self.config.sample_time(self.next))
    }

    /// The grid points not recorded yet, in order.
    pub(super) fn upcoming(&self) -> impl Iterator<Item = f64> + '_ {
        (self.next..self.config.samples).map(|k| self.config.sample_time(k))
    }

    /// Records `state` at the first grid point not recorded yet and shows it to the observer
    /// (`steps`: the integrator steps so far).
    ///
    /// # Errors
    /// [`StopReason::Stopped`] when the observer says so.
    pub(super) fn record(&mut self, state: &[f64], steps: usize) -> Result<(), StopReason> {
        let t = self.config.sample_time(self.next);
        self.next += 1;
        self.recorder.record(t, state);
        let sample = Sample {
            t,
            t_end: self.config.t_end,
            state,
            distance: self.recorder.last().map_or(f64::NAN, |(_, d)| d),
            steps,
        };
        match self.observer.observe(&sample) {
            Flow::Continue => Ok(()),
            Flow::Stop => Err(StopReason::Stopped { t }),
        }
    }

    /// Records `state` at every grid point up to `t` not recorded yet.
    ///
    /// # Errors
    /// As [`Driver::record`].
    pub(super) fn record_through(
        &mut self,
        t: f64,
        state: &[f64],
        steps: usize,
    ) -> Result<(), StopReason> {
        while self.next_time().is_some_and(|g| g <= t) {
            self.record(state, steps)?;
        }
        Ok(())
    }

    /// [`StopReason::StepLimit`] at `t` once `steps`, the integrator steps of every
    /// integration of the run so far, reach the solver's `max_steps`: the one cap of a run
    /// whose players are integrated one by one (each integration caps only itself).
    ///
    /// # Errors
    /// That stop.
    pub(super) fn count_steps(&self, t: f64, steps: usize) -> Result<(), StopReason> {
        let cap = self.config.solver.max_steps;
        match steps >= cap {
            true => Err(StopReason::StepLimit { t, steps: cap }),
            false => Ok(()),
        }
    }

    /// Why the run must stop at `t` with `state` (the integrator's, after a step), if it must:
    /// interrupted, a non-finite entry (named by `block`), or past the divergence bound.
    ///
    /// # Errors
    /// That reason.
    pub(super) fn check(
        &self,
        t: f64,
        state: &[f64],
        block: impl Fn(usize) -> String,
    ) -> Result<(), StopReason> {
        check_state(t, state, (self.stop, self.config.divergence_bound), block)
    }

    /// The recorded run, ending at `final_state` for `stop`, with the solver's counters
    /// `stats`, and what the network carried for a run with messages.
    pub(super) fn finish(
        self,
        (final_state, stop, stats): (Vec<f64>, StopReason, SolverStats),
        network: Option<(Post, &HeldInbox)>,
    ) -> SimResult {
        // the network's counters and ages run to where the loop got, past the last sample
        let t_reached = stop.time().unwrap_or(self.config.t_end);
        let network = network.map(|(post, held)| post.finish(t_reached, held));
        let wall = self.started.elapsed().as_secs_f64();
        let method = self.config.solver.method;
        let mut result = self.recorder.finish(final_state, stop, method, stats, wall);
        result.network = network;
        result
    }
}

/// [`Driver::check`] for a state that is not the whole loop's (a player's own): stopped by
/// `stop`, past `bound`, or non-finite, named by `block`.
///
/// # Errors
/// The reason to stop.
pub(super) fn check_state(
    t: f64,
    state: &[f64],
    (stop, bound): (&AtomicBool, f64),
    block: impl Fn(usize) -> String,
) -> Result<(), StopReason> {
    if stop.load(Ordering::Relaxed) {
        return Err(StopReason::Interrupted { t });
    }
    let norm = max_abs(state);
    if !norm.is_finite() {
        let bad = state.iter().position(|v| !v.is_finite());
        let block = block(bad.unwrap_or(0));
        return Err(StopReason::NonFinite { t, block });
    }
    if norm > bound {
        return Err(StopReason::Diverged { t, norm });
    }
    Ok(())
}

/// A right-hand side already non-finite at the start (a model's NaN), named by block.
pub(super) fn non_finite_at_start<S: OdeSystem>(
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
