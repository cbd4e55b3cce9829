//! The Krylov solvers' preconditioner of I − c·J for the closed loop (csys), built by the
//! closed loop and owned and refreshed by the integrator (the closed loop stays a pure
//! right-hand side): block-Jacobi over each player's own states (module `player_blocks`) and
//! each player's observer (module `observer_block`), then a symmetric Gauss–Seidel sweep of
//! the estimator block (s.algc).

use super::observer_block::ObserverBlock;
use super::player_blocks::PlayerBlocks;
use super::{ClosedLoop, Outputs};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::solve::Preconditioner;

/// The block preconditioner of a closed loop: the player blocks J_i read at the last
/// refresh, the observer block J_o, and the inverses of their I − c·J for the last c.
#[derive(Clone, Debug)]
pub struct BlockPreconditioner {
    player_blocks: PlayerBlocks,
    observer_block: Option<ObserverBlock>,
}

impl BlockPreconditioner {
    /// The preconditioner of `cl`, with no player blocks read yet.
    pub fn new<G: Game, D: PlayerDynamics>(cl: &ClosedLoop<G, D>) -> Self {
        BlockPreconditioner {
            player_blocks: PlayerBlocks::default(),
            observer_block: cl.observer().map(|o| ObserverBlock::new(o, cl.law())),
        }
    }
}

impl<G: Game, D: PlayerDynamics> Preconditioner<ClosedLoop<G, D>> for BlockPreconditioner {
    /// Reads each player's block J_i of the Jacobian at (t, state) when `refresh` is set or
    /// none has been read yet: one per-player JVP per unit direction in the player's plant
    /// and its law's own states, without the estimator (about (n+1)·m right-hand sides in
    /// all under (s.al)).
    fn prepare(&mut self, cl: &ClosedLoop<G, D>, t: f64, state: &[f64], refresh: bool) {
        if !refresh && self.player_blocks.is_set() {
            return;
        }
        let l = &cl.layout;
        let (n, m) = (l.order(), l.dim());
        let own = n * m;
        let mut direction = vec![0.0; l.len()];
        let mut plant = vec![0.0; own];
        let mut ydot = vec![0.0; l.own()];
        let mut estimates = vec![0.0; l.held()];
        let mut observer = vec![0.0; if cl.observer.is_some() { own } else { 0 }];
        self.player_blocks
            .refresh(l.players(), own + l.own(), |i, q, column| {
                let i = Player::new(i);
                let entry = if q < own {
                    l.plant(i).start + q
                } else {
                    l.integral(i).start + q - own
                };
                direction[entry] = 1.0;
                let out = Outputs {
                    plant: &mut plant,
                    ydot: &mut ydot,
                    estimates: &mut estimates,
                    observer: &mut observer,
                };
                cl.eval_player(t, l.parts(i, state), Some(l.parts(i, &direction)), i, out);
                direction[entry] = 0.0;
                column[..own].copy_from_slice(&plant);
                column[own..].copy_from_slice(&ydot);
            });
    }

    /// Replaces v by an approximate solution of (I − c·J)·u = v, the Krylov solvers'
    /// preconditioner: a symmetric Gauss–Seidel sweep (forward, then backward, in holder
    /// order) of the estimator block (s.algc), whose part of I − c·J is, for each estimated
    /// player j, (1 + c·α3·(Σ_k a_ik + a_ij))·u_i − c·α3·Σ_k a_ik·u_k, i.e. u ↦
    /// (D − U)⁻¹·D·(D − L)⁻¹ with D, L, U its diagonal, lower and upper parts over holders.
    /// Each player's own states (plant and integral) are solved exactly for their block,
    /// (I − c·J_i)⁻¹ with J_i from the last preparation (left as
    /// they are before the first; module `closed_loop::player_blocks`). With the output-based
    /// law the observer entries are solved exactly for their own block, (I − c·J_o)⁻¹ per
    /// player and component (module `closed_loop::observer_block`). Both block inverses are
    /// exact for the c they were formed for and kept while c stays within a factor 1.5 of it
    /// (module `closed_loop::shifted_inverse`). The couplings between blocks are left to the
    /// Krylov iteration. Costs about two estimator evaluations.
    fn apply(&mut self, cl: &ClosedLoop<G, D>, c: f64, v: &mut [f64]) {
        let l = &cl.layout;
        self.apply_own(cl, c, v);
        if l.full_information() {
            return; // no estimates to sweep
        }
        let players = l.players();
        // forward: w_i = (v_i + c·α3·Σ_{k<i} a_ik·w_k) / D_i
        for i in Player::all(players) {
            cl.sweep_holder(c, v, i, |k| k < i, true);
        }
        // backward: u_i = w_i + c·α3·Σ_{k>i} a_ik·u_k / D_i
        for i in (0..players).rev().map(Player::new) {
            cl.sweep_holder(c, v, i, |k| k > i, false);
        }
    }
}

impl BlockPreconditioner {
    /// The exact solves for each player's own states (plant and integral) and observer of
    /// [`Preconditioner::apply`], the estimate entries left as they are (the identity's).
    pub(crate) fn apply_own<G: Game, D: PlayerDynamics>(
        &mut self,
        cl: &ClosedLoop<G, D>,
        c: f64,
        v: &mut [f64],
    ) {
        let l = &cl.layout;
        let (plants, rest) = v.split_at_mut(l.integral_offset());
        let integrals = &mut rest[..l.estimates_offset() - l.integral_offset()];
        self.player_blocks
            .solve_in_place(c, l.order() * l.dim(), plants, integrals);
        if let Some(block) = &mut self.observer_block {
            let start = l.observer_offset();
            block.solve_in_place(c, l.dim(), &mut v[start..]);
        }
    }
}

impl<G: Game, D: PlayerDynamics> ClosedLoop<G, D> {
    /// One holder's update of the Gauss–Seidel sweep, in place and allocation
    /// free: v_i ← (v_i·[forward] + c·α3·Σ_{k: take(k)} a_ik·v_k) / D_i + v_i·[!forward], with
    /// D_i = 1 + c·α3·(Σ_k a_ik + a_ij) per estimated player j. The taken neighbours are read
    /// four per pass over v_i, as in the estimator's own pass.
    #[allow(clippy::needless_range_loop)] // e indexes own and every neighbour's block alike
    pub(super) fn sweep_holder(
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
        let ca = c * self.alpha3;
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
}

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
