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

use super::config::SimConfig;
use super::digital::{DigitalPlayer, SampleClock, due_by};
use super::driver::{Driver, Regime, drive_run, non_finite_at_start};
use super::messages::HeldPlayer;
use super::outcome::{SimResult, StopReason, failed};
use super::record::Observe;
use crate::closed_loop::{ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::sampled::{
    Controller, ControllerStats, HeldInbox, Network, Post, SampledLoop, Sampling,
};
use crate::solve::{
    EVENT_RHO_SPACING, Integrator, Method, SolveError, choose_method_between_events, method_for,
    with_integrator,
};
use std::sync::atomic::AtomicBool;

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
    let mut driver = Driver::new((layout, x_star), config, initial, stop, observer);
    // the integrator's state is in settling coordinates (`SampledLoop`), `cur` and `last`
    // in the loop's
    let mut y0 = initial.to_vec();
    system.settle(&mut y0);
    let ended = with_integrator(&system, &y0, &config.solver, |integ| {
        let mut regime = Synchronous {
            integ,
            system: &system,
            layout,
            post: &mut post,
            content: vec![0.0; (layout.players() + 1) * layout.dim()],
            settled: y0.clone(),
            cur: initial.to_vec(),
            last: initial.to_vec(),
            scratch: Vec::new(),
        };
        let stop = drive_run(&mut regime, &mut driver);
        (regime.last, stop, regime.integ.stats())
    })?;
    let held = system.held();
    Ok(driver.finish(ended, Some((post, &held))))
}

/// A continuous controller on a synchronous network: the whole loop integrated as one
/// system between the network's instants, restarted where the held messages jump.
struct Synchronous<'r, 's, G, D> {
    integ: &'r mut dyn Integrator,
    system: &'s SampledLoop<'s, G, D>,
    layout: StateLayout,
    post: &'r mut Post,
    /// A message being sent.
    content: Vec<f64>,
    /// The state at the event in settling coordinates (the integrator's).
    settled: Vec<f64>,
    /// The state at the event, and at the last recorded sample, in the loop's coordinates.
    cur: Vec<f64>,
    last: Vec<f64>,
    scratch: Vec<f64>,
}

impl<'r, G: Game, D: PlayerDynamics> Regime<Driver<'r>> for Synchronous<'_, '_, G, D> {
    type Stop = StopReason;

    fn at_event(&mut self, t: f64, driver: &mut Driver<'r>) -> Result<(), StopReason> {
        // the held messages jumped: new settling coordinates from here
        if self.events(t) {
            self.system.settle_from(t);
            self.settled.copy_from_slice(&self.cur);
            self.system.settle(&mut self.settled);
            self.integ.restart(&self.settled).map_err(failed)?;
        }
        if t == 0.0
            && let Some(stop) = non_finite_at_start(self.system, self.integ.state(), &self.layout)
        {
            return Err(stop);
        }
        while driver.next_time().is_some_and(|g| g <= t) {
            self.last.copy_from_slice(&self.cur);
            driver.record(&self.last, self.integ.stats().steps)?;
        }
        Ok(())
    }

    fn next_event(&self) -> f64 {
        self.post.next_time()
    }

    fn advance(&mut self, _: f64, t_next: f64, driver: &mut Driver<'r>) -> Result<(), StopReason> {
        let integ = &mut *self.integ;
        integ.set_stop_time(t_next).map_err(failed)?;
        let block = |k: usize| self.layout.block_of(k).to_string();
        while integ.t() < t_next {
            integ.step().map_err(failed)?;
            driver.check(integ.t(), integ.state(), block)?;
            while let Some(tk) = driver.next_time().filter(|&g| g <= integ.t() && g < t_next) {
                integ.interpolate_into(tk, &mut self.last).map_err(failed)?;
                self.system.unsettle(tk, &mut self.last, &mut self.scratch);
                driver.record(&self.last, integ.stats().steps)?;
            }
        }
        self.cur.copy_from_slice(integ.state());
        self.system
            .unsettle(t_next, &mut self.cur, &mut self.scratch);
        self.post.count_event();
        Ok(())
    }
}

impl<G: Game, D: PlayerDynamics> Synchronous<'_, '_, G, D> {
    /// Everything due at `t` for the loop at the event's state; true when the right-hand
    /// side jumped (the integrator must restart).
    fn events(&mut self, t: f64) -> bool {
        let l = self.layout;
        let m = l.dim();
        let due = due_by(t);
        self.system.held_mut().begin_instant();
        let changed = self.deliver(t, due);
        while let Some(k) = self.post.pop_send(due) {
            self.content[..m].copy_from_slice(&self.cur[l.announced(k)]);
            self.content[m..].copy_from_slice(&self.cur[l.estimates(k)]);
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
    let post = Post::new(&plan.network, cl.graph(), false);
    let mut held = HeldInbox::new(cl, initial);
    post.start(&mut held);
    let players: Vec<_> = Player::all(layout.players())
        .map(|i| DigitalPlayer::new(cl, i, controller, &config.solver, initial))
        .collect();
    let mut driver = Driver::new((layout, x_star), config, initial, stop, observer);
    let mut regime = Digital {
        players,
        post,
        held,
        clock: SampleClock {
            period: controller.period,
            t_end: config.t_end,
        },
        samples: 0,
        last: initial.to_vec(),
        rows: Vec::new(),
        times: Vec::new(),
        content: vec![0.0; (layout.players() + 1) * layout.dim()],
    };
    let reason = drive_run(&mut regime, &mut driver);
    let stats = super::digital::total_stats(regime.players.iter().map(|p| p.stats()));
    let Digital {
        post,
        held,
        last,
        samples,
        ..
    } = regime;
    let mut result = driver.finish((last, reason, stats), Some((post, &held)));
    result.controller = Some(ControllerStats {
        period: controller.period,
        method: controller.method.name(),
        samples,
    });
    result
}

/// Digital controllers: at each sample every player measures, reads what it holds, computes
/// and holds u_i and sends; between samples each player's period is integrated on its own.
struct Digital<'a, G, D> {
    players: Vec<DigitalPlayer<'a, G, D>>,
    post: Post,
    held: HeldInbox,
    clock: SampleClock,
    /// Samples taken.
    samples: u64,
    /// The loop's state at the last event or recorded sample.
    last: Vec<f64>,
    /// The loop's state at the grid points of the period being integrated.
    rows: Vec<Vec<f64>>,
    times: Vec<f64>,
    /// A message being sent.
    content: Vec<f64>,
}

impl<G: Game, D: PlayerDynamics> Digital<'_, G, D> {
    /// Integrator steps so far, over every player.
    fn steps(&self) -> usize {
        self.players.iter().map(|p| p.stats().steps).sum()
    }
}

impl<'r, G: Game, D: PlayerDynamics> Regime<Driver<'r>> for Digital<'_, G, D> {
    type Stop = StopReason;

    fn at_event(&mut self, t: f64, driver: &mut Driver<'r>) -> Result<(), StopReason> {
        let (post, held) = (&mut self.post, &mut self.held);
        if t == 0.0
            && let Some(block) = self.players.iter().find_map(DigitalPlayer::non_finite_rate)
        {
            return Err(StopReason::NonFinite { t: 0.0, block });
        }
        let due = due_by(t);
        // arrivals and switches before this instant: held for the next sample
        while due_by(post.next_time()) < t {
            let ta = post.next_time();
            post.switch(due_by(ta), held);
            post.deliver(due_by(ta), held);
            post.count_event();
        }
        post.switch(due, held);
        post.deliver(due, held);
        if self.clock.samples_at(self.samples) {
            for p in &mut self.players {
                p.sample(held);
            }
            post.age_sample(t, held);
            let tc = self.clock.period;
            for p in &self.players {
                let k = p.player();
                if post.sends_at_sample(k.index(), self.samples, tc) {
                    p.message_into(&mut self.content);
                    post.send(k, t, &self.content);
                }
            }
            post.deliver(due, held);
            self.samples += 1;
        }
        post.count_event();
        for p in &self.players {
            p.scatter().write(p.state(), &mut self.last);
        }
        driver.record_through(t, &self.last, self.steps())
    }

    fn next_event(&self) -> f64 {
        self.clock.instant(self.samples)
    }

    fn advance(&mut self, t: f64, t_next: f64, driver: &mut Driver<'r>) -> Result<(), StopReason> {
        self.times.clear();
        self.times
            .extend(driver.upcoming().take_while(|&g| g < t_next));
        if self.rows.len() < self.times.len() {
            self.rows.resize(self.times.len(), self.last.clone());
        }
        let (stop, bound) = (driver.stop_flag(), driver.config().divergence_bound);
        for p in &mut self.players {
            let scatter = p.scatter();
            let rows = &mut self.rows;
            p.advance(t, t_next, &self.times, stop, bound, |j, own| {
                scatter.write(own, &mut rows[j]);
            })?;
        }
        for j in 0..self.times.len() {
            self.last.copy_from_slice(&self.rows[j]);
            driver.record(&self.last, self.steps())?;
        }
        driver.count_steps(t_next, self.steps())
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
