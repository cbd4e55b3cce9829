//! The player blocks of the Krylov preconditioner.
//!
//! Player i's own states, its plant x_i^(0..n−1) and its integral y_i ((n+1)·m values), are
//! coupled to each other by the chain, the drift f_i, the law (s.alga)–(s.algb) and the
//! gradient's dependence on the player's own decision x_i; to the rest of the closed loop only
//! through the estimates x̂^i (and, with the output-based law, the observer). Block-Jacobi
//! over players solves (I − c·J_i)·u = v exactly for each player's (n+1)·m × (n+1)·m block
//! J_i, leaving those couplings to GMRES.
//!
//! J_i is read off the closed loop's own per-player Jacobian-vector product, column by column
//! (a unit direction in one of i's states; the probe skips the estimator, so a refresh costs
//! about (n+1)·m right-hand sides in all). It depends on the state only through the drift and
//! the game, so, as CVODE does with its preconditioner setup, the blocks are refreshed only when
//! the solver asks (every few steps, and after a failed Newton iteration); the inverses of
//! I − c·J_i are formed again at a refresh and when c has moved by more than a factor 1.5
//! (module `shifted_inverse`).

use super::shifted_inverse::{serves, shifted_inverse_into};
use nalgebra::DMatrix;

/// J_i of every player at the last refresh and (I − c·J_i)⁻¹ for the last c.
#[derive(Clone, Debug, Default)]
pub(super) struct PlayerBlocks {
    /// (n+1)·m.
    size: usize,
    /// J_i, one column-major size×size matrix per player; empty until the first refresh.
    jacobians: Vec<DMatrix<f64>>,
    /// c of `inverses` (None: not formed yet).
    c: Option<f64>,
    /// (I − c·J_i)⁻¹, row-major, one block after another.
    inverses: Vec<f64>,
    /// i's states gathered (size values).
    work: Vec<f64>,
    /// Scratch of the inversions (2·size² values).
    scratch: Vec<f64>,
}

impl PlayerBlocks {
    /// Sets every J_i from `column(i, q, out)`, which writes column q of J_i into `out`.
    pub(super) fn refresh(
        &mut self,
        players: usize,
        size: usize,
        mut column: impl FnMut(usize, usize, &mut [f64]),
    ) {
        let b = self;
        // sized at the first refresh; later ones write into the same buffers
        b.jacobians
            .resize_with(players, || DMatrix::zeros(size, size));
        b.work.resize(size, 0.0);
        let PlayerBlocks {
            jacobians, work, ..
        } = b;
        for (i, j) in jacobians.iter_mut().enumerate() {
            for q in 0..size {
                column(i, q, work);
                j.column_mut(q).copy_from_slice(work);
            }
        }
        b.size = size;
        b.c = None;
        b.scratch.resize(2 * size * size, 0.0);
        b.inverses.resize(players * size * size, 0.0);
    }

    /// Whether J_i are set.
    pub(super) fn is_set(&self) -> bool {
        !self.jacobians.is_empty()
    }

    /// Replaces every player's states, its plant entries in `plants` (players × `split`
    /// values) and its integral entries in `integrals` (players × (size − split)), by the
    /// solution of (I − c₀·J_i)·u = v, c₀ the c the inverses were last formed for (within a
    /// factor 1.5 of c); leaves them as they are before the first refresh, and a player's
    /// entries as they are where its I − c₀·J_i is singular.
    pub(super) fn solve_in_place(
        &mut self,
        c: f64,
        split: usize,
        plants: &mut [f64],
        integrals: &mut [f64],
    ) {
        let b = self;
        if b.jacobians.is_empty() {
            return;
        }
        let size = b.size;
        if !b.c.is_some_and(|formed_for| serves(formed_for, c)) {
            // row-major, one size×size block per player, for the matrix-vector products below
            for (j, inv) in b
                .jacobians
                .iter()
                .zip(b.inverses.chunks_exact_mut(size * size))
            {
                shifted_inverse_into(j.as_slice(), c, &mut b.scratch, inv);
            }
            b.c = Some(c);
        }
        let rest = size - split;
        // by index: a law with no states of its own has rest = 0, which chunks cannot take
        for (p, inv) in b.inverses.chunks_exact(size * size).enumerate() {
            let plant = &mut plants[p * split..(p + 1) * split];
            let integral = &mut integrals[p * rest..(p + 1) * rest];
            b.work[..split].copy_from_slice(plant);
            b.work[split..].copy_from_slice(integral);
            let mut rows = inv.chunks_exact(size);
            for (o, row) in plant.iter_mut().chain(integral.iter_mut()).zip(&mut rows) {
                *o = row.iter().zip(&b.work).map(|(a, w)| a * w).sum();
            }
        }
    }
}
