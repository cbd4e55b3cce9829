//! The observer block of the Krylov preconditioner for (csys1).
//!
//! Each player's scaled observer error ẽ_i (n values per component) obeys the high-gain
//! observer's linear dynamics, fed back through the law (o.al), which reads z_i^(l) =
//! x_i^(l) + (ε/μ)^l·ẽ_i^(l):
//!
//! dẽ_i/dt = J_o·ẽ_i + (terms in x_i, y_i, x̂^i),
//!
//! with the same n×n matrix J_o for every player and component (the gains, β and ε/μ are
//! shared). Its entries grow like ε/μ: with μ small this block is the stiffest of the closed
//! loop, and J_o is close to a Jordan block (β binomial gives one repeated root), which an
//! unpreconditioned GMRES handles badly. The preconditioner therefore solves
//! (I − c·J_o)·u = v exactly, player by player and component by component, with the inverse
//! formed once per c.
//!
//! J_o is read off the law and the observer themselves, column by column (unit errors in,
//! derivatives out), so it follows whatever they compute.

use crate::control::{Observer, StateLaw};
use nalgebra::DMatrix;
use std::sync::Mutex;

/// J_o and the inverse of I − c·J_o for the last c used.
pub(super) struct ObserverBlock {
    jacobian: DMatrix<f64>,
    cache: Mutex<Inverse>,
}

/// (I − c·J_o)⁻¹ for one c (row-major), and a work vector of n values.
struct Inverse {
    c: f64,
    inverse: Vec<f64>,
    work: Vec<f64>,
}

impl ObserverBlock {
    /// J_o of `observer` under `law`.
    pub(super) fn new(observer: &Observer, law: &StateLaw) -> Self {
        let n = observer.order();
        let mut jacobian = DMatrix::zeros(n, n);
        let mut unit = vec![0.0; n];
        let mut column = vec![0.0; n];
        for q in 0..n {
            unit.fill(0.0);
            unit[q] = 1.0;
            // the law's u for z^(l) = 0 + (ε/μ)^l·ẽ^(l), y = 0 and a zero gradient
            let (mut accel, mut ydot) = ([0.0], [0.0]);
            law.apply(
                |l, _| observer.estimate(l, 0.0, unit[l]),
                &[0.0],
                &mut ydot,
                &mut accel,
            );
            observer.rhs_into(&unit, &accel, &mut column);
            jacobian.set_column(q, &nalgebra::DVector::from_column_slice(&column));
        }
        Self::from_jacobian(jacobian)
    }

    /// The block for a given J_o, with an empty cache.
    fn from_jacobian(jacobian: DMatrix<f64>) -> Self {
        let n = jacobian.nrows();
        ObserverBlock {
            jacobian,
            cache: Mutex::new(Inverse {
                c: f64::NAN,
                inverse: Vec::new(),
                work: vec![0.0; n],
            }),
        }
    }

    /// Replaces the observer entries `v` (players × n × m, the layout's order) by the
    /// solution of (I − c·J_o)·u = v; leaves them as they are where I − c·J_o is singular.
    pub(super) fn solve_in_place(&self, c: f64, m: usize, v: &mut [f64]) {
        let n = self.jacobian.nrows();
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        let Inverse {
            c: at,
            inverse,
            work,
        } = &mut *cache;
        if *at != c {
            let b = DMatrix::identity(n, n) - &self.jacobian * c;
            let inv = b.try_inverse().unwrap_or_else(|| DMatrix::identity(n, n));
            // row-major, for the products below
            inverse.clear();
            inverse.extend(inv.transpose().iter());
            *at = c;
        }
        for player in v.chunks_exact_mut(n * m) {
            for comp in 0..m {
                for (l, w) in work.iter_mut().enumerate() {
                    *w = player[l * m + comp];
                }
                for (l, row) in inverse.chunks_exact(n).enumerate() {
                    player[l * m + comp] = row.iter().zip(work.iter()).map(|(a, w)| a * w).sum();
                }
            }
        }
    }
}

impl Clone for ObserverBlock {
    fn clone(&self) -> Self {
        Self::from_jacobian(self.jacobian.clone())
    }
}

impl std::fmt::Debug for ObserverBlock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObserverBlock")
            .field("jacobian", &self.jacobian)
            .finish_non_exhaustive()
    }
}
