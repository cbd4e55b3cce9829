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
//!
//! With a continuous controller, a synchronous network ([`Network::is_synchronous`]: its
//! events fall on the same instants for every player) is integrated as one system here;
//! otherwise player by player between their own events (module [`super::messages`]).
//! With a digital controller nothing couples the players between samples: each player's
//! period is integrated on its own ([`DigitalPlayer`]), arrivals between samples are only
//! held (they are read at the next sample), and the output grid is assembled from the
//! players' dense outputs.

use super::digital::{DigitalPlayer, SampleClock, due_by};
use super::messages::HeldPlayer;
use super::{Observe, Recorder, SimConfig, SimResult, StopReason, failed, record, step_stop};
use crate::closed_loop::{ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::sampled::{
    Controller, ControllerStats, HeldInbox, Network, Post, SampledLoop, Sampling,
};
use crate::solve::{
    EVENT_RHO_SPACING, Method, OdeSystem, SolveError, SolverStats, choose_method_between_events,
    method_for, with_integrator,
};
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
    match (&config.sampling.network, config.sampling.controller) {
        (_, Some(c)) => Ok(digital(cl, initial, x_star, config, c, stop, observer)),
        (Some(network), None) if network.is_synchronous() => {
            messages(cl, initial, x_star, config, network, stop, observer)
        }
        (Some(network), None) => {
            let run = (config, network, stop);
            let rows = super::messages::GRID_BYTES;
            Ok(super::messages::simulate(
                cl, initial, x_star, run, rows, observer,
            ))
        }
        (None, None) => unreachable!("a hybrid run has messages or a controller"),
    }
}

/// `auto`'s method for the hybrid loop of `cl` from `initial` over `t_end`
/// ([`choose_method_between_events`]; on the stiffest player's flow where the players are
/// integrated one by one: a digital controller, or messages that are not synchronous).
pub fn choose_hybrid_method<G: Game, D: PlayerDynamics>(
    sampling: &Sampling,
    cl: &ClosedLoop<G, D>,
    initial: &[f64],
    t_end: f64,
) -> Method {
    let spacing = sampling.event_spacing(cl.layout().players());
    let solver = crate::solve::SolverConfig::default();
    let players = Player::all(cl.layout().players());
    let (rho, states) = match (sampling.controller, &sampling.network) {
        (Some(controller), _) => players
            .map(|i| {
                let p = DigitalPlayer::new(cl, i, controller, &solver, initial);
                (p.spectral_radius(), p.state().len())
            })
            .fold((f64::NEG_INFINITY, 0), stiffer),
        (None, Some(network)) if !network.is_synchronous() => {
            let held = HeldInbox::new(cl, initial);
            players
                .map(|i| {
                    let p = HeldPlayer::new(cl, i, &solver, initial, &held);
                    (p.spectral_radius(), p.len())
                })
                .fold((f64::NEG_INFINITY, 0), stiffer)
        }
        (None, _) => {
            let system = SampledLoop::new(cl, initial);
            return choose_method_between_events(&system, initial, t_end, spacing);
        }
    };
    if rho * spacing.min(t_end) > EVENT_RHO_SPACING {
        method_for(rho, states, t_end)
    } else {
        Method::Dopri5
    }
}

/// The stiffer of two (spectral radius, states) pairs.
fn stiffer(a: (f64, usize), b: (f64, usize)) -> (f64, usize) {
    if b.0 > a.0 { b } else { a }
}

/// A hybrid run with a continuous controller reading held messages, the whole loop
/// integrated as one system (a synchronous network).
pub(super) fn messages<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    network: &Network,
    stop: &AtomicBool,
    observer: &mut dyn Observe,
) -> Result<SimResult, SolveError> {
    let layout = *cl.layout();
    let mut post = Post::new(network, cl.graph(), true);
    let system = SampledLoop::new(cl, initial);
    post.start(&mut system.held_mut());
    system.settle_from(0.0);
    let mut recorder = Recorder::new(layout, x_star, config.samples, config.record_estimates);
    let started = Instant::now();
    recorder.record(0.0, initial);
    let mut run = Hybrid {
        system: &system,
        layout,
        post: &mut post,
        content: vec![0.0; (layout.players() + 1) * layout.dim()],
    };
    let grid = |k: usize| config.sample_time(k);
    // the integrator's state is in settling coordinates (`SampledLoop`), `cur` and `last`
    // in the loop's
    let mut y0 = initial.to_vec();
    system.settle(&mut y0);
    let mut scratch = Vec::new();
    let (stop_reason, stats, final_state) =
        with_integrator(&system, &y0, &config.solver, |integ| {
            let mut settled = y0.clone();
            let mut cur = initial.to_vec();
            let mut last = initial.to_vec();
            let mut next = 1;
            let mut t = 0.0;
            loop {
                // the held messages jumped: new settling coordinates from here
                if run.events(t, &cur) {
                    system.settle_from(t);
                    settled.copy_from_slice(&cur);
                    system.settle(&mut settled);
                    if let Err(e) = integ.restart(&settled) {
                        return (failed(e), integ.stats(), last);
                    }
                }
                if t == 0.0
                    && let Some(stop) = non_finite_at_start(&system, integ.state(), &layout)
                {
                    return (stop, integ.stats(), last);
                }
                while next < config.samples && grid(next) <= t {
                    last.copy_from_slice(&cur);
                    let steps = integ.stats().steps;
                    if let Some(stop) =
                        record(&mut recorder, observer, grid(next), &last, config, steps)
                    {
                        return (stop, integ.stats(), last);
                    }
                    next += 1;
                }
                if t >= config.t_end {
                    return (StopReason::Finished, integ.stats(), last);
                }
                let t_next = run.post.next_time().min(config.t_end);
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
                        system.unsettle(tk, &mut last, &mut scratch);
                        let steps = integ.stats().steps;
                        if let Some(stop) =
                            record(&mut recorder, observer, tk, &last, config, steps)
                        {
                            return (stop, integ.stats(), last);
                        }
                        next += 1;
                    }
                }
                t = t_next;
                cur.copy_from_slice(integ.state());
                system.unsettle(t, &mut cur, &mut scratch);
                run.post.count_event();
            }
        })?;
    let held = system.held();
    let ended = (final_state, stop_reason, stats, started);
    Ok(recorder.finish_networked(post, &held, ended, config))
}

/// A hybrid run with a digital controller: the players' periods integrated one by one
/// between the samples, the messages between them held for the next sample.
fn digital<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    controller: Controller,
    stop: &AtomicBool,
    observer: &mut dyn Observe,
) -> SimResult {
    let layout = *cl.layout();
    let plan = (config.sampling.send_plan()).expect("a digital run has a controller");
    let mut post = Post::new(&plan.network, cl.graph(), false);
    let mut held = HeldInbox::new(cl, initial);
    post.start(&mut held);
    let mut players: Vec<_> = Player::all(layout.players())
        .map(|i| DigitalPlayer::new(cl, i, controller, &config.solver, initial))
        .collect();
    let mut recorder = Recorder::new(layout, x_star, config.samples, config.record_estimates);
    let started = Instant::now();
    recorder.record(0.0, initial);
    let mut last = initial.to_vec();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut times: Vec<f64> = Vec::new();
    let mut content = vec![0.0; (layout.players() + 1) * layout.dim()];
    let grid = |k: usize| config.sample_time(k);
    let tc = controller.period;
    let clock = SampleClock {
        period: tc,
        t_end: config.t_end,
    };
    let (mut next, mut samples) = (1, 0u64);
    let steps = |players: &[DigitalPlayer<'_, G, D>]| players.iter().map(|p| p.stats().steps).sum();
    let reason = 'run: {
        if let Some(block) = players.iter().find_map(DigitalPlayer::non_finite_rate) {
            break 'run StopReason::NonFinite { t: 0.0, block };
        }
        loop {
            let t = clock.instant(samples);
            let due = due_by(t);
            // arrivals and switches before this instant: held for the next sample
            while due_by(post.next_time()) < t {
                let ta = post.next_time();
                post.switch(due_by(ta), &mut held);
                post.deliver(due_by(ta), &mut held);
                post.count_event();
            }
            post.switch(due, &mut held);
            post.deliver(due, &mut held);
            if clock.samples_at(samples) {
                for p in &mut players {
                    p.sample(&held);
                }
                post.age_sample(t, &held);
                for p in &players {
                    let k = p.player();
                    if post.sends_at_sample(k.index(), samples, tc) {
                        p.message_into(&mut content);
                        post.send(k, t, &content);
                    }
                }
                post.deliver(due, &mut held);
                samples += 1;
            }
            post.count_event();
            for p in &players {
                p.scatter().write(p.state(), &mut last);
            }
            while next < config.samples && grid(next) <= t {
                if let Some(stop) = record(
                    &mut recorder,
                    observer,
                    grid(next),
                    &last,
                    config,
                    steps(&players),
                ) {
                    break 'run stop;
                }
                next += 1;
            }
            if t >= config.t_end {
                break 'run StopReason::Finished;
            }
            let t_next = clock.instant(samples);
            times.clear();
            times.extend((next..config.samples).map(grid).take_while(|&g| g < t_next));
            if rows.len() < times.len() {
                rows.resize(times.len(), last.clone());
            }
            for p in &mut players {
                let scatter = p.scatter();
                let advanced = p.advance(
                    t,
                    t_next,
                    &times,
                    stop,
                    config.divergence_bound,
                    |j, own| {
                        scatter.write(own, &mut rows[j]);
                    },
                );
                if let Err(reason) = advanced {
                    break 'run reason;
                }
            }
            for (j, &tk) in times.iter().enumerate() {
                last.copy_from_slice(&rows[j]);
                if let Some(stop) =
                    record(&mut recorder, observer, tk, &last, config, steps(&players))
                {
                    break 'run stop;
                }
                next += 1;
            }
        }
    };
    let stats = players.iter().fold(SolverStats::default(), |mut s, p| {
        super::digital::add_stats(&mut s, p.stats());
        s
    });
    let ended = (last, reason, stats, started);
    let mut result = recorder.finish_networked(post, &held, ended, config);
    result.controller = Some(ControllerStats {
        period: tc,
        method: controller.method.name(),
        samples,
    });
    result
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

/// The discrete side of a hybrid run with a continuous controller.
struct Hybrid<'r, 's, G, D> {
    system: &'s SampledLoop<'s, G, D>,
    layout: StateLayout,
    post: &'r mut Post,
    /// A message being sent.
    content: Vec<f64>,
}

impl<G: Game, D: PlayerDynamics> Hybrid<'_, '_, G, D> {
    /// Everything due at `t` for the loop at `state`; true when the right-hand side jumped
    /// (the integrator must restart).
    fn events(&mut self, t: f64, state: &[f64]) -> bool {
        let l = self.layout;
        let m = l.dim();
        let due = due_by(t);
        self.system.held_mut().begin_instant();
        let changed = self.deliver(t, due);
        while let Some(k) = self.post.pop_send(due) {
            self.content[..m].copy_from_slice(&state[l.decision(k)]);
            self.content[m..].copy_from_slice(&state[l.estimates(k)]);
            self.post.send(k, t, &self.content);
        }
        let arrived = self.deliver(t, due);
        changed || arrived
    }

    /// Switches and arrivals due by `due`, at `t`; true when the topology or a held message
    /// changed.
    fn deliver(&mut self, t: f64, due: f64) -> bool {
        let mut held = self.system.held_mut();
        self.post.age_until(t, &held);
        let switched = self.post.switch(due, &mut held);
        self.post.deliver(due, &mut held) || switched
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Gains, HurwitzPolynomial, Observer, StateLaw};
    use crate::dynamics::Integrator;
    use crate::game::{MarketCosts, MarketGame, MarketPrice, NewtonOptions, solve_equilibrium};
    use crate::graph::Digraph;
    use crate::sampled::{Delay, Loss, Phase, Sampling};
    use crate::sim::messages::{GRID_BYTES, simulate as apart_run};
    use crate::sim::{Flow, Sample};
    use crate::solve::Method;
    use std::sync::atomic::AtomicBool;

    /// Five market players on a weight-unbalanced ring with chords, double integrators.
    fn market(observer: bool) -> (ClosedLoop<MarketGame, Integrator>, Vec<f64>, Vec<f64>) {
        let arrows = [
            (1, 2, 1.0),
            (2, 3, 0.5),
            (3, 4, 2.0),
            (4, 5, 1.0),
            (5, 1, 0.8),
            (1, 3, 0.7),
            (4, 2, 1.3),
        ];
        let graph = Digraph::from_weighted_arrows(5, &arrows).unwrap();
        let costs = MarketCosts {
            a: vec![0.0; 5],
            b: vec![1.0, 2.0, 1.5, 0.5, 1.2],
            c: vec![1.0, 0.8, 1.2, 0.6, 0.9],
        };
        let price = MarketPrice { p0: 10.0, p1: 0.1 };
        let game = MarketGame::new(costs, price, 1).unwrap();
        let poly = HurwitzPolynomial::binomial(1, 1.0);
        let law = StateLaw::new(Gains::new(2.0, 1.0, 3.0, 1.5), poly).unwrap();
        let mut cl = ClosedLoop::new(graph, game, Integrator::new(2).unwrap(), law).unwrap();
        if observer {
            let beta = HurwitzPolynomial::binomial(2, 1.0);
            cl = cl
                .with_observer(Observer::new(1.0, 0.2, beta).unwrap())
                .unwrap();
        }
        let eq = solve_equilibrium(cl.game(), &NewtonOptions::default()).unwrap();
        let decisions = [1.0, 5.0, -2.0, 3.0, 0.5];
        let y0 = cl.initial_state().decisions(&decisions).unwrap().build();
        (cl, y0, eq.x)
    }

    /// Drawn phases, drawn delays and lost messages: nothing falls on a common instant.
    fn network() -> Network {
        Network {
            phase: Phase::Given(vec![0.0, 0.13, 0.41, 0.29, 0.07]),
            delay: Delay::Uniform {
                lo: 0.01,
                hi: 0.2,
                seed: 3,
            },
            loss: Loss::Bernoulli { p: 0.2, seed: 4 },
            ..Network::every(0.5)
        }
    }

    /// Player by player (with room for every grid row, and for two only) against the whole
    /// loop integrated as one system through the same events: the same run to within the
    /// integration tolerance, estimates included, with the same network counters.
    #[test]
    fn players_integrated_one_by_one_follow_the_whole_loop() {
        for observer in [false, true] {
            let (cl, y0, x_star) = market(observer);
            let net = network();
            let config = SimConfig {
                record_estimates: true,
                sampling: Sampling {
                    network: Some(net.clone()),
                    controller: None,
                },
                ..SimConfig::new(12.0)
                    .samples(241)
                    .method(Method::Dopri5)
                    .tolerances(1e-11, 1e-13)
            };
            let stop = AtomicBool::new(false);
            let mut none = |_: &Sample<'_>| Flow::Continue;
            let whole = messages(&cl, &y0, &x_star, &config, &net, &stop, &mut none).unwrap();
            let two_rows = 2 * 8 * cl.layout().len();
            for bytes in [GRID_BYTES, two_rows] {
                let run = (&config, &net, &stop);
                let apart = apart_run(&cl, &y0, &x_star, run, bytes, &mut none);
                assert!(apart.stop.is_finished(), "{}", apart.stop);
                assert_eq!(apart.times, whole.times);
                let gap = |a: &[f64], b: &[f64]| {
                    a.iter()
                        .zip(b)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0, f64::max)
                };
                let decisions = gap(&apart.decisions, &whole.decisions);
                let estimates = gap(
                    apart.estimates.as_deref().unwrap(),
                    whole.estimates.as_deref().unwrap(),
                );
                let last = gap(&apart.final_state, &whole.final_state);
                println!(
                    "observer {observer}, {bytes} bytes: {decisions:e} {estimates:e} {last:e}"
                );
                assert!(decisions < 1e-8 && estimates < 1e-8 && last < 1e-8);
                let (a, w) = (apart.network.unwrap(), whole.network.unwrap());
                assert!(a.messages_sent > 100 && a.lost > 10, "{a:?}");
                assert_eq!(
                    (a.messages_sent, a.delivered, a.lost, a.in_flight, a.events),
                    (w.messages_sent, w.delivered, w.lost, w.in_flight, w.events)
                );
                assert!((a.mean_age - w.mean_age).abs() < 1e-12 * w.mean_age);
            }
        }
    }
}
