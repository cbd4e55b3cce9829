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
//! (I − c·J_o)·u = v, player by player and component by component, with the inverse formed
//! again only when c has moved by more than a factor 1.5 (module `shifted_inverse`), exact
//! for the c it was formed for.
//!
//! J_o is read off the law and the observer themselves, column by column (unit errors in,
//! derivatives out), so it follows whatever they compute.

use super::shifted_inverse::{serves, shifted_inverse_into};
use crate::control::{Derivatives, Law, LawInput, Observer};
use nalgebra::DMatrix;

/// J_o and the inverse of I − c·J_o for the last c used.
#[derive(Clone, Debug)]
pub(super) struct ObserverBlock {
    jacobian: DMatrix<f64>,
    cache: Inverse,
}

/// (I − c·J_o)⁻¹ for one c (row-major), a work vector of n values and the inversion's
/// scratch (2·n² values).
#[derive(Clone, Debug)]
struct Inverse {
    c: f64,
    inverse: Vec<f64>,
    work: Vec<f64>,
    scratch: Vec<f64>,
}

impl ObserverBlock {
    /// J_o of `observer` under `law`.
    pub(super) fn new(observer: &Observer, law: &dyn Law) -> Self {
        let n = observer.order();
        let mut jacobian = DMatrix::zeros(n, n);
        let mut unit = vec![0.0; n];
        let mut column = vec![0.0; n];
        let (plant, own) = (vec![0.0; n], vec![0.0; law.own_len(1)]);
        let mut own_rate = own.clone();
        for q in 0..n {
            unit.fill(0.0);
            unit[q] = 1.0;
            // the law's u for z^(l) = 0 + (ε/μ)^l·ẽ^(l), its own states 0 and a zero gradient
            let mut accel = [0.0];
            let input = LawInput {
                derivatives: Derivatives::observed(1, &plant, &unit, observer),
                own: &own,
                gradient: &[0.0],
                disagreement: &[],
            };
            law.control(input, &mut own_rate, &mut accel);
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
            cache: Inverse {
                c: f64::NAN,
                inverse: vec![0.0; n * n],
                work: vec![0.0; n],
                scratch: vec![0.0; 2 * n * n],
            },
        }
    }

    /// Replaces the observer entries `v` (players × n × m, the layout's order) by the
    /// solution of (I − c₀·J_o)·u = v, c₀ the c the inverse was last formed for (within a
    /// factor 1.5 of c); leaves them as they are where I − c₀·J_o is singular.
    pub(super) fn solve_in_place(&mut self, c: f64, m: usize, v: &mut [f64]) {
        let n = self.jacobian.nrows();
        let Inverse {
            c: at,
            inverse,
            work,
            scratch,
        } = &mut self.cache;
        if !serves(*at, c) {
            // row-major, for the products below
            shifted_inverse_into(self.jacobian.as_slice(), c, scratch, inverse);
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
