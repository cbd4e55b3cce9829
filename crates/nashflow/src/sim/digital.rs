//! One player's digital controller and the plant it drives, between and at its samples: the
//! unit a hybrid run with `[controller]` is made of, in process (module [`super::hybrid`])
//! and in a networked agent (crate `nashflow-agent`), so that both compute the same numbers.
//!
//! Player i owns [x_i, …, x_i^(n−1) | y_i | x̂^i | ζ_i] (the plant, the integral state of
//! (s.algb), the estimates of (s.algc) and, for (o.al), the observer in ζ^(l) = z^(l)/(ε/μ)^l).
//! At the sample t_k it measures (x_i, …, x_i^(n−1) for (s.al); x_i alone for (o.al)), reads
//! the messages it holds, computes u_i of (s.alga) from its states at t_k and holds it over
//! [t_k, t_{k+1}). Over the period the plant flows under the held input,
//! x_i^(n) = f_i(x_i, …, x_i^(n−1), w_i) + u_i; the controller's states are constant and jump
//! by one forward-Euler step at the next sample (`euler`), or follow their ODE with the
//! sampled inputs held (`exact`): dy_i/dt of (s.algb) at the sampled x_i^(l) (or the
//! observer's z_i^(l)), (s.algc) on the held messages, dx̂^i/dt = b^i − c^i ⊙ x̂^i, and the
//! observer on the sampled x_i.
//!
//! Between samples nothing couples the players, so each one's period is integrated on its
//! own: a fresh integrator per period (the input jumps at every sample, so nothing of the
//! last step's history carries over) started with the step size the last one proposed.

use super::driver::check_state;
use super::outcome::{StopReason, failed};
use crate::closed_loop::{ClosedLoop, PlayerParts, StateLayout, held_disagreement_into};
use crate::control::{Derivatives, LawInput, Observer};
use crate::dynamics::PlayerDynamics;
use crate::game::{Game, View};
use crate::graph::Player;
use crate::sampled::{ControlMethod, Controller, HeldInbox};
use crate::solve::{
    OdeSystem, SolverConfig, SolverStats, Unpreconditioned, Workspace, spectral_radius_estimate,
    with_integrator_in,
};
use std::ops::Range;
use std::sync::atomic::AtomicBool;

/// Where player i's parts sit in its own state: plant, y_i, x̂^i, then the observer.
#[derive(Clone, Copy, Debug)]
pub(super) struct Own {
    /// n·m.
    plant: usize,
    /// m.
    dim: usize,
    /// The law's own states.
    own: usize,
    /// N·m.
    estimates: usize,
    /// n·m with an observer, else 0.
    observer: usize,
    /// The announced decision is the law's own r_i ([`StateLayout::announced`]).
    announce_own: bool,
}

impl Own {
    pub(super) fn new(l: &StateLayout) -> Own {
        let plant = l.order() * l.dim();
        Own {
            plant,
            dim: l.dim(),
            own: l.own(),
            estimates: l.players() * l.dim(),
            observer: if l.has_observer() { plant } else { 0 },
            announce_own: l.announces_own(),
        }
    }

    pub(super) fn len(&self) -> usize {
        self.plant + self.own + self.estimates + self.observer
    }

    /// m.
    pub(super) fn dim(&self) -> usize {
        self.dim
    }

    /// The parts of an own state `y` (or of a direction), as the closed loop reads them.
    pub(super) fn parts<'a>(&self, y: &'a [f64]) -> PlayerParts<'a> {
        PlayerParts {
            plant: &y[..self.plant],
            integral: &y[self.integral()],
            estimates: &y[self.estimates()],
            observer: &y[self.observer()],
            announced: &y[self.announced()],
            profile: (&y[self.estimates()], self.dim),
        }
    }

    /// The announced decision in the own state: x_i, or the law's r_i.
    pub(super) fn announced(&self) -> Range<usize> {
        let start = if self.announce_own { self.plant } else { 0 };
        start..start + self.dim
    }

    fn integral(&self) -> Range<usize> {
        self.plant..self.plant + self.own
    }

    pub(super) fn estimates(&self) -> Range<usize> {
        let s = self.integral().end;
        s..s + self.estimates
    }

    fn observer(&self) -> Range<usize> {
        let s = self.estimates().end;
        s..s + self.observer
    }

    /// The controller's part: y_i, x̂^i and the observer.
    fn controller(&self) -> Range<usize> {
        self.plant..self.len()
    }
}

/// Moves player i's part of a closed-loop state (observer block as the scaled errors
/// ẽ^(l) = (z^(l) − x^(l))/r^l) to and from its own state (observer as ζ^(l) = ẽ^(l) + x^(l)/r^l
/// for a digital controller, as ẽ^(l) for `Scatter::plain`).
#[derive(Clone, Copy)]
pub struct Scatter<'a> {
    layout: StateLayout,
    own: Own,
    player: Player,
    observer: Option<&'a Observer>,
}

impl Scatter<'_> {
    /// Player i's parts copied as they are (the observer as the closed loop's scaled errors).
    pub(super) fn plain(layout: StateLayout, player: Player) -> Scatter<'static> {
        Scatter {
            layout,
            own: Own::new(&layout),
            player,
            observer: None,
        }
    }

    /// The solver `solver` for the own state, a per-state `atol` taken at the player's
    /// entries, and the own state read from the closed-loop state `initial`.
    pub(super) fn carried(&self, solver: &SolverConfig, initial: &[f64]) -> Carried {
        let mut carried = Carried::new(vec![0.0; self.own.len()], solver.clone());
        self.read(initial, &mut carried.state);
        if solver.atol.len() > 1 {
            carried.solver.atol = (0..self.own.len())
                .map(|k| solver.atol[self.loop_index(k)])
                .collect();
        }
        carried
    }

    /// The closed-loop block of entry k of the own state, named.
    pub(super) fn block(&self, k: usize) -> String {
        self.layout.block_of(self.loop_index(k)).to_string()
    }

    /// Writes the player's own state `own` into its parts of the closed-loop state `state`.
    pub fn write(&self, own: &[f64], state: &mut [f64]) {
        let (l, i, o) = (&self.layout, self.player, &self.own);
        state[l.plant(i)].copy_from_slice(&own[..o.plant]);
        state[l.integral(i)].copy_from_slice(&own[o.integral()]);
        state[l.estimates(i)].copy_from_slice(&own[o.estimates()]);
        let (at, m) = (l.observer(i), l.dim());
        match self.observer {
            Some(obs) => {
                for (k, z) in own[o.observer()].iter().enumerate() {
                    state[at.start + k] = z - own[k] / obs.scale(k / m);
                }
            }
            None => state[at].copy_from_slice(&own[o.observer()]),
        }
    }

    /// Reads the player's own state from the closed-loop state `state` into `own`.
    fn read(&self, state: &[f64], own: &mut [f64]) {
        let (l, i, o) = (&self.layout, self.player, &self.own);
        own[..o.plant].copy_from_slice(&state[l.plant(i)]);
        own[o.integral()].copy_from_slice(&state[l.integral(i)]);
        own[o.estimates()].copy_from_slice(&state[l.estimates(i)]);
        let (at, m) = (l.observer(i), l.dim());
        match self.observer {
            Some(obs) => {
                for (k, z) in own[o.observer()].iter_mut().enumerate() {
                    *z = state[at.start + k] + state[l.plant(i).start + k] / obs.scale(k / m);
                }
            }
            None => own[o.observer()].copy_from_slice(&state[at]),
        }
    }

    /// The closed-loop index of entry k of the player's own state.
    fn loop_index(&self, k: usize) -> usize {
        let (l, i, o) = (&self.layout, self.player, &self.own);
        if k < o.plant {
            l.plant(i).start + k
        } else if k < o.estimates().start {
            l.integral(i).start + k - o.plant
        } else if k < o.observer().start {
            l.estimates(i).start + k - o.estimates().start
        } else {
            l.observer(i).start + k - o.observer().start
        }
    }
}

/// What the controller read and computed at its last sample, held over the period.
#[derive(Clone, Debug)]
struct Sampled {
    /// u_i (m).
    input: Vec<f64>,
    /// The plant as measured: x_i, …, x_i^(n−1) for (s.al), x_i (then zeros) for (o.al).
    measured: Vec<f64>,
    /// b^i and c^i of the held messages (N·m each).
    offset: Vec<f64>,
    decay: Vec<f64>,
    /// The consensus row of the held messages under the augmented estimator (else empty).
    consensus: Vec<f64>,
    /// m zeros.
    zeros: Vec<f64>,
}

/// What a digital controller carries from one sample to the next
/// ([`DigitalPlayer::snapshot_into`]), whole: a killed agent's checkpoint restarts it from this
/// exactly ([`DigitalPlayer::resume`]).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlayerSnapshot {
    /// Samples taken.
    pub samples: u64,
    /// The player's own state: plant, y_i, x̂^i, the observer as ζ.
    pub state: Vec<f64>,
    /// u_i as held.
    pub input: Vec<f64>,
    /// The plant as last measured.
    pub measured: Vec<f64>,
    /// b^i of the held messages.
    pub offset: Vec<f64>,
    /// c^i.
    pub decay: Vec<f64>,
    /// The consensus row (empty but under the augmented estimator).
    pub consensus: Vec<f64>,
    /// The controller's rates at the last sample (its Euler step).
    pub rate: Vec<f64>,
    /// The step size the last period's integrator proposed.
    pub step: Option<f64>,
    /// Restarted and not sampled since.
    pub off: bool,
}

/// The plant chain of player i under a held input: d/dt (x_i, …, x_i^(n−1)) =
/// (x_i', …, x_i^(n−1), f_i(x_i, …, x_i^(n−1), w_i) + u_i), or its JVP (u_i held, so it
/// drops out).
pub(super) struct PlantRates<'p, D> {
    pub(super) dynamics: &'p D,
    pub(super) player: Player,
    /// m.
    pub(super) dim: usize,
    /// u_i.
    pub(super) input: &'p [f64],
}

impl<D: PlayerDynamics> PlantRates<'_, D> {
    /// The rates at time `t` and plant state `x` (or the JVP along `direction`) into `out`.
    pub(super) fn rates(&self, t: f64, x: &[f64], direction: Option<&[f64]>, out: &mut [f64]) {
        let chain_end = x.len() - self.dim;
        out[..chain_end].copy_from_slice(&direction.unwrap_or(x)[self.dim..]);
        let accel = &mut out[chain_end..];
        match direction {
            None => {
                self.dynamics.drift_into(self.player, t, x, accel);
                accel.iter_mut().zip(self.input).for_each(|(a, u)| *a += u);
            }
            Some(d) => self.dynamics.drift_jvp_into(self.player, t, x, d, accel),
        }
    }
}

/// The plant's ODE over one period.
pub(super) struct PlantFlow<'p, D> {
    pub(super) rates: PlantRates<'p, D>,
    /// The period's start: the flow's time 0.
    pub(super) t0: f64,
    /// n·m.
    pub(super) len: usize,
}

impl<D: PlayerDynamics> OdeSystem for PlantFlow<'_, D> {
    type Preconditioner = Unpreconditioned;

    fn len(&self) -> usize {
        self.len
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.rates.rates(self.t0 + t, y, None, out);
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.rates.rates(self.t0 + t, y, Some(v), out);
    }

    fn preconditioner(&self) -> Unpreconditioned {
        Unpreconditioned
    }
}

/// Player i's rates over one period: the ODE its integrator steps.
struct PeriodFlow<'p, G, D> {
    cl: &'p ClosedLoop<G, D>,
    player: Player,
    own: Own,
    exact: bool,
    /// The plant flows here (else another process owns it, [`DigitalPlayer::plant_elsewhere`]).
    plant_here: bool,
    /// The period's start: the flow's time 0.
    t0: f64,
    sampled: &'p Sampled,
}

impl<G: Game, D: PlayerDynamics> PeriodFlow<'_, G, D> {
    /// The controller's rates at `state` (or their JVP along `direction`) into `out` (the
    /// controller's part); with `input`, u_i from the states at `state` too.
    fn controller(
        &self,
        state: &[f64],
        direction: Option<&[f64]>,
        out: &mut [f64],
        input: Option<&mut [f64]>,
    ) {
        let (cl, o, s) = (self.cl, self.own, self.sampled);
        let m = o.dim;
        let src = direction.unwrap_or(state);
        let (own_rate, rest) = out.split_at_mut(o.own);
        let (est_out, obs_out) = rest.split_at_mut(o.estimates);
        // the gradient (and a disagreement) is held where the estimator's rates go next
        let (gradient, scratch) = est_out.split_at_mut(m);
        // the sampled x_i, or the controller's own r_i as it flows
        let (decision, ddecision) = match o.announce_own {
            false => (&s.measured[..m], &s.zeros[..]),
            true => (&state[o.announced()], &src[o.announced()]),
        };
        let view = View::new(self.player, decision, &state[o.estimates()]);
        match direction {
            None => cl.game().gradient_into(&view, gradient),
            Some(d) => {
                let dview = View::new(self.player, ddecision, &d[o.estimates()]);
                cl.game().gradient_jvp_into(&view, &dview, gradient);
            }
        }
        let observer = cl.observer();
        let derivatives = match (observer, direction) {
            (Some(ob), _) => Derivatives::scaled(m, &src[o.observer()], ob),
            (None, None) => Derivatives::measured(m, &s.measured),
            (None, Some(_)) => Derivatives::zero(m),
        };
        let disagreement = match s.consensus.is_empty() || scratch.len() < m {
            true => &[][..],
            false => {
                let d = if direction.is_some() {
                    ddecision
                } else {
                    decision
                };
                held_disagreement_into(&s.consensus, d, direction.is_some(), scratch);
                &scratch[..m]
            }
        };
        let reads = LawInput {
            derivatives,
            own: &src[o.integral()],
            gradient,
            disagreement,
        };
        match input {
            Some(u) => {
                u.fill(0.0);
                cl.law().control(reads, own_rate, u);
            }
            None => cl.law().own_rates(reads, own_rate),
        }
        let est = &src[o.estimates()];
        if direction.is_some() {
            for ((r, x), c) in est_out.iter_mut().zip(est).zip(&s.decay) {
                *r = -c * x;
            }
        } else {
            for (((r, x), c), b) in est_out.iter_mut().zip(est).zip(&s.decay).zip(&s.offset) {
                *r = b - c * x;
            }
        }
        if let Some(ob) = observer {
            let x = if direction.is_some() {
                &s.zeros
            } else {
                decision
            };
            ob.scaled_rhs_into(&src[o.observer()], x, obs_out);
        }
    }

    /// The flow (or its JVP along `direction`) at flow time `t`.
    fn flow(&self, t: f64, state: &[f64], direction: Option<&[f64]>, out: &mut [f64]) {
        let o = self.own;
        let (plant_out, controller_out) = out.split_at_mut(o.plant);
        if self.plant_here {
            let plant = PlantRates {
                dynamics: self.cl.dynamics(),
                player: self.player,
                dim: o.dim,
                input: &self.sampled.input,
            };
            let d = direction.map(|d| &d[..o.plant]);
            plant.rates(self.t0 + t, &state[..o.plant], d, plant_out);
        } else {
            // another process owns the plant: its part holds the last measurement
            plant_out.fill(0.0);
        }
        if self.exact {
            self.controller(state, direction, controller_out, None);
        } else {
            controller_out.fill(0.0);
        }
    }
}

impl<G: Game, D: PlayerDynamics> OdeSystem for PeriodFlow<'_, G, D> {
    type Preconditioner = Unpreconditioned;

    fn len(&self) -> usize {
        self.own.len()
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.flow(t, y, None, out);
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.flow(t, y, Some(v), out);
    }

    fn preconditioner(&self) -> Unpreconditioned {
        Unpreconditioned
    }
}

/// One player's digital controller and its plant.
///
/// # Examples
///
/// ```
/// use nashflow::prelude::*;
/// use nashflow::sampled::{ControlMethod, Controller, HeldInbox};
/// use nashflow::sim::DigitalPlayer;
/// use nashflow::solve::SolverConfig;
///
/// let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)])?;
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
///     MarketPrice { p0: 10.0, p1: 0.1 },
///     1,
/// )?;
/// let law = StateLaw::new(Gains::new(2.0, 1.0, 5.0, 2.0), HurwitzPolynomial::binomial(1, 1.0))?;
/// let cl = ClosedLoop::new(graph, game, nashflow::dynamics::Integrator::new(2)?, law)?;
/// let y0 = cl.initial_state().decisions(&[0.0, 0.0])?.build();
/// let controller = Controller { period: 0.01, method: ControlMethod::Exact };
/// let solver = SolverConfig::default();
/// let mut p = DigitalPlayer::new(&cl, Player::new(0), controller, &solver, &y0);
/// let held = HeldInbox::new(&cl, &y0);
/// p.sample(&held);
/// p.advance(0.0, 0.01, &[], &std::sync::atomic::AtomicBool::new(false), 1e10, |_, _| {})
///     .map_err(|stop| stop.to_string())?;
/// assert_eq!(p.samples(), 1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct DigitalPlayer<'a, G, D> {
    cl: &'a ClosedLoop<G, D>,
    player: Player,
    own: Own,
    controller: Controller,
    /// The player's own state and its integration.
    carried: Carried,
    sampled: Sampled,
    /// The controller's rates at the last sample (its Euler step).
    rate: Vec<f64>,
    samples: u64,
    /// Resumed after being down and not sampled since ([`DigitalPlayer::resume`]).
    off: bool,
    /// The plant is another process's ([`DigitalPlayer::plant_elsewhere`]).
    elsewhere: bool,
}

/// What a digital controller reads of its plant at a sample, and all it reads: x_i, …,
/// x_i^(n−1) under the state law (s.al); x_i alone (m values) under the output law (o.al),
/// whose observer estimates the derivatives. Made by [`Measurement::new`], which checks it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement<'a>(&'a [f64]);

impl<'a> Measurement<'a> {
    /// `values` as the measurement of `player`, if it has the player's
    /// [`DigitalPlayer::measurement_len`] values, all finite.
    ///
    /// # Errors
    /// What is wrong with `values`.
    pub fn new<G: Game, D: PlayerDynamics>(
        player: &DigitalPlayer<'_, G, D>,
        values: &'a [f64],
    ) -> Result<Self, String> {
        let len = player.measurement_len();
        if values.len() != len {
            return Err(format!("{} values where {len} are measured", values.len()));
        }
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(format!("value {} is not finite", k + 1));
        }
        Ok(Measurement(values))
    }

    /// The values.
    pub fn values(&self) -> &'a [f64] {
        self.0
    }
}

impl<'a, G: Game, D: PlayerDynamics> DigitalPlayer<'a, G, D> {
    /// Player `player` of `cl` under `controller`, integrated with `solver` (a per-state
    /// `atol` is taken at the player's entries), from its part of the closed-loop state
    /// `initial`.
    pub fn new(
        cl: &'a ClosedLoop<G, D>,
        player: Player,
        controller: Controller,
        solver: &SolverConfig,
        initial: &[f64],
    ) -> Self {
        let l = cl.layout();
        let own = Own::new(l);
        let scatter = Scatter {
            layout: *l,
            own,
            player,
            observer: cl.observer(),
        };
        DigitalPlayer {
            cl,
            player,
            own,
            controller,
            carried: scatter.carried(solver, initial),
            sampled: Sampled {
                input: vec![0.0; own.dim],
                measured: initial[l.plant(player)].to_vec(),
                offset: vec![0.0; own.estimates],
                decay: vec![0.0; own.estimates],
                consensus: Vec::new(),
                zeros: vec![0.0; own.dim],
            },
            rate: vec![0.0; own.len() - own.plant],
            samples: 0,
            off: false,
            elsewhere: false,
        }
    }

    /// The player.
    pub fn player(&self) -> Player {
        self.player
    }

    /// Samples taken.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The counters of every period's integration so far.
    pub fn stats(&self) -> SolverStats {
        self.carried.stats
    }

    /// The player's own state: plant, y_i, x̂^i, and the observer as ζ.
    pub fn state(&self) -> &[f64] {
        &self.carried.state
    }

    /// How the player's own states map into the closed-loop state.
    pub fn scatter(&self) -> Scatter<'a> {
        Scatter {
            layout: *self.cl.layout(),
            own: self.own,
            player: self.player,
            observer: self.cl.observer(),
        }
    }

    /// u_i as held since the last sample.
    pub fn input(&self) -> &[f64] {
        &self.sampled.input
    }

    /// Everything the player carries from one sample to the next, into `snap` (its buffers
    /// reused): what [`DigitalPlayer::resume`] restarts it from exactly.
    pub fn snapshot_into(&self, snap: &mut PlayerSnapshot) {
        let copy = |to: &mut Vec<f64>, from: &[f64]| {
            to.clear();
            to.extend_from_slice(from);
        };
        let s = &self.sampled;
        copy(&mut snap.state, &self.carried.state);
        copy(&mut snap.input, &s.input);
        copy(&mut snap.measured, &s.measured);
        copy(&mut snap.offset, &s.offset);
        copy(&mut snap.decay, &s.decay);
        copy(&mut snap.consensus, &s.consensus);
        copy(&mut snap.rate, &self.rate);
        (snap.samples, snap.step, snap.off) = (self.samples, self.carried.step, self.off);
    }

    /// The player as `snap` took it ([`DigitalPlayer::snapshot_into`]): its plant, its
    /// controller's states (y_i, x̂^i, the observer), what it sampled and the input its
    /// actuator holds, so that it goes on exactly where it was. With `down` the controller was
    /// not running in between (a killed process): until its next sample its states stay as
    /// they were and the plant flows under the held input; that sample takes no Euler step.
    ///
    /// # Errors
    /// A snapshot of another player's shape (another scenario), naming the part.
    pub fn resume(&mut self, snap: &PlayerSnapshot, down: bool) -> Result<(), String> {
        let s = &mut self.sampled;
        let parts: [(&str, &mut Vec<f64>, &[f64]); 7] = [
            ("state", &mut self.carried.state, &snap.state),
            ("input", &mut s.input, &snap.input),
            ("measured", &mut s.measured, &snap.measured),
            ("offset", &mut s.offset, &snap.offset),
            ("decay", &mut s.decay, &snap.decay),
            ("rate", &mut self.rate, &snap.rate),
            ("consensus", &mut s.consensus, &snap.consensus),
        ];
        for (name, to, from) in &parts {
            // the consensus row is empty, or one per estimator kind: its length is the law's
            let fits = to.len() == from.len() || *name == "consensus";
            if !fits || from.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "its {name} has {} values, not {} finite ones",
                    from.len(),
                    to.len()
                ));
            }
        }
        for (_, to, from) in parts {
            to.clear();
            to.extend_from_slice(from);
        }
        self.samples = snap.samples;
        self.carried.step = snap.step.filter(|h| h.is_finite() && *h > 0.0);
        self.off = snap.off || down;
        Ok(())
    }

    fn flow(&self, t0: f64) -> PeriodFlow<'_, G, D> {
        let status = (self.off, self.elsewhere);
        flow(
            self.cl,
            self.player,
            self.controller,
            &self.sampled,
            t0,
            status,
        )
    }

    /// Hands the plant to another process: from now on the player's plant part holds what
    /// [`DigitalPlayer::sample_measured`] was given (under (o.al) x_i alone, the derivatives
    /// zero: nothing reads them) and does not flow here.
    pub fn plant_elsewhere(&mut self) {
        self.elsewhere = true;
    }

    /// How many values a measurement has: n·m (x_i, …, x_i^(n−1)) under (s.al), m (x_i)
    /// under (o.al).
    pub fn measurement_len(&self) -> usize {
        if self.cl.observer().is_some() {
            self.own.dim
        } else {
            self.own.plant
        }
    }

    /// The spectral radius of the Jacobian of the player's flow at its state (for `auto`).
    pub fn spectral_radius(&self) -> f64 {
        spectral_radius_estimate(&self.flow(0.0), &self.carried.state)
    }

    /// The first non-finite entry of the flow at t = 0, named by its closed-loop block.
    pub fn non_finite_rate(&self) -> Option<String> {
        let mut rate = vec![0.0; self.own.len()];
        self.flow(0.0).rhs_into(0.0, &self.carried.state, &mut rate);
        let bad = rate.iter().position(|v| !v.is_finite())?;
        Some(format!(
            "the time derivative of the {}",
            self.scatter().block(bad)
        ))
    }

    /// The sample at `t`: the controller's Euler step from the last sample (`euler`), the
    /// plant measured, the messages player i holds in `held` read, and u_i computed and held.
    pub fn sample(&mut self, held: &HeldInbox) {
        let len = self.measurement_len();
        self.sampled.measured[..len].copy_from_slice(&self.carried.state[..len]);
        self.sample_from(held);
    }

    /// [`DigitalPlayer::sample`] with the plant measured elsewhere
    /// ([`DigitalPlayer::plant_elsewhere`]): `measured` is all the controller learns of it.
    ///
    /// # Panics
    /// On a plant that is here (its measurement is its own).
    pub fn sample_measured(&mut self, measured: Measurement<'_>, held: &HeldInbox) {
        assert!(self.elsewhere, "sample_measured needs plant_elsewhere");
        let v = measured.0;
        self.carried.state[..v.len()].copy_from_slice(v);
        self.sampled.measured[..v.len()].copy_from_slice(v);
        self.sample_from(held);
    }

    /// The sample, `sampled.measured` filled.
    fn sample_from(&mut self, held: &HeldInbox) {
        let o = self.own;
        if self.controller.method == ControlMethod::Euler && self.samples > 0 && !self.off {
            let tc = self.controller.period;
            for (s, r) in self.carried.state[o.controller()]
                .iter_mut()
                .zip(&self.rate)
            {
                *s += tc * r;
            }
        }
        let (b, c, consensus) = held.rows(self.player);
        self.sampled.offset.copy_from_slice(b);
        self.sampled.decay.copy_from_slice(c);
        self.sampled.consensus.clear();
        self.sampled.consensus.extend_from_slice(consensus);
        let mut input = std::mem::take(&mut self.sampled.input);
        let mut rate = std::mem::take(&mut self.rate);
        self.flow(0.0)
            .controller(&self.carried.state, None, &mut rate, Some(&mut input));
        self.sampled.input = input;
        self.rate = rate;
        self.samples += 1;
        self.off = false;
    }

    /// The message the player sends after its sample ((N + 1)·m values into `out`): its
    /// measured decision (or the law's r_i, [`StateLayout::announced`]), then its estimates.
    pub fn message_into(&self, out: &mut [f64]) {
        let m = self.own.dim;
        match self.own.announce_own {
            false => out[..m].copy_from_slice(&self.sampled.measured[..m]),
            true => out[..m].copy_from_slice(&self.carried.state[self.own.announced()]),
        }
        out[m..].copy_from_slice(&self.carried.state[self.own.estimates()]);
    }

    /// Integrates the period from `t0` to `t1` under the held input, showing the state at
    /// each time of `grid` (within (t0, t1)) to `on_grid` with its index. Stops when `stop`
    /// is set, on a non-finite state, or beyond `bound`; the state is then the last one shown.
    ///
    /// # Errors
    /// Why the period could not be completed.
    pub fn advance(
        &mut self,
        t0: f64,
        t1: f64,
        grid: &[f64],
        stop: &AtomicBool,
        bound: f64,
        on_grid: impl FnMut(usize, &[f64]),
    ) -> Result<(), StopReason> {
        let status = (self.off, self.elsewhere);
        let flow = flow(
            self.cl,
            self.player,
            self.controller,
            &self.sampled,
            t0,
            status,
        );
        let scatter = self.scatter();
        let block = |k: usize| scatter.block(k);
        let span = Span {
            t0,
            t1,
            grid,
            stop,
            bound,
        };
        if flow.exact || !flow.plant_here {
            return self.carried.integrate(&flow, span, block, on_grid);
        }
        // the controller's states are held between samples (Euler, or off): the plant
        // alone flows, its n·m states, not the whole own state with zero rates
        let plant = PlantFlow {
            rates: PlantRates {
                dynamics: self.cl.dynamics(),
                player: self.player,
                dim: self.own.dim,
                input: &self.sampled.input,
            },
            t0,
            len: self.own.plant,
        };
        self.carried.integrate(&plant, span, block, on_grid)
    }
}

/// The span one integrator covers: from `t0` to `t1`, showing the state at the times of
/// `grid` inside it; stopped by `stop`, a non-finite state or a norm beyond `bound`.
pub(super) struct Span<'g> {
    pub(super) t0: f64,
    pub(super) t1: f64,
    pub(super) grid: &'g [f64],
    pub(super) stop: &'g AtomicBool,
    pub(super) bound: f64,
}

/// What carries from one period's integration to the next: the state (swapped with
/// `scratch` when a period completes), the solver, the step size the last integrator
/// proposed, and the counters.
pub(super) struct Carried {
    pub(super) state: Vec<f64>,
    pub(super) scratch: Vec<f64>,
    pub(super) solver: SolverConfig,
    /// `solver` for the first `.0` entries alone (a per-state `atol` cut to them), made the
    /// first time a system flows fewer entries than the state has.
    prefix: Option<(usize, SolverConfig)>,
    pub(super) step: Option<f64>,
    pub(super) stats: SolverStats,
    /// The integrator's storage, reused period after period.
    pub(super) workspace: Workspace,
}

impl Carried {
    /// Starts from `state`, integrated with `solver`.
    pub(super) fn new(state: Vec<f64>, solver: SolverConfig) -> Self {
        Carried {
            scratch: vec![0.0; state.len()],
            state,
            solver,
            prefix: None,
            step: None,
            stats: SolverStats::default(),
            workspace: Workspace::default(),
        }
    }

    /// Makes `prefix` the solver for a system that flows the first `len` entries of the
    /// state, where that differs from `solver` (a per-state `atol`, fewer entries).
    fn cut_solver(&mut self, len: usize) {
        let differs = len < self.state.len() && self.solver.atol.len() > 1;
        if differs && self.prefix.as_ref().is_none_or(|(n, _)| *n != len) {
            let mut cut = self.solver.clone();
            cut.atol.truncate(len);
            self.prefix = Some((len, cut));
        }
    }

    /// Integrates `system` (time 0 at `span.t0`) over the span with a fresh integrator,
    /// started with the step the last one proposed; `block` names the part of entry k.
    /// `system` flows the first `system.len()` entries of the state; the rest is held (an
    /// Euler controller's states between its samples), shown as it is and checked once.
    pub(super) fn integrate<S: OdeSystem>(
        &mut self,
        system: &S,
        span: Span<'_>,
        block: impl Fn(usize) -> String,
        mut on_grid: impl FnMut(usize, &[f64]),
    ) -> Result<(), StopReason> {
        let Span {
            t0,
            t1,
            grid,
            stop,
            bound,
        } = span;
        let len = system.len();
        let (held, from_held) = (&self.state[len..], |k: usize| block(len + k));
        check_state(t0, held, (&AtomicBool::new(false), bound), from_held)?;
        self.scratch[len..].copy_from_slice(&self.state[len..]);
        self.cut_solver(len);
        let solver = match &self.prefix {
            Some((n, cut)) if *n == len => cut,
            _ => &self.solver,
        };
        let (flowing, scratch) = (&self.state[..len], &mut self.scratch);
        let workspace = &mut self.workspace;
        let outcome = with_integrator_in(system, flowing, solver, self.step, workspace, |integ| {
            let done = (|| {
                integ.set_stop_time(t1 - t0).map_err(failed)?;
                let mut next = 0;
                while integ.t() < t1 - t0 {
                    integ.step().map_err(failed)?;
                    let t = t0 + integ.t();
                    check_state(t, integ.state(), (stop, bound), &block)?;
                    while next < grid.len() && grid[next] - t0 <= integ.t() {
                        integ
                            .interpolate_into(grid[next] - t0, &mut scratch[..len])
                            .map_err(failed)?;
                        on_grid(next, scratch);
                        next += 1;
                    }
                }
                scratch[..len].copy_from_slice(integ.state());
                Ok(())
            })();
            (done, integ.stats(), integ.proposed_step())
        });
        let (done, stats, step) = outcome.map_err(failed)?;
        add_stats(&mut self.stats, stats);
        done?;
        self.step = Some(step);
        std::mem::swap(&mut self.state, &mut self.scratch);
        Ok(())
    }
}

/// Player i's flow over the period from `t0`, under what it sampled; `(off, elsewhere)`: its
/// controller restarted and not yet sampled, its plant another process's.
fn flow<'p, G: Game, D: PlayerDynamics>(
    cl: &'p ClosedLoop<G, D>,
    player: Player,
    controller: Controller,
    sampled: &'p Sampled,
    t0: f64,
    (off, elsewhere): (bool, bool),
) -> PeriodFlow<'p, G, D> {
    PeriodFlow {
        cl,
        player,
        own: Own::new(cl.layout()),
        exact: controller.method == ControlMethod::Exact && !off,
        plant_here: !elsewhere,
        t0,
        sampled,
    }
}

/// When a digital controller samples: step s of a run is the instant s·T_c (or t_end, where
/// the run ends between two samples), and samples there unless it is t_end short of s·T_c.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleClock {
    /// T_c.
    pub period: f64,
    /// The run's end.
    pub t_end: f64,
}

impl SampleClock {
    /// The instant of step s.
    pub fn instant(&self, s: u64) -> f64 {
        (s as f64 * self.period).min(self.t_end)
    }

    /// Whether the controller samples at step s (within rounding of its instant).
    pub fn samples_at(&self, s: u64) -> bool {
        s as f64 * self.period <= due_by(self.instant(s))
    }
}

/// Events within rounding of `t` (a few ulps, as k·P + t_j and j·T_s may differ) count as
/// due at `t`: stopping between them would ask the integrator for a step of 1e-17 s.
pub(super) fn due_by(t: f64) -> f64 {
    t + 64.0 * f64::EPSILON * t.abs().max(1.0)
}

/// The counters of several integrations, summed.
pub(super) fn total_stats(parts: impl IntoIterator<Item = SolverStats>) -> SolverStats {
    parts
        .into_iter()
        .fold(SolverStats::default(), |mut total, more| {
            add_stats(&mut total, more);
            total
        })
}

/// `total` += `more`, counter by counter.
fn add_stats(total: &mut SolverStats, more: SolverStats) {
    total.steps += more.steps;
    total.rejected_steps += more.rejected_steps;
    total.rhs_evaluations += more.rhs_evaluations;
    total.jacobian_evaluations += more.jacobian_evaluations;
    total.jvp_evaluations += more.jvp_evaluations;
}
