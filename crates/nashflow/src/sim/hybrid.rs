//! Hybrid runs: the closed loop with messages and a digital controller (module
//! [`crate::sampled`]). Between events the loop is smooth and integrated by the configured
//! method; the integration stops exactly at every event (a send, an arrival, a controller
//! sample) and restarts there when the right-hand side or the state jumps (arrivals that
//! change a held message, samples), so no step and no interpolation crosses a jump. Sends
//! alone only stop the integration: the state does not jump there.
//!
//! At one instant, in this order: a switch of the topology; arrivals of messages sent earlier; the controller's sample
//! (its Euler step to this instant, its measurement, u_i, and its sends); a continuous
//! controller's sends; arrivals with no delay (used from this instant on by a continuous
//! controller, from the next sample on by a digital one).

use super::{Observe, Recorder, SimConfig, SimResult, StopReason, failed, record, step_stop};
use crate::closed_loop::{ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::sampled::{ControlMethod, ControllerStats, Mode, Network, Post, SampledLoop};
use crate::solve::{OdeSystem, SolveError, with_integrator};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// [`super::simulate_with`] for a configuration with [`SimConfig::sampling`].
pub(super) fn simulate<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    stop: &AtomicBool,
    observer: &mut dyn Observe,
) -> Result<SimResult, SolveError> {
    let layout = *cl.layout();
    let controller = config.sampling.controller;
    let mode = controller.map_or(Mode::Messages, |c| Mode::Digital(c.method));
    let network = match (&config.sampling.network, controller) {
        (Some(network), _) => network.clone(),
        (None, Some(c)) => Network::every(c.period),
        (None, None) => unreachable!("a hybrid run has messages or a controller"),
    };
    let mut post = Post::new(&network, cl.graph(), controller.is_none());
    let mut y0 = initial.to_vec();
    if controller.is_some() {
        observer_coordinates(cl, &mut y0, Direction::ToSampled);
    }
    let system = SampledLoop::new(cl, mode, &y0);
    post.start(&mut system.held_mut().inbox);
    let mut recorder = Recorder::new(layout, x_star, config.samples, config.record_estimates);
    let started = Instant::now();
    recorder.record(0.0, initial);
    let mut run = Hybrid {
        system: &system,
        layout,
        post: &mut post,
        period: controller.map(|c| (c.period, c.method)),
        samples_taken: 0,
        rate: vec![0.0; system.controller_range().len()],
        content: vec![0.0; (layout.players() + 1) * layout.dim()],
    };
    let grid = |k: usize| config.sample_time(k);
    let (stop_reason, stats, mut final_state) =
        with_integrator(&system, &y0, &config.solver, |integ| {
            let mut cur = y0.clone();
            let mut last = y0.clone();
            let mut next = 1;
            let mut t = 0.0;
            loop {
                let jumped = run.events(t, &mut cur);
                let restarted = match (jumped, run.period) {
                    (false, _) => Ok(()),
                    (true, Some(_)) => integ.restart(&cur),
                    // messages only: the state is continuous, the held messages enter the
                    // right-hand side affinely, and its change is known row by row
                    (true, None) => {
                        let held = system.held();
                        integ.restart_rhs(&cur, &mut |y, rate| held.inbox.add_rate_change(y, rate))
                    }
                };
                if let Err(e) = restarted {
                    return (failed(e), integ.stats(), last);
                }
                if t == 0.0
                    && let Some(stop) = non_finite_at_start(&system, &cur, &layout)
                {
                    return (stop, integ.stats(), last);
                }
                while next < config.samples && grid(next) <= t {
                    last.copy_from_slice(&cur);
                    if let Some(stop) =
                        record(&mut recorder, observer, grid(next), &last, config, integ)
                    {
                        return (stop, integ.stats(), last);
                    }
                    next += 1;
                }
                if t >= config.t_end {
                    return (StopReason::Finished, integ.stats(), last);
                }
                let t_next = run.next_event().min(config.t_end);
                if let Err(e) = integ.set_stop_time(t_next) {
                    return (failed(e), integ.stats(), last);
                }
                while integ.t() < t_next {
                    if let Err(e) = integ.step() {
                        return (failed(e), integ.stats(), last);
                    }
                    if let Some(stop) = step_stop(integ, stop, &layout, config.divergence_bound) {
                        return (stop, integ.stats(), last);
                    }
                    while next < config.samples && grid(next) <= integ.t() && grid(next) < t_next {
                        let tk = grid(next);
                        if let Err(e) = integ.interpolate_into(tk, &mut last) {
                            return (failed(e), integ.stats(), last);
                        }
                        if let Some(stop) =
                            record(&mut recorder, observer, tk, &last, config, integ)
                        {
                            return (stop, integ.stats(), last);
                        }
                        next += 1;
                    }
                }
                t = t_next;
                cur.copy_from_slice(integ.state());
                run.post.count_event();
            }
        })?;
    if controller.is_some() {
        observer_coordinates(cl, &mut final_state, Direction::ToContinuous);
    }
    let t_final = recorder.times.last().copied().unwrap_or(0.0);
    let samples_taken = run.samples_taken;
    let network = post.finish(t_final, &system.held().inbox);
    let mut result = recorder.finish(
        final_state,
        stop_reason,
        config.solver.method,
        stats,
        started.elapsed().as_secs_f64(),
    );
    result.network = Some(network);
    result.controller = controller.map(|c| ControllerStats {
        period: c.period,
        method: c.method.name(),
        samples: samples_taken,
    });
    Ok(result)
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

/// The discrete side of a hybrid run.
struct Hybrid<'r, 's, G, D> {
    system: &'s SampledLoop<'s, G, D>,
    layout: StateLayout,
    post: &'r mut Post,
    /// T_c and the method, for a digital controller.
    period: Option<(f64, ControlMethod)>,
    samples_taken: u64,
    /// The controller's rates at the last sample (its Euler step).
    rate: Vec<f64>,
    /// A message being sent.
    content: Vec<f64>,
}

impl<G: Game, D: PlayerDynamics> Hybrid<'_, '_, G, D> {
    /// The time of the next event.
    fn next_event(&self) -> f64 {
        let sample = self
            .period
            .map_or(f64::INFINITY, |(tc, _)| self.samples_taken as f64 * tc);
        self.post.next_time().min(sample)
    }

    /// Everything due at `t`, applied to `state`; true when the state or the right-hand side
    /// jumped (the integrator must restart). Events within rounding of `t` (a few ulps, as
    /// k·P + t_j and j·T_s may differ) count as due: stopping between them would ask the
    /// integrator for a step of 1e-17 s.
    fn events(&mut self, t: f64, state: &mut [f64]) -> bool {
        let l = self.layout;
        let m = l.dim();
        let due = t + 64.0 * f64::EPSILON * t.abs().max(1.0);
        self.system.held_mut().inbox.begin_instant();
        // a digital controller reads the topology and what arrived at its next sample: no
        // jump here
        let mut changed = self.deliver(t, due) && self.period.is_none();
        match self.period {
            Some((tc, method)) if self.samples_taken as f64 * tc <= due => {
                if method == ControlMethod::Euler && self.samples_taken > 0 {
                    let range = self.system.controller_range();
                    for (s, r) in state[range].iter_mut().zip(&self.rate) {
                        *s += tc * r;
                    }
                }
                self.system.sample(state, &mut self.rate);
                let held = self.system.held();
                self.post.age_sample(t, &held.inbox);
                for k in Player::all(l.players()) {
                    if self.post.sends_at_sample(k.index(), self.samples_taken, tc) {
                        self.content[..m].copy_from_slice(&held.measured[l.decision(k)]);
                        self.content[m..].copy_from_slice(&state[l.estimates(k)]);
                        self.post.send(k, t, &self.content);
                    }
                }
                drop(held);
                self.samples_taken += 1;
                changed = true;
            }
            Some(_) => {}
            None => {
                while let Some(k) = self.post.pop_send(due) {
                    self.content[..m].copy_from_slice(&state[l.decision(k)]);
                    self.content[m..].copy_from_slice(&state[l.estimates(k)]);
                    self.post.send(k, t, &self.content);
                }
            }
        }
        let arrived = self.deliver(t, due);
        changed || (arrived && self.period.is_none())
    }

    /// Switches and arrivals due by `due`, at `t`; true when the topology or a held message
    /// changed.
    fn deliver(&mut self, t: f64, due: f64) -> bool {
        let mut held = self.system.held_mut();
        if self.period.is_none() {
            self.post.age_until(t, &held.inbox);
        }
        let switched = self.post.switch(due, &mut held.inbox);
        self.post.deliver(due, &mut held.inbox) || switched
    }
}

/// Which way [`observer_coordinates`] converts.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Direction {
    /// ẽ^(l) = (z^(l) − x^(l))/r^l to ζ^(l) = z^(l)/r^l.
    ToSampled,
    /// Back.
    ToContinuous,
}

/// Converts the observer block of `state` between the continuous loop's scaled errors and a
/// digital controller's scaled observer states: ζ^(l) = ẽ^(l) + x^(l)/r^l (a no-op without
/// an observer).
fn observer_coordinates<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    state: &mut [f64],
    direction: Direction,
) {
    let Some(observer) = cl.observer() else {
        return;
    };
    let l = cl.layout();
    let m = l.dim();
    for i in Player::all(l.players()) {
        let (plant, obs) = (l.plant(i), l.observer(i));
        for lvl in 0..l.order() {
            for c in 0..m {
                let x = state[plant.start + lvl * m + c] / observer.scale(lvl);
                let e = &mut state[obs.start + lvl * m + c];
                match direction {
                    Direction::ToSampled => *e += x,
                    Direction::ToContinuous => *e -= x,
                }
            }
        }
    }
}
