//! The reference Nash equilibrium: the zero of the pseudo-gradient, F(x*) = 0 (Lemma `lm.NE`),
//! found centrally by damped Newton. It is used for metrics and checks only; controllers never
//! see it.
//!
//! Each iteration solves J_F(x) δ = −F(x) (J_F from the game's exact directional derivatives,
//! LU with partial pivoting) and backtracks δ ← δ/2 until ‖F‖ decreases (Armijo, c = 1e-4).
//! A zero is accepted only where J_F is nonsingular (rows scaled to 1, no LU pivot below 1e-12),
//! so that it is an isolated equilibrium: a start that happens to be a zero of a degenerate F
//! (a cost that ignores its own player's decision) is refused, not reported.

use super::{Game, pseudo_gradient, pseudo_gradient_jacobian};

/// Options of the Newton solve, with documented defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct NewtonOptions {
    /// Starting profile (N·m values); default: all zeros.
    pub start: Option<Vec<f64>>,
    /// Stop when ‖F(x)‖ ≤ `tolerance` · max(1, ‖F(start)‖); default 1e-12.
    pub tolerance: f64,
    /// Iteration cap; default 100.
    pub max_iterations: usize,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            start: None,
            tolerance: 1e-12,
            max_iterations: 100,
        }
    }
}

/// A solved equilibrium.
#[derive(Clone, Debug, PartialEq)]
pub struct Equilibrium {
    /// x*, N·m values ordered by player.
    pub x: Vec<f64>,
    /// ‖F(x*)‖.
    pub residual: f64,
    /// Newton iterations used.
    pub iterations: usize,
}

/// Why the equilibrium solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EquilibriumError {
    /// No convergence within the iteration cap.
    #[error(
        "the Nash equilibrium solve did not converge: ‖F(x)‖ = {residual:e} after {iterations} Newton iterations (is the pseudo-gradient strongly monotone?)"
    )]
    NotConverged {
        /// Last residual.
        residual: f64,
        /// Iterations done.
        iterations: usize,
    },
    /// The Jacobian of F is singular at an iterate.
    #[error(
        "the Jacobian of the pseudo-gradient is singular at iteration {iteration}: no unique equilibrium"
    )]
    Singular {
        /// The iteration.
        iteration: usize,
    },
    /// F vanishes at x but J_F(x) is singular: the zero is not an isolated equilibrium.
    #[error(
        "the pseudo-gradient vanishes at x = {x:?} but its Jacobian is singular there: the equilibrium is not unique (does each cost depend on its own player's decision, and is the game strongly monotone?)"
    )]
    NotIsolated {
        /// The zero found (first values when long).
        x: Vec<f64>,
    },
    /// F is not finite at an iterate.
    #[error("the pseudo-gradient is not finite at iteration {iteration}")]
    NonFinite {
        /// The iteration.
        iteration: usize,
    },
}

/// Solves F(x*) = 0 by damped Newton.
/// # Errors
/// [`EquilibriumError`] when Newton does not reach the tolerance.
///
/// # Examples
///
/// ```
/// use nashflow::game::{MarketCosts, MarketGame, MarketPrice, NewtonOptions, pseudo_gradient, solve_equilibrium};
///
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 3], b: vec![1.0, 2.0, 3.0], c: vec![1.0, 0.5, 2.0] },
///     MarketPrice { p0: 50.0, p1: 0.2 },
///     1,
/// )?;
/// let eq = solve_equilibrium(&game, &NewtonOptions::default())?;
/// let f = pseudo_gradient(&game, &eq.x);
/// assert!(f.iter().all(|v| v.abs() < 1e-10) && eq.residual < 1e-10);
/// # Ok::<(), nashflow::Error>(())
/// ```
pub fn solve_equilibrium<G: Game + ?Sized>(
    game: &G,
    options: &NewtonOptions,
) -> Result<Equilibrium, EquilibriumError> {
    let nm = game.players() * game.dim();
    let mut x = options.start.clone().unwrap_or_else(|| vec![0.0; nm]);
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let mut f = pseudo_gradient(game, &x);
    let mut r = norm(&f);
    let target = options.tolerance * r.max(1.0);
    for iteration in 0..=options.max_iterations {
        if !r.is_finite() {
            return Err(EquilibriumError::NonFinite { iteration });
        }
        if r <= target {
            if !nonsingular(pseudo_gradient_jacobian(game, &x)) {
                x.truncate(8);
                return Err(EquilibriumError::NotIsolated { x });
            }
            return Ok(Equilibrium {
                x,
                residual: r,
                iterations: iteration,
            });
        }
        if iteration == options.max_iterations {
            break;
        }
        let jac = pseudo_gradient_jacobian(game, &x);
        let rhs = nalgebra::DVector::from_iterator(nm, f.iter().map(|v| -v));
        let delta = jac
            .lu()
            .solve(&rhs)
            .ok_or(EquilibriumError::Singular { iteration })?;
        let mut step = 1.0;
        loop {
            let trial: Vec<f64> = x
                .iter()
                .zip(delta.iter())
                .map(|(a, d)| a + step * d)
                .collect();
            let ft = pseudo_gradient(game, &trial);
            let rt = norm(&ft);
            if rt <= (1.0 - 1e-4 * step) * r || step < 1e-10 {
                x = trial;
                f = ft;
                r = rt;
                break;
            }
            step *= 0.5;
        }
    }
    Err(EquilibriumError::NotConverged {
        residual: r,
        iterations: options.max_iterations,
    })
}

/// Whether `jac` is nonsingular to working precision: with each row scaled to a largest entry
/// of 1 (so that a badly scaled but regular game passes), every LU pivot is above 1e-12.
fn nonsingular(mut jac: nalgebra::DMatrix<f64>) -> bool {
    for mut row in jac.row_iter_mut() {
        let largest = row.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        if !(largest > 0.0 && largest.is_finite()) {
            return false;
        }
        row /= largest;
    }
    jac.lu().u().diagonal().iter().all(|p| p.abs() > 1e-12)
}
