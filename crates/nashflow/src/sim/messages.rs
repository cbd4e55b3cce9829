//! A hybrid run with a continuous controller reading held messages (`[network]` without
//! `[controller]`), integrated player by player.
//!
//! Between two events everything player i reads of another player is held: its estimator
//! (s.algc) reads the held messages in the affine form dx̂^i/dt = b^i − c^i ⊙ x̂^i, and its
//! plant, law (s.alga)–(s.algb) and observer read only its own states. So the players are
//! uncoupled between events, and each one is integrated on its own, stopping only at its own
//! events: its sends (its state is read there) and the instants its b^i, c^i change (an
//! arrival from an in-neighbour, a switch of the topology). With drawn phases a player stops
//! at about (1 + in-degree)·t_end/T_s instants instead of every one of the network's
//! N·t_end/T_s. At each of its events a player restarts afresh from its state there (no
//! step and no interpolation crosses a jump), with the step size its last integrator
//! proposed.
//!
//! The instants are processed in time order: at one instant, a switch of the topology and
//! the arrivals of messages sent earlier; then the sends, each sender advanced to the
//! instant first; then the arrivals with no delay; then every receiver whose b^i, c^i
//! changed is advanced to the instant under what it held before, and takes the new ones.
//! The players therefore run at different times; the output grid is filled from their dense
//! outputs, and a grid point is recorded once every player has passed it. The rows kept
//! for grid points not yet recorded are bounded ([`GRID_BYTES`]): when more would be needed,
//! every player is advanced to the last one that fits.

use super::config::SimConfig;
use super::digital::{Carried, Own, Scatter, Span, due_by};
use super::driver::{Driver, Regime, drive_run};
use super::outcome::{SimResult, StopReason};
use super::record::Observe;
use crate::closed_loop::ClosedLoop;
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::sampled::{HeldInbox, Network, Post};
use crate::solve::{
    OdeSystem, SolverConfig, Unpreconditioned, Workspace, spectral_radius_estimate,
};
use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;

/// At most this many bytes of closed-loop states are kept for grid points some players have
/// passed and others not yet (at least one row).
pub(super) const GRID_BYTES: usize = 64 << 20;

/// One player of a run with messages: what it holds, its own state (plant, y_i, x̂^i, the
/// observer as the closed loop's scaled errors) and the time that state is at.
pub(super) struct HeldPlayer<'a, G, D> {
    holds: Holds<'a, G, D>,
    carried: Carried,
    /// The time its state is at.
    t: f64,
    /// The first grid point it has not passed.
    next_grid: usize,
}

/// Player i with the b^i, c^i it has held since its last event (N·m each).
struct Holds<'a, G, D> {
    cl: &'a ClosedLoop<G, D>,
    player: Player,
    own: Own,
    offset: Vec<f64>,
    decay: Vec<f64>,
    /// Its consensus row under the augmented estimator (else empty).
    consensus: Vec<f64>,
}

impl<G, D> Holds<'_, G, D> {
    /// Its flow from `t0` (the flow's time 0).
    fn flow(&self, t0: f64) -> HeldFlow<'_, G, D> {
        HeldFlow {
            cl: self.cl,
            player: self.player,
            own: self.own,
            t0,
            offset: &self.offset,
            decay: &self.decay,
            consensus: &self.consensus,
        }
    }
}

/// Player i's rates between two of its events: its part of (csys)/(csys1) on the b^i, c^i it
/// holds.
struct HeldFlow<'p, G, D> {
    cl: &'p ClosedLoop<G, D>,
    player: Player,
    own: Own,
    /// The span's start: the flow's time 0.
    t0: f64,
    offset: &'p [f64],
    decay: &'p [f64],
    consensus: &'p [f64],
}

impl<G: Game, D: PlayerDynamics> OdeSystem for HeldFlow<'_, G, D> {
    type Preconditioner = Unpreconditioned;

    fn len(&self) -> usize {
        self.own.len()
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        let state = (self.own.parts(y), None);
        let held = (self.offset, self.decay, self.consensus);
        (self.cl).player_rhs_into(self.t0 + t, self.player, state, held, out);
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        let state = (self.own.parts(y), Some(self.own.parts(v)));
        let held = (self.offset, self.decay, self.consensus);
        (self.cl).player_rhs_into(self.t0 + t, self.player, state, held, out);
    }

    fn preconditioner(&self) -> Unpreconditioned {
        Unpreconditioned
    }
}

impl<'a, G: Game, D: PlayerDynamics> HeldPlayer<'a, G, D> {
    /// Player `player` of `cl` from its part of the closed-loop state `initial`, holding what
    /// `held` holds for it, integrated with `solver`.
    pub(super) fn new(
        cl: &'a ClosedLoop<G, D>,
        player: Player,
        solver: &SolverConfig,
        initial: &[f64],
        held: &HeldInbox,
    ) -> Self {
        let (b, c, consensus) = held.rows(player);
        let holds = Holds {
            cl,
            player,
            own: Own::new(cl.layout()),
            offset: b.to_vec(),
            decay: c.to_vec(),
            consensus: consensus.to_vec(),
        };
        HeldPlayer {
            carried: Scatter::plain(*cl.layout(), player).carried(solver, initial),
            holds,
            t: 0.0,
            next_grid: 1,
        }
    }

    fn scatter(&self) -> Scatter<'static> {
        Scatter::plain(*self.holds.cl.layout(), self.holds.player)
    }

    /// The spectral radius of the Jacobian of its flow at its state (for `auto`).
    pub(super) fn spectral_radius(&self) -> f64 {
        spectral_radius_estimate(&self.holds.flow(self.t), &self.carried.state)
    }

    /// Its own state's length.
    pub(super) fn len(&self) -> usize {
        self.holds.own.len()
    }

    /// The first non-finite entry of its flow now, named by its closed-loop block.
    fn non_finite_rate(&self) -> Option<String> {
        let mut rate = vec![0.0; self.len()];
        (self.holds.flow(self.t)).rhs_into(0.0, &self.carried.state, &mut rate);
        let bad = rate.iter().position(|v| !v.is_finite())?;
        Some(format!(
            "the time derivative of the {}",
            self.scatter().block(bad)
        ))
    }

    /// Takes the b^i, c^i `held` holds for it now (after an event that changed them).
    fn hold(&mut self, held: &HeldInbox) {
        let (b, c, consensus) = held.rows(self.holds.player);
        self.holds.offset.copy_from_slice(b);
        self.holds.decay.copy_from_slice(c);
        self.holds.consensus.copy_from_slice(consensus);
    }

    /// Its message ((N + 1)·m values into `out`): its announced decision, then its estimates.
    fn message_into(&self, out: &mut [f64]) {
        let own = self.holds.own;
        out[..own.dim()].copy_from_slice(&self.carried.state[own.announced()]);
        out[own.dim()..].copy_from_slice(&self.carried.state[own.estimates()]);
    }

    /// Integrates it to `t1` (nothing when it is there already), writing its part of the
    /// state at each grid time it passes into `rows`.
    fn advance(&mut self, t1: f64, run: &mut Run<'_>) -> Result<(), StopReason> {
        if self.t >= t1 {
            return Ok(());
        }
        let times = &run.times[self.next_grid..];
        let shown = times.partition_point(|&g| g <= t1);
        let span = Span {
            t0: self.t,
            t1,
            grid: &times[..shown],
            stop: run.stop,
            bound: run.bound,
        };
        let (first, scatter) = (self.next_grid, self.scatter());
        let rows = &mut run.rows;
        let flow = self.holds.flow(self.t);
        let block = |k: usize| scatter.block(k);
        // one player is integrated at a time: they share one integrator's storage
        std::mem::swap(&mut self.carried.workspace, &mut run.workspace);
        let done = self.carried.integrate(&flow, span, block, |j, own| {
            scatter.write(own, rows.row(first + j));
        });
        std::mem::swap(&mut self.carried.workspace, &mut run.workspace);
        done?;
        self.t = t1;
        self.next_grid += shown;
        Ok(())
    }
}

/// Closed-loop states at the grid points not yet recorded, from `first` on.
struct Rows {
    first: usize,
    rows: VecDeque<Vec<f64>>,
    spare: Vec<Vec<f64>>,
    len: usize,
}

impl Rows {
    /// The row of grid point k (made when first asked for).
    fn row(&mut self, k: usize) -> &mut [f64] {
        let at = k - self.first;
        while self.rows.len() <= at {
            let row = self.spare.pop().unwrap_or_else(|| vec![0.0; self.len]);
            self.rows.push_back(row);
        }
        &mut self.rows[at]
    }

    /// Moves the first row into `last` (its old contents kept for reuse).
    fn pop_into(&mut self, last: &mut Vec<f64>) {
        if let Some(mut row) = self.rows.pop_front() {
            std::mem::swap(last, &mut row);
            self.spare.push(row);
        }
        self.first += 1;
    }
}

/// What every player's advance shares: the grid, its rows, the integrator's storage, and
/// when to stop.
struct Run<'r> {
    times: &'r [f64],
    rows: Rows,
    workspace: Workspace,
    stop: &'r AtomicBool,
    bound: f64,
}

/// [`super::simulate_with`] for messages without a digital controller, keeping at most
/// `grid_bytes` of grid rows ([`GRID_BYTES`]).
pub(super) fn simulate<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    (config, network, stop): (&SimConfig, &Network, &AtomicBool),
    grid_bytes: usize,
    observer: &mut dyn Observe,
) -> SimResult {
    let layout = *cl.layout();
    let post = Post::new(network, cl.graph(), true);
    let mut held = HeldInbox::new(cl, initial);
    post.start(&mut held);
    let players: Vec<_> = Player::all(layout.players())
        .map(|i| HeldPlayer::new(cl, i, &config.solver, initial, &held))
        .collect();
    let mut driver = Driver::new((layout, x_star), config, initial, stop, observer);
    let times: Vec<f64> = (0..config.samples).map(|k| config.sample_time(k)).collect();
    let mut regime = Apart {
        players,
        post,
        held,
        run: Run {
            times: &times,
            rows: Rows {
                first: 1,
                rows: VecDeque::new(),
                spare: Vec::new(),
                len: layout.len(),
            },
            workspace: Workspace::default(),
            stop,
            bound: config.divergence_bound,
        },
        capacity: (grid_bytes / (8 * layout.len())).max(1),
        last: initial.to_vec(),
        content: vec![0.0; (layout.players() + 1) * layout.dim()],
    };
    let reason = drive_run(&mut regime, &mut driver);
    let stats = super::digital::total_stats(regime.players.iter().map(|p| p.carried.stats));
    let Apart {
        post, held, last, ..
    } = regime;
    driver.finish((last, reason, stats), Some((post, &held)))
}

/// Players integrated apart, each between its own events (module doc).
struct Apart<'a, 'r, G, D> {
    players: Vec<HeldPlayer<'a, G, D>>,
    post: Post,
    held: HeldInbox,
    run: Run<'r>,
    /// The most grid rows kept at once.
    capacity: usize,
    /// The last recorded sample.
    last: Vec<f64>,
    /// A message being sent.
    content: Vec<f64>,
}

impl<G: Game, D: PlayerDynamics> Apart<'_, '_, G, D> {
    /// Player k advanced to `t`.
    fn advance(&mut self, k: usize, t: f64) -> Result<(), StopReason> {
        self.players[k].advance(t, &mut self.run)
    }

    /// Records the grid points every player has passed, at the event at `t`, and stops the
    /// run at the step cap.
    fn record_passed(&mut self, t: f64, driver: &mut Driver<'_>) -> Result<(), StopReason> {
        let passed =
            (self.players.iter().map(|p| p.next_grid).min()).unwrap_or(self.run.times.len());
        let steps = self.players.iter().map(|p| p.carried.stats.steps).sum();
        while self.run.rows.first < passed {
            self.run.rows.pop_into(&mut self.last);
            driver.record(&self.last, steps)?;
        }
        driver.count_steps(t, steps)
    }
}

impl<'r, G: Game, D: PlayerDynamics> Regime<Driver<'r>> for Apart<'_, '_, G, D> {
    type Stop = StopReason;

    fn at_event(&mut self, t: f64, driver: &mut Driver<'r>) -> Result<(), StopReason> {
        if t == 0.0
            && let Some(block) = self.players.iter().find_map(HeldPlayer::non_finite_rate)
        {
            return Err(StopReason::NonFinite { t: 0.0, block });
        }
        let due = due_by(t);
        self.held.begin_instant();
        self.post.age_until(t, &self.held);
        self.post.switch(due, &mut self.held);
        self.post.deliver(due, &mut self.held);
        while let Some(k) = self.post.pop_send(due) {
            self.advance(k.index(), t)?;
            self.players[k.index()].message_into(&mut self.content);
            self.post.send(k, t, &self.content);
        }
        self.post.deliver(due, &mut self.held);
        for c in 0..self.held.changed().len() {
            let i = self.held.changed()[c];
            self.advance(i, t)?;
            self.players[i].hold(&self.held);
        }
        if t >= driver.config().t_end {
            for k in 0..self.players.len() {
                self.advance(k, t)?;
            }
        }
        self.record_passed(t, driver)
    }

    fn next_event(&self) -> f64 {
        self.post.next_time()
    }

    /// Only bounds the rows kept: the players advance at their own events.
    fn advance(&mut self, _: f64, t_next: f64, driver: &mut Driver<'r>) -> Result<(), StopReason> {
        // the grid points up to t_next must fit in the rows kept: else every player goes to
        // the last one that fits
        loop {
            let first = self.run.rows.first;
            let pending = self.run.times[first..].partition_point(|&g| g <= t_next);
            if pending <= self.capacity {
                break;
            }
            let fits = self.run.times[first + self.capacity - 1];
            for k in 0..self.players.len() {
                self.advance(k, fits)?;
            }
            self.record_passed(fits, driver)?;
        }
        self.post.count_event();
        Ok(())
    }
}
