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
//! For the Krylov solvers the closed loop also offers a preconditioner for I − c·J
//! ([`ClosedLoop::precondition_into`]): block-Jacobi over each player's own states and over
//! each player's observer, and a symmetric Gauss–Seidel sweep of the estimator block.

mod initial;
mod layout;
mod observer_block;
mod player_blocks;
mod shifted_inverse;

pub use initial::{EstimatesStart, InitialState, ObserverStart};
pub use layout::{Block, StateLayout};

use crate::control::{Message, Observer, StateLaw, estimator_rhs_into};
use crate::dynamics::PlayerDynamics;
use crate::game::{Game, View};
use crate::graph::{Digraph, Player};
use observer_block::ObserverBlock;
use player_blocks::PlayerBlocks;
use rayon::prelude::*;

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
pub type DynClosedLoop = ClosedLoop<Box<dyn Game>, Box<dyn PlayerDynamics>>;

/// The closed-loop system (csys), generic over the game and the dynamics (static dispatch in
/// the hot loop; `Box<dyn …>` works too).
#[derive(Clone, Debug)]
pub struct ClosedLoop<G, D> {
    layout: StateLayout,
    graph: Digraph,
    game: G,
    dynamics: D,
    law: StateLaw,
    observer: Option<Observer>,
    /// The observer block of the preconditioner (with `observer`).
    observer_block: Option<ObserverBlock>,
    /// The player blocks of the preconditioner.
    player_blocks: PlayerBlocks,
    /// d_in^i = Σ_k a_ik per player.
    in_degree: Vec<f64>,
    parallel_from: usize,
}

impl<G: Game, D: PlayerDynamics> ClosedLoop<G, D> {
    /// Assembles the closed loop, checking that the pieces fit.
    pub fn new(
        graph: Digraph,
        game: G,
        dynamics: D,
        law: StateLaw,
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
        Ok(ClosedLoop {
            layout: StateLayout::new(graph.players(), game.dim(), dynamics.order()),
            graph,
            game,
            dynamics,
            law,
            observer: None,
            observer_block: None,
            player_blocks: PlayerBlocks::default(),
            in_degree,
            parallel_from: PARALLEL_ESTIMATES,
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
        self.observer_block = Some(ObserverBlock::new(&observer, &self.law));
        self.observer = Some(observer);
        Ok(self)
    }

    /// Evaluations split across threads from `estimates` estimate entries (N²·m) on
    /// (default [`PARALLEL_ESTIMATES`]; `usize::MAX` keeps them in one thread).
    pub fn with_parallel_threshold(mut self, estimates: usize) -> Self {
        self.parallel_from = estimates;
        self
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
    pub fn law(&self) -> &StateLaw {
        &self.law
    }

    /// The right-hand side of (csys) at (t, state), written into `out`.
    pub fn rhs_into(&self, t: f64, state: &[f64], out: &mut [f64]) {
        self.eval(t, state, None, out);
    }

    /// The Jacobian of the right-hand side at (t, state) applied to `direction`, into `out`.
    pub fn jvp_into(&self, t: f64, state: &[f64], direction: &[f64], out: &mut [f64]) {
        self.eval(t, state, Some(direction), out);
    }

    /// The equilibrium of (csys) for a Nash equilibrium x* (Theorem `tm.equ1`):
    /// x^(l) = 0, y* = f(x*, 0, …)/α2, x̂* = 1_N ⊗ x*.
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
            for (yk, fk) in s[l.integral(i)].iter_mut().zip(&f) {
                *yk = fk / self.law.gains().alpha2;
            }
            s[l.estimates(i)].copy_from_slice(x_star);
        }
        s
    }

    /// The Jacobian's diagonal where it is cheap and exact, 0 elsewhere: the estimator block
    /// (s.algc) has ∂(dx̂_j^i/dt)/∂x̂_j^i = −α3 (Σ_k a_ik + a_ij), constant. This block
    /// carries the stiff consensus modes, so it is what the Krylov solver's preconditioner
    /// needs.
    pub fn jacobian_diagonal_into(&self, out: &mut [f64]) {
        let l = &self.layout;
        let m = l.dim();
        out.fill(0.0);
        let alpha3 = self.law.gains().alpha3;
        for i in Player::all(l.players()) {
            let est = &mut out[l.estimates(i)];
            let degree = self.in_degree[i.index()];
            est.iter_mut().for_each(|d| *d = -alpha3 * degree);
            for (k, w) in self.graph.in_neighbours(i) {
                est[k.index() * m..(k.index() + 1) * m]
                    .iter_mut()
                    .for_each(|d| *d -= alpha3 * w);
            }
        }
    }

    /// Reads each player's block J_i of the Jacobian at (t, state) for
    /// [`ClosedLoop::precondition_into`] when `refresh` is set or none has been read yet: (n+1)·m
    /// per-player JVPs of unit directions, without the estimator (about (n+1)·m right-hand
    /// sides in all).
    pub fn prepare_preconditioner(&self, t: f64, state: &[f64], refresh: bool) {
        if !refresh && self.player_blocks.is_set() {
            return;
        }
        let l = &self.layout;
        let (n, m) = (l.order(), l.dim());
        let mut direction = vec![0.0; l.len()];
        let (mut plant, mut ydot) = (vec![0.0; n * m], vec![0.0; m]);
        let mut observer = vec![0.0; if self.observer.is_some() { n * m } else { 0 }];
        self.player_blocks
            .refresh(l.players(), (n + 1) * m, |i, q, column| {
                let i = Player::new(i);
                let entry = if q < n * m {
                    l.plant(i).start + q
                } else {
                    l.integral(i).start + q - n * m
                };
                direction[entry] = 1.0;
                self.eval_player(
                    t,
                    state,
                    Some(&direction),
                    i,
                    &mut plant,
                    &mut ydot,
                    &mut observer,
                );
                direction[entry] = 0.0;
                column[..n * m].copy_from_slice(&plant);
                column[n * m..].copy_from_slice(&ydot);
            });
    }

    /// Replaces v by an approximate solution of (I − c·J)·u = v, the Krylov solvers'
    /// preconditioner: a symmetric Gauss–Seidel sweep (forward, then backward, in holder
    /// order) of the estimator block (s.algc), whose part of I − c·J is, for each estimated
    /// player j, (1 + c·α3·(Σ_k a_ik + a_ij))·u_i − c·α3·Σ_k a_ik·u_k, i.e. u ↦
    /// (D − U)⁻¹·D·(D − L)⁻¹ with D, L, U its diagonal, lower and upper parts over holders.
    /// Each player's own states (plant and integral) are solved exactly for their block,
    /// (I − c·J_i)⁻¹ with J_i from the last [`ClosedLoop::prepare_preconditioner`] (left as
    /// they are before the first; module `closed_loop::player_blocks`). With the output-based
    /// law the observer entries are solved exactly for their own block, (I − c·J_o)⁻¹ per
    /// player and component (module `closed_loop::observer_block`). Both block inverses are
    /// exact for the c they were formed for and kept while c stays within a factor 1.5 of it
    /// (module `closed_loop::shifted_inverse`). The couplings between blocks are left to the
    /// Krylov iteration. Costs about two estimator evaluations.
    pub fn precondition_into(&self, c: f64, v: &mut [f64]) {
        let l = &self.layout;
        let (plants, rest) = v.split_at_mut(l.integral_offset());
        let integrals = &mut rest[..l.estimates_offset() - l.integral_offset()];
        self.player_blocks
            .solve_in_place(c, l.order() * l.dim(), plants, integrals);
        if let Some(block) = &self.observer_block {
            let start = self.layout.observer_offset();
            block.solve_in_place(c, self.layout.dim(), &mut v[start..]);
        }
        let players = self.layout.players();
        // forward: w_i = (v_i + c·α3·Σ_{k<i} a_ik·w_k) / D_i
        for i in Player::all(players) {
            self.sweep_holder(c, v, i, |k| k < i, true);
        }
        // backward: u_i = w_i + c·α3·Σ_{k>i} a_ik·u_k / D_i
        for i in (0..players).rev().map(Player::new) {
            self.sweep_holder(c, v, i, |k| k > i, false);
        }
    }

    /// One holder's update of [`ClosedLoop::precondition_into`], in place and allocation
    /// free: v_i ← (v_i·[forward] + c·α3·Σ_{k: take(k)} a_ik·v_k) / D_i + v_i·[!forward], with
    /// D_i = 1 + c·α3·(Σ_k a_ik + a_ij) per estimated player j. The taken neighbours are read
    /// four per pass over v_i, as in [`estimator_rhs_into`].
    #[allow(clippy::needless_range_loop)] // e indexes own and every neighbour's block alike
    fn sweep_holder(
        &self,
        c: f64,
        v: &mut [f64],
        i: Player,
        take: impl Fn(Player) -> bool,
        forward: bool,
    ) {
        let l = &self.layout;
        let m = l.dim();
        let nm = l.players() * m;
        let ca = c * self.law.gains().alpha3;
        let start = l.estimates_offset();
        let (lo, hi) = v.split_at_mut(start + i.index() * nm);
        let (own, above) = hi.split_at_mut(nm);
        let neighbour = |k: Player| -> &[f64] {
            if k < i {
                &lo[start + k.index() * nm..start + (k.index() + 1) * nm]
            } else {
                let off = (k.index() - i.index() - 1) * nm;
                &above[off..off + nm]
            }
        };
        let degree = self.in_degree[i.index()];
        let base = 1.0 / (1.0 + ca * degree);
        // own ← own·scale + Σ g_k·v_k, g_k = c·α3·a_ik / (1 + c·α3·degree)
        let mut taken = self
            .graph
            .in_neighbours(i)
            .filter(|(k, _)| take(*k))
            .map(|(k, w)| (neighbour(k), ca * w * base));
        let mut scale = if forward { base } else { 1.0 };
        loop {
            let mut batch: [(&[f64], f64); SWEEP_BATCH] = [(&[], 0.0); SWEEP_BATCH];
            let mut count = 0;
            for (slot, item) in batch.iter_mut().zip(&mut taken) {
                *slot = item;
                count += 1;
            }
            match count {
                0 => {
                    if scale != 1.0 {
                        own.iter_mut().for_each(|o| *o *= scale);
                    }
                }
                1 => sweep_pass::<1>(own, scale, &batch),
                2 => sweep_pass::<2>(own, scale, &batch),
                3 => sweep_pass::<3>(own, scale, &batch),
                _ => sweep_pass::<SWEEP_BATCH>(own, scale, &batch),
            }
            scale = 1.0;
            if count < SWEEP_BATCH {
                break;
            }
        }
        // the entries of in-neighbours j have the larger diagonal 1 + c·α3·(degree + a_ij):
        // rescale what was divided by the base diagonal above (backward: only what was added)
        for (j, a_ij) in self.graph.in_neighbours(i) {
            let ratio = (1.0 + ca * degree) / (1.0 + ca * (degree + a_ij));
            for e in j.index() * m..(j.index() + 1) * m {
                if forward {
                    own[e] *= ratio;
                } else {
                    let added: f64 = self
                        .graph
                        .in_neighbours(i)
                        .filter(|(k, _)| take(*k))
                        .map(|(k, w)| ca * w * base * neighbour(k)[e])
                        .sum();
                    own[e] += added * (ratio - 1.0);
                }
            }
        }
    }

    /// One evaluation: the right-hand side (`direction = None`) or its JVP. The law and the
    /// estimator are linear, so they read `direction` in place of `state` for the JVP.
    ///
    /// The output is split into blocks of consecutive players (their plant, integral,
    /// estimate and observer slices are each contiguous); from [`PARALLEL_ESTIMATES`]
    /// estimate entries on, the blocks run on rayon's threads, below it in this thread.
    fn eval(&self, t: f64, state: &[f64], direction: Option<&[f64]>, out: &mut [f64]) {
        let l = &self.layout;
        let (n, m, players) = (l.order(), l.dim(), l.players());
        let (plant_out, rest_out) = out.split_at_mut(l.integral_offset());
        let (y_out, rest_out) = rest_out.split_at_mut(l.estimates_offset() - l.integral_offset());
        let (est_out, obs_out) = rest_out.split_at_mut(l.observer_offset() - l.estimates_offset());
        let estimates = players * players * m;
        if estimates < self.parallel_from {
            let outputs = Outputs {
                plant: plant_out,
                ydot: y_out,
                estimates: est_out,
                observer: obs_out,
            };
            self.eval_block(t, state, direction, 0, outputs);
            return;
        }
        let block = (PARALLEL_ESTIMATES / 4 / (players * m))
            .max(1)
            .min(players.div_ceil(2));
        let (bp, by, be) = (block * n * m, block * m, block * players * m);
        let chunks = plant_out
            .par_chunks_mut(bp)
            .zip(y_out.par_chunks_mut(by))
            .zip(est_out.par_chunks_mut(be))
            .enumerate();
        if obs_out.is_empty() {
            chunks.for_each(|(b, ((plant, ydot), estimates))| {
                let outputs = Outputs {
                    plant,
                    ydot,
                    estimates,
                    observer: &mut [],
                };
                self.eval_block(t, state, direction, b * block, outputs);
            });
        } else {
            chunks.zip(obs_out.par_chunks_mut(bp)).for_each(
                |((b, ((plant, ydot), estimates)), observer)| {
                    let outputs = Outputs {
                        plant,
                        ydot,
                        estimates,
                        observer,
                    };
                    self.eval_block(t, state, direction, b * block, outputs);
                },
            );
        }
    }

    /// Steps 1–3 of the right-hand side (or of its JVP) for player i: the derivative chain,
    /// drift and gradient, the law, and with the output-based law the observer, into the
    /// player's `plant_out` (n·m), `ydot` (m) and `observer_out` (n·m, empty without observer).
    #[allow(clippy::too_many_arguments)]
    fn eval_player(
        &self,
        t: f64,
        state: &[f64],
        direction: Option<&[f64]>,
        i: Player,
        plant_out: &mut [f64],
        ydot: &mut [f64],
        observer_out: &mut [f64],
    ) {
        let l = &self.layout;
        let (n, m) = (l.order(), l.dim());
        let src = direction.unwrap_or(state);
        let plant = l.plant(i);
        let base = plant.start;
        let (chain, accel) = plant_out.split_at_mut((n - 1) * m);
        // 1. the derivative chain
        chain.copy_from_slice(&src[base + m..plant.end]);
        // 2. drift and gradient on i's own view
        let view = View::new(i, &state[l.decision(i)], &state[l.estimates(i)]);
        match direction {
            None => {
                self.dynamics.drift_into(i, t, &state[plant.clone()], accel);
                self.game.gradient_into(&view, ydot);
            }
            Some(d) => {
                self.dynamics
                    .drift_jvp_into(i, t, &state[plant.clone()], &d[plant.clone()], accel);
                let dview = View::new(i, &d[l.decision(i)], &d[l.estimates(i)]);
                self.game.gradient_jvp_into(&view, &dview, ydot);
            }
        }
        // 3. the law (s.alga)-(s.algb), on x^(l) or on the observer's z^(l)
        let obs = l.observer(i);
        match &self.observer {
            None => self.law.apply(
                |lvl, c| src[base + lvl * m + c],
                &src[l.integral(i)],
                ydot,
                accel,
            ),
            Some(observer) => {
                self.law.apply(
                    |lvl, c| {
                        observer.estimate(
                            lvl,
                            src[base + lvl * m + c],
                            src[obs.start + lvl * m + c],
                        )
                    },
                    &src[l.integral(i)],
                    ydot,
                    accel,
                );
                observer.rhs_into(&src[obs.clone()], accel, observer_out);
            }
        }
    }

    /// [`ClosedLoop::eval`] for the consecutive players from `first` whose outputs are given.
    fn eval_block(
        &self,
        t: f64,
        state: &[f64],
        direction: Option<&[f64]>,
        first: usize,
        out: Outputs<'_>,
    ) {
        let l = &self.layout;
        let (n, m) = (l.order(), l.dim());
        let src = direction.unwrap_or(state);
        let count = out.ydot.len() / m;
        for (b, i) in (first..first + count).map(Player::new).enumerate() {
            let observer_out = if self.observer.is_some() {
                &mut out.observer[b * n * m..(b + 1) * n * m]
            } else {
                &mut []
            };
            self.eval_player(
                t,
                state,
                direction,
                i,
                &mut out.plant[b * n * m..(b + 1) * n * m],
                &mut out.ydot[b * m..(b + 1) * m],
                observer_out,
            );
            // 4. the estimator (s.algc), from in-neighbours' messages only
            let inbox = self.graph.in_neighbours(i).map(|(k, weight)| Message {
                from: k,
                weight,
                estimates: &src[l.estimates(k)],
                decision: &src[l.decision(k)],
            });
            let nm = l.players() * m;
            estimator_rhs_into(
                self.law.gains().alpha3,
                &src[l.estimates(i)],
                inbox,
                &mut out.estimates[b * nm..(b + 1) * nm],
            );
        }
    }
}

/// From this many estimate entries (N²·m) on, one evaluation is split across threads:
/// about 32 k entries, i.e. N ≳ 180 for m = 1, where an evaluation takes some 100 µs.
pub const PARALLEL_ESTIMATES: usize = 1 << 15;

/// Neighbours per pass of the preconditioner's sweep.
const SWEEP_BATCH: usize = 4;

/// own ← own·scale + Σ_{j<K} g_j·v_j over the first K of `batch` ((v_j, g_j) pairs), one pass.
#[inline(always)]
fn sweep_pass<const K: usize>(own: &mut [f64], scale: f64, batch: &[(&[f64], f64)]) {
    let n = own.len();
    let v: [&[f64]; K] = std::array::from_fn(|j| &batch[j].0[..n]);
    let g: [f64; K] = std::array::from_fn(|j| batch[j].1);
    for (e, o) in own.iter_mut().enumerate() {
        let mut s = *o * scale;
        for j in 0..K {
            s += g[j] * v[j][e];
        }
        *o = s;
    }
}

/// The output slices of a block of consecutive players.
struct Outputs<'a> {
    plant: &'a mut [f64],
    ydot: &'a mut [f64],
    estimates: &'a mut [f64],
    observer: &'a mut [f64],
}

impl<G: Game, D: PlayerDynamics> crate::solve::OdeSystem for ClosedLoop<G, D> {
    fn len(&self) -> usize {
        self.layout.len()
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        ClosedLoop::rhs_into(self, t, y, out);
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        ClosedLoop::jvp_into(self, t, y, v, out);
    }

    fn jacobian_diagonal_into(&self, _t: f64, _y: &[f64], out: &mut [f64]) {
        ClosedLoop::jacobian_diagonal_into(self, out);
    }

    fn has_preconditioner(&self) -> bool {
        true
    }

    fn prepare_preconditioner(&self, t: f64, y: &[f64], refresh: bool) {
        ClosedLoop::prepare_preconditioner(self, t, y, refresh);
    }

    fn precondition(&self, c: f64, v: &mut [f64]) {
        self.precondition_into(c, v);
    }
}
