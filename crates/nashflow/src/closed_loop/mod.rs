//! The closed loop (csys): plants (sys) under the state-based law (s.al) with the estimator
//! (s.algc), assembled into one right-hand side from the per-player pieces; with an observer,
//! the closed loop (csys1) of the output-based law (o.al), which feeds the observer's z_i^(l)
//! to the same law in place of x_i^(l).
//!
//! For each player i the right-hand side
//! 1. shifts the derivative chain, d/dt x_i^(l−1) = x_i^(l);
//! 2. evaluates the drift f_i and the gradient ∇_{x_i}J_i(x_i, x̂_{−i}) on i's own view;
//! 3. applies the law, x_i^(n) = f_i + u_i and dy_i/dt;
//! 4. runs the estimator of i on the messages of its in-neighbours only.
//!
//! Nothing is allocated. Cost per evaluation: for the estimator 3·N·m + 3·m flops per edge,
//! i.e. about 3·|E|·N·m in all (the dominant term), plus N gradient evaluations of the game
//! and N drift evaluations. The Jacobian-vector product runs the same code with the
//! directional derivatives of the game and the drift (the law and the estimator are linear).
//!
//! The closed loop is a pure right-hand side. For the Krylov solvers it builds a
//! preconditioner of I − c·J ([`BlockPreconditioner`], owned and refreshed by the
//! integrator): block-Jacobi over each player's own states and over each player's observer,
//! and a symmetric Gauss–Seidel sweep of the estimator block.

mod initial;
mod layout;
mod observer_block;
mod player_blocks;
mod preconditioner;
mod shifted_inverse;

pub use initial::{EstimatesStart, InitialState, ObserverStart};
pub(crate) use layout::PlayerParts;

pub use layout::{Block, StateLayout};
pub use preconditioner::BlockPreconditioner;

use crate::control::{
    Derivatives, EstimatorKind, Gains, GainsError, Law, LawInput, Message, Observer,
    estimator_kind_rhs_into,
};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::{Digraph, Player};
use rayon::prelude::*;
use std::sync::Arc;

/// A mismatch between the pieces of a closed loop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ClosedLoopError {
    /// The game and the graph disagree on N.
    #[error("the game has {game} players but the graph has {graph}")]
    PlayerCount {
        /// N of the game.
        game: usize,
        /// N of the graph.
        graph: usize,
    },
    /// A replacement game of another decision dimension.
    #[error("the game has decisions in R^{game} but the closed loop in R^{closed_loop}")]
    Dim {
        /// m of the game.
        game: usize,
        /// m of the closed loop.
        closed_loop: usize,
    },
    /// The observer's polynomial does not fit the dynamics' order.
    #[error(
        "the dynamics have order {dynamics} but the observer polynomial has degree {observer} (needs the order)"
    )]
    ObserverOrder {
        /// n of the dynamics.
        dynamics: usize,
        /// β's degree.
        observer: usize,
    },
    /// A gain of the law that is not finite and positive.
    #[error(transparent)]
    Gains(#[from] GainsError),
    /// New gains for a law whose gains are not the paper's four.
    #[error("the law `{law}` cannot take the paper's gains (alpha1, alpha2, alpha3, eps)")]
    NotTunable {
        /// The law's name.
        law: &'static str,
    },
    /// Observer gains that are not finite and positive.
    #[error("observer gains ε = {eps}, μ = {mu}: both must be finite and > 0")]
    ObserverGains {
        /// ε.
        eps: f64,
        /// μ.
        mu: f64,
    },
    /// An initial profile of the wrong length.
    #[error("the initial {what} have {found} values, expected {expected} (N·m)")]
    InitialLength {
        /// Which part of the state.
        what: &'static str,
        /// Values given.
        found: usize,
        /// N·m.
        expected: usize,
    },
    /// The law's polynomial does not fit the dynamics' order.
    #[error(
        "the dynamics have order {dynamics} but the law has {law} derivative gains (needs order − 1)"
    )]
    Order {
        /// n of the dynamics.
        dynamics: usize,
        /// k's degree + 1.
        law: usize,
    },
}

/// The closed loop with a game and dynamics chosen at run time, as scenarios build it.
/// Game and dynamics are shared (`Arc`), so that copies with other gains are cheap.
///
/// Its methods `check` and `simulate` are the generic functions of
/// [`crate::check`] and [`crate::sim`] compiled once, in this crate. A generic function is
/// compiled again in every crate that calls it, its whole call tree with it: Rust shares no
/// generic instance between crates at opt-level 2 and above. The command line, the Python
/// bindings and the library's tests call the methods (or [`crate::report`]'s functions of a
/// `Problem`), and so compile none of that again.
pub type DynClosedLoop = ClosedLoop<Arc<dyn Game>, Arc<dyn PlayerDynamics>>;

/// The closed-loop system (csys), generic over the game and the dynamics (static dispatch in
/// the hot loop; `Box<dyn …>` works too).
#[derive(Clone, Debug)]
pub struct ClosedLoop<G, D> {
    layout: StateLayout,
    graph: Digraph,
    game: G,
    dynamics: D,
    law: Arc<dyn Law>,
    observer: Option<Observer>,
    /// d_in^i = Σ_k a_ik per player.
    in_degree: Vec<f64>,
    /// α3 of the law's estimator, read once (the right-hand side reads it per player).
    alpha3: f64,
    /// The law's estimator, read once.
    estimator: EstimatorKind,
}

impl<G: Game, D: PlayerDynamics> ClosedLoop<G, D> {
    /// Assembles the closed loop, checking that the pieces fit.
    pub fn new(
        graph: Digraph,
        game: G,
        dynamics: D,
        law: impl Law + 'static,
    ) -> Result<Self, ClosedLoopError> {
        Self::with_shared_law(graph, game, dynamics, Arc::new(law))
    }

    /// [`ClosedLoop::new`] with a law already shared (a copy of another closed loop's).
    pub fn with_shared_law(
        graph: Digraph,
        game: G,
        dynamics: D,
        law: Arc<dyn Law>,
    ) -> Result<Self, ClosedLoopError> {
        if game.players() != graph.players() {
            return Err(ClosedLoopError::PlayerCount {
                game: game.players(),
                graph: graph.players(),
            });
        }
        if law.order() != dynamics.order() {
            return Err(ClosedLoopError::Order {
                dynamics: dynamics.order(),
                law: law.order(),
            });
        }
        let in_degree = Player::all(graph.players())
            .map(|i| graph.in_degree(i))
            .collect();
        let mut layout = StateLayout::new(graph.players(), game.dim(), dynamics.order())
            .with_own(law.own_len(game.dim()));
        if law.announces_own() {
            layout = layout.with_announced_own();
        }
        if law.estimator() == EstimatorKind::FullInformation {
            layout = layout.with_full_information();
        }
        Ok(ClosedLoop {
            alpha3: law.estimator_gain(),
            estimator: law.estimator(),
            layout,
            graph,
            game,
            dynamics,
            law,
            observer: None,
            in_degree,
        })
    }

    /// Switches to the output-based law (o.al): the law reads the observer's z^(l).
    pub fn with_observer(mut self, observer: Observer) -> Result<Self, ClosedLoopError> {
        if observer.order() != self.layout.order() {
            return Err(ClosedLoopError::ObserverOrder {
                dynamics: self.layout.order(),
                observer: observer.order(),
            });
        }
        self.layout = self.layout.with_observer();
        self.observer = Some(observer);
        Ok(self)
    }

    /// This closed loop with the law's gains replaced, and with an observer its μ (and its ε,
    /// which follows the law's); k and β are kept.
    ///
    /// # Errors
    /// [`ClosedLoopError::Gains`] for a gain that is not finite and positive;
    /// [`ClosedLoopError::NotTunable`] under a law that does not take these gains.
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
    /// let law = StateLaw::new(Gains::new(1.0, 1.0, 1.0, 1.0), HurwitzPolynomial::binomial(1, 1.0))?;
    /// let cl = ClosedLoop::new(graph, game, Integrator::new(2)?, law)?;
    /// let faster = cl.with_gains(Gains::new(4.0, 2.0, 10.0, 2.0), None)?;
    /// let paper = faster.law().paper().unwrap();
    /// assert_eq!(paper.gains().alpha3, 10.0);
    /// assert_eq!(paper.polynomial().coefficients(), [1.0]); // k kept
    /// # Ok::<(), nashflow::Error>(())
    /// ```
    pub fn with_gains(mut self, gains: Gains, mu: Option<f64>) -> Result<Self, ClosedLoopError> {
        self.law = self
            .law
            .retuned(&gains)
            .ok_or(ClosedLoopError::NotTunable {
                law: self.law.name(),
            })??;
        self.alpha3 = self.law.estimator_gain();
        self.estimator = self.law.estimator();
        if let Some(observer) = &self.observer {
            let mu = mu.unwrap_or(observer.mu());
            let beta = observer.polynomial().clone();
            self.observer = Some(
                Observer::new(gains.eps, mu, beta)
                    .ok_or(ClosedLoopError::ObserverGains { eps: gains.eps, mu })?,
            );
        }
        Ok(self)
    }

    /// This closed loop with `game` in place of its game (same N and m), everything else kept.
    ///
    /// # Errors
    /// [`ClosedLoopError::PlayerCount`] or [`ClosedLoopError::Dim`] when `game` does not fit.
    pub fn with_game<H: Game>(self, game: H) -> Result<ClosedLoop<H, D>, ClosedLoopError> {
        if game.players() != self.layout.players() {
            return Err(ClosedLoopError::PlayerCount {
                game: game.players(),
                graph: self.layout.players(),
            });
        }
        if game.dim() != self.layout.dim() {
            return Err(ClosedLoopError::Dim {
                game: game.dim(),
                closed_loop: self.layout.dim(),
            });
        }
        Ok(ClosedLoop {
            layout: self.layout,
            graph: self.graph,
            game,
            dynamics: self.dynamics,
            law: self.law,
            observer: self.observer,
            in_degree: self.in_degree,
            alpha3: self.alpha3,
            estimator: self.estimator,
        })
    }

    /// This closed loop with its game and dynamics behind `Arc<dyn …>`: a [`DynClosedLoop`],
    /// whose checks and simulations are compiled once, in this crate.
    pub fn into_dyn(self) -> DynClosedLoop
    where
        G: 'static,
        D: 'static,
    {
        ClosedLoop {
            layout: self.layout,
            graph: self.graph,
            game: Arc::new(self.game),
            dynamics: Arc::new(self.dynamics),
            law: self.law,
            observer: self.observer,
            in_degree: self.in_degree,
            alpha3: self.alpha3,
            estimator: self.estimator,
        }
    }

    /// This closed loop on another graph of the same players, borrowing the game and the
    /// dynamics (a switching topology's graphs, each frozen).
    ///
    /// # Errors
    /// [`ClosedLoopError::PlayerCount`] for a graph of another size.
    pub fn on_graph(&self, graph: Digraph) -> Result<ClosedLoop<&G, &D>, ClosedLoopError> {
        let mut cl =
            ClosedLoop::with_shared_law(graph, &self.game, &self.dynamics, self.law.clone())?;
        if let Some(observer) = &self.observer {
            cl = cl.with_observer(observer.clone())?;
        }
        Ok(cl)
    }

    /// The observer of the output-based law, if any.
    pub fn observer(&self) -> Option<&Observer> {
        self.observer.as_ref()
    }

    /// The state layout.
    pub fn layout(&self) -> &StateLayout {
        &self.layout
    }

    /// The game.
    pub fn game(&self) -> &G {
        &self.game
    }

    /// The graph.
    pub fn graph(&self) -> &Digraph {
        &self.graph
    }

    /// The dynamics.
    pub fn dynamics(&self) -> &D {
        &self.dynamics
    }

    /// The law.
    pub fn law(&self) -> &dyn Law {
        &*self.law
    }

    /// The right-hand side of (csys) at (t, state), written into `out`, in this thread
    /// (split across threads: [`crate::solve::OdeSystem::rhs_split_into`], or through
    /// [`crate::solve::Threaded`]).
    pub fn rhs_into(&self, t: f64, state: &[f64], out: &mut [f64]) {
        self.eval(t, state, None, Inbox::Live, false, out);
    }

    /// The Jacobian of the right-hand side at (t, state) applied to `direction`, into `out`,
    /// in this thread.
    pub fn jvp_into(&self, t: f64, state: &[f64], direction: &[f64], out: &mut [f64]) {
        self.eval(t, state, Some(direction), Inbox::Live, false, out);
    }

    /// The right-hand side (or, with `direction`, its Jacobian-vector product) with the
    /// estimator reading its in-neighbours' messages from `inbox` (held messages, which are
    /// constants of the JVP: a networked run between two events); split across rayon's
    /// threads when `split` is set.
    pub fn eval_inbox_into(
        &self,
        t: f64,
        state: &[f64],
        direction: Option<&[f64]>,
        inbox: Inbox<'_>,
        split: bool,
        out: &mut [f64],
    ) {
        self.eval(t, state, direction, inbox, split, out);
    }

    /// The equilibrium of (csys) for a Nash equilibrium x* (Theorem `tm.equ1`):
    /// x^(l) = 0, the law's own states at rest ([`Law::own_at_rest`]; y* = f(x*, 0, …)/α2
    /// for (s.al)), x̂* = 1_N ⊗ x*.
    pub fn equilibrium_state(&self, x_star: &[f64]) -> Vec<f64> {
        let l = &self.layout;
        let m = l.dim();
        let mut s = vec![0.0; l.len()];
        for i in Player::all(l.players()) {
            let xi = &x_star[i.index() * m..(i.index() + 1) * m];
            s[l.decision(i)].copy_from_slice(xi);
            let plant = s[l.plant(i)].to_vec();
            let mut f = vec![0.0; m];
            self.dynamics.drift_into(i, 0.0, &plant, &mut f);
            self.law.own_at_rest(xi, &f, &mut s[l.integral(i)]);
            if !l.full_information() {
                s[l.estimates(i)].copy_from_slice(x_star);
            }
        }
        s
    }

    /// One evaluation: the right-hand side (`direction = None`) or its JVP. The law and the
    /// estimator are linear, so they read `direction` in place of `state` for the JVP.
    ///
    /// With `split`, the output is split into blocks of consecutive players (their plant,
    /// integral, estimate and observer slices are each contiguous) of about
    /// [`BLOCK_ESTIMATES`] estimate entries, run on rayon's threads; without, one block in
    /// this thread.
    fn eval(
        &self,
        t: f64,
        state: &[f64],
        direction: Option<&[f64]>,
        inbox: Inbox<'_>,
        split: bool,
        out: &mut [f64],
    ) {
        let l = &self.layout;
        let (n, m, players) = (l.order(), l.dim(), l.players());
        let (plant_out, rest_out) = out.split_at_mut(l.integral_offset());
        let (y_out, rest_out) = rest_out.split_at_mut(l.estimates_offset() - l.integral_offset());
        let (est_out, obs_out) = rest_out.split_at_mut(l.observer_offset() - l.estimates_offset());
        if !split {
            let outputs = Outputs {
                plant: plant_out,
                ydot: y_out,
                estimates: est_out,
                observer: obs_out,
            };
            self.eval_block(t, state, direction, inbox, 0, outputs);
            return;
        }
        let block = (BLOCK_ESTIMATES / (players * m))
            .max(1)
            .min(players.div_ceil(2));
        let (bp, by, be) = (block * n * m, block * l.own(), block * l.held());
        let blocks = players.div_ceil(block);
        let by_obs = if obs_out.is_empty() { 0 } else { bp };
        plant_out
            .par_chunks_mut(bp)
            .zip(blocks_of(y_out, by, blocks))
            .zip(blocks_of(est_out, be, blocks))
            .zip(blocks_of(obs_out, by_obs, blocks))
            .enumerate()
            .for_each(|(b, (((plant, ydot), estimates), observer))| {
                let outputs = Outputs {
                    plant,
                    ydot,
                    estimates,
                    observer,
                };
                self.eval_block(t, state, direction, inbox, b * block, outputs);
            });
    }

    /// Steps 1–3 of the right-hand side (or of its JVP) for player i: the derivative chain,
    /// drift and gradient, the law, and with the output-based law the observer, from the
    /// player's parts of the state (and of the direction) into the player's parts of `out`
    /// (its plant n·m, its law's own states, its estimates N·m and its observer n·m, empty
    /// without observer). The estimates' part only holds the gradient on the way: the
    /// estimator writes it after.
    #[inline(always)]
    fn eval_player(
        &self,
        t: f64,
        state: PlayerParts<'_>,
        direction: Option<PlayerParts<'_>>,
        i: Player,
        out: Outputs<'_>,
    ) {
        let l = &self.layout;
        let (n, m) = (l.order(), l.dim());
        let src = direction.unwrap_or(state);
        let (chain, accel) = out.plant.split_at_mut((n - 1) * m);
        // 1. the derivative chain
        chain.copy_from_slice(&src.plant[m..]);
        // 2. drift and gradient on i's own view (the estimates' part holds the gradient and,
        // under the augmented estimator, the disagreement that `eval_block` put there; with
        // no estimates, a buffer on the stack: a crate for this would bring its features into
        // the build of every package for eight numbers)
        // (initialised only in the branch that needs them: nothing extra per player otherwise)
        let (mut spare, mut spill): ([f64; 8], Vec<f64>);
        let (gradient, held) = match out.estimates.len() >= m {
            true => out.estimates.split_at_mut(m),
            false if m <= 8 => {
                spare = [0.0; 8];
                (&mut spare[..m], &mut [][..])
            }
            false => {
                spill = vec![0.0; m];
                (&mut spill[..], &mut [][..])
            }
        };
        let disagreement = match self.estimator {
            EstimatorKind::Augmented if held.len() >= m => &held[..m],
            _ => &[],
        };
        let view = state.view(i);
        match direction {
            None => {
                self.dynamics.drift_into(i, t, state.plant, accel);
                self.game.gradient_into(&view, gradient);
            }
            Some(d) => {
                self.dynamics
                    .drift_jvp_into(i, t, state.plant, d.plant, accel);
                let dview = d.view(i);
                self.game.gradient_jvp_into(&view, &dview, gradient);
            }
        }
        // 3. the law, on x^(l) or on the observer's z^(l) (linear: the JVP reads the direction)
        let derivatives = match &self.observer {
            None => Derivatives::measured(m, src.plant),
            Some(observer) => Derivatives::observed(m, src.plant, src.observer, observer),
        };
        let input = LawInput {
            derivatives,
            own: src.integral,
            gradient,
            disagreement,
        };
        self.law.control(input, out.ydot, accel);
        if let Some(observer) = &self.observer {
            observer.rhs_into(src.observer, accel, out.observer);
        }
    }

    /// Player i's part of the right-hand side (or of its JVP along `direction`) with its
    /// estimator reading the held messages folded into `held` = (b^i, c^i) of
    /// [`Inbox::Held`], from and into the player's parts laid out one after the other
    /// (x_i, …, x_i^(n−1) | the law's own states | x̂^i | the observer): between two events of
    /// a networked run nothing else enters it, so a player can be integrated on its own.
    pub(crate) fn player_rhs_into(
        &self,
        t: f64,
        i: Player,
        (state, direction): (PlayerParts<'_>, Option<PlayerParts<'_>>),
        (b, c, consensus): (&[f64], &[f64], &[f64]),
        out: &mut [f64],
    ) {
        let l = &self.layout;
        let (n, m) = (l.order(), l.dim());
        let (plant, rest) = out.split_at_mut(n * m);
        let (ydot, rest) = rest.split_at_mut(l.own());
        let (estimates, observer) = rest.split_at_mut(l.held());
        if !consensus.is_empty() {
            let decision = direction.unwrap_or(state).announced;
            held_disagreement_into(
                consensus,
                decision,
                direction.is_some(),
                &mut estimates[m..],
            );
        }
        let outputs = Outputs {
            plant,
            ydot,
            estimates: &mut *estimates,
            observer,
        };
        self.eval_player(t, state, direction, i, outputs);
        let jvp = direction.is_some();
        held_estimator_into(direction.unwrap_or(state).estimates, b, c, jvp, estimates);
    }

    /// [`ClosedLoop::eval`] for the consecutive players from `first` whose outputs are given.
    fn eval_block(
        &self,
        t: f64,
        state: &[f64],
        direction: Option<&[f64]>,
        inbox: Inbox<'_>,
        first: usize,
        mut out: Outputs<'_>,
    ) {
        let l = &self.layout;
        let (n, m) = (l.order(), l.dim());
        let src = direction.unwrap_or(state);
        let nm = l.held();
        let obs = if self.observer.is_some() { n * m } else { 0 };
        let sizes = (n * m, l.own(), nm, obs);
        for (b, i) in (first..first + out.plant.len() / (n * m))
            .map(Player::new)
            .enumerate()
        {
            let player_out = out.player(b, sizes);
            if self.estimator == EstimatorKind::Augmented {
                let out = &mut player_out.estimates[m..];
                match inbox {
                    Inbox::Live => self.disagreement_into(i, src, out),
                    Inbox::Held { consensus, .. } => {
                        let row = &consensus[i.index() * (m + 1)..(i.index() + 1) * (m + 1)];
                        let jvp = direction.is_some();
                        held_disagreement_into(row, &src[l.announced(i)], jvp, out);
                    }
                }
            }
            let (parts, dparts) = (l.parts(i, state), direction.map(|d| l.parts(i, d)));
            self.eval_player(t, parts, dparts, i, player_out);
            // 4. the estimator (s.algc), from in-neighbours' messages only
            if nm > 0 {
                let jvp = direction.is_some();
                let out = &mut out.estimates[b * nm..(b + 1) * nm];
                self.estimator_into(i, src, inbox, jvp, out);
            }
        }
    }
}

/// Where the estimator (s.algc) of each player reads its in-neighbours' messages (x_k, x̂^k).
#[derive(Clone, Copy, Debug)]
pub enum Inbox<'a> {
    /// From their current states: the paper's continuous, instant exchange.
    Live,
    /// Held messages, constant between events, folded per receiver into the affine form of
    /// (s.algc): dx̂^i/dt = b^i − c^i ⊙ x̂^i, with c^i = α3 (d_in^i 1 + the pinning weights
    /// a_ik on block k) and b^i = α3 (Σ_k a_ik x̂^k + a_ik x_k on block k), from the held
    /// x̂^k and x_k. One multiply-add per estimate, whatever the in-degree.
    Held {
        /// b^i for every player i (N·N·m).
        offset: &'a [f64],
        /// c^i for every player i (N·N·m).
        decay: &'a [f64],
        /// Under the augmented estimator, per receiver, Σ_k a_ik x̂_i^k then Σ_k a_ik from the
        /// held messages (N·(m + 1)); empty otherwise.
        consensus: &'a [f64],
    },
}

impl<G, D> ClosedLoop<G, D> {
    /// Σ_k a_ik (d_i − x̂_i^k) of player i from the live states (or directions) `src`, into
    /// the first m values of `out` (nothing when N = 1: no room is needed, nobody sends).
    fn disagreement_into(&self, i: Player, src: &[f64], out: &mut [f64]) {
        let l = &self.layout;
        let m = l.dim();
        let Some(out) = out.get_mut(..m) else { return };
        let mine = &src[l.announced(i)];
        out.fill(0.0);
        for (k, weight) in self.graph.in_neighbours(i) {
            let theirs = &src[l.estimate(k, i)];
            for ((o, d), x) in out.iter_mut().zip(mine).zip(theirs) {
                *o += weight * (d - x);
            }
        }
    }

    /// The estimator (s.algc) of player i into `out` (N·m): from its in-neighbours' states
    /// `src` (live) or the held messages of `inbox`, whose values are constants (they carry no
    /// direction in a Jacobian-vector product, `jvp`).
    #[inline]
    pub(crate) fn estimator_into(
        &self,
        i: Player,
        src: &[f64],
        inbox: Inbox<'_>,
        jvp: bool,
        out: &mut [f64],
    ) {
        let l = self.layout;
        let own = &src[l.estimates(i)];
        match inbox {
            Inbox::Live => {
                let messages = self.graph.in_neighbours(i).map(|(k, weight)| Message {
                    from: k,
                    weight,
                    estimates: &src[l.estimates(k)],
                    decision: &src[l.announced(k)],
                });
                estimator_kind_rhs_into(self.estimator, self.alpha3, own, messages, out);
            }
            Inbox::Held { offset, decay, .. } => {
                let rows = l.estimates(i).start - l.estimates_offset();
                let rows = rows..rows + own.len();
                held_estimator_into(own, &offset[rows.clone()], &decay[rows], jvp, out);
            }
        }
    }
}

/// x̂(t) = β + w ⊙ e^{−c·τ} into `out` from the settling coordinates `w` (`rest` = β; none
/// for a direction, whose β part is 0), the decay rates c and τ = t − t0. The entries of one
/// receiver share few distinct c (α3 times its in-degree, plus a_ik on each in-neighbour's
/// block), so the last two e^{−c·τ} are kept and an exponential is taken only for a c
/// unlike both.
#[inline]
pub(crate) fn settle_into(
    w: &[f64],
    rest: Option<&[f64]>,
    decay: &[f64],
    tau: f64,
    out: &mut Vec<f64>,
) {
    out.resize(w.len(), 0.0);
    let (mut recent, mut older) = ((f64::NAN, 1.0), (f64::NAN, 1.0));
    for ((o, &w), &c) in out.iter_mut().zip(w).zip(decay) {
        let e = if c == recent.0 {
            recent.1
        } else if c == older.0 {
            std::mem::swap(&mut recent, &mut older);
            recent.1
        } else {
            older = recent;
            recent = (c, (-c * tau).exp());
            recent.1
        };
        *o = w * e;
    }
    if let Some(rest) = rest {
        for (o, r) in out.iter_mut().zip(rest) {
            *o += r;
        }
    }
}

/// A player's disagreement Σ_k a_ik (d_i − x̂_i^k) on held messages into the first m values
/// of `out` (nothing when N = 1), from its consensus row `row` (Σ_k a_ik x̂_i^k, then
/// Σ_k a_ik) and its decision `decision` (for a Jacobian-vector product, `jvp`, the
/// direction: the held part is constant).
#[inline]
pub(crate) fn held_disagreement_into(row: &[f64], decision: &[f64], jvp: bool, out: &mut [f64]) {
    let m = decision.len();
    let Some(out) = out.get_mut(..m) else { return };
    let degree = row[m];
    for ((o, d), about) in out.iter_mut().zip(decision).zip(row) {
        *o = degree * d - if jvp { 0.0 } else { *about };
    }
}

/// The estimator (s.algc) of one player on held messages, in the affine form of
/// [`Inbox::Held`]: b − c ⊙ x̂ into `out` from its estimates `own` (for a Jacobian-vector
/// product, `jvp`, −c ⊙ the direction: b is constant).
#[inline]
fn held_estimator_into(own: &[f64], b: &[f64], c: &[f64], jvp: bool, out: &mut [f64]) {
    if jvp {
        for ((o, x), c) in out.iter_mut().zip(own).zip(c) {
            *o = -c * x;
        }
    } else {
        for (((o, x), c), b) in out.iter_mut().zip(own).zip(c).zip(b) {
            *o = b - c * x;
        }
    }
}

/// `out` in `count` consecutive blocks of `size` values for the threads (`count` empty ones
/// when `size` is 0: a law with no states of its own, a loop without observer).
fn blocks_of(
    out: &mut [f64],
    size: usize,
    count: usize,
) -> impl IndexedParallelIterator<Item = &mut [f64]> {
    if size == 0 {
        rayon::iter::Either::Left((0..count).into_par_iter().map(|_| <&mut [f64]>::default()))
    } else {
        rayon::iter::Either::Right(out.par_chunks_mut(size))
    }
}

/// The estimate entries of one block of players in a threaded evaluation: a quarter of the
/// solver's default threshold ([`crate::solve::PARALLEL_WORK`]), so that an evaluation just
/// above it makes about four blocks.
const BLOCK_ESTIMATES: usize = crate::solve::PARALLEL_WORK / 4;

/// The output slices of a block of consecutive players (or of one): their plants, their
/// law's own states, their estimates and their observers.
struct Outputs<'a> {
    plant: &'a mut [f64],
    ydot: &'a mut [f64],
    estimates: &'a mut [f64],
    observer: &'a mut [f64],
}

impl Outputs<'_> {
    /// The outputs of the `b`-th player of the block, whose parts have the given sizes.
    fn player(&mut self, b: usize, sizes: (usize, usize, usize, usize)) -> Outputs<'_> {
        let (p, y, e, o) = sizes;
        Outputs {
            plant: &mut self.plant[b * p..(b + 1) * p],
            ydot: &mut self.ydot[b * y..(b + 1) * y],
            estimates: &mut self.estimates[b * e..(b + 1) * e],
            observer: &mut self.observer[b * o..(b + 1) * o],
        }
    }
}

impl<G: Game, D: PlayerDynamics> crate::solve::OdeSystem for ClosedLoop<G, D> {
    type Preconditioner = BlockPreconditioner;

    fn len(&self) -> usize {
        self.layout.len()
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        ClosedLoop::rhs_into(self, t, y, out);
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        ClosedLoop::jvp_into(self, t, y, v, out);
    }

    fn preconditioner(&self) -> BlockPreconditioner {
        BlockPreconditioner::new(self)
    }

    /// N²·m, the estimate entries (what an evaluation's cost grows with).
    fn work(&self) -> usize {
        let l = &self.layout;
        l.players() * l.players() * l.dim()
    }

    fn rhs_split_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.eval(t, y, None, Inbox::Live, true, out);
    }

    fn jvp_split_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.eval(t, y, Some(v), Inbox::Live, true, out);
    }
}
