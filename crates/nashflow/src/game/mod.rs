//! Noncooperative games, eq. (q): player i minimises J_i(x_i, x_{−i}) over x_i ∈ R^m.
//!
//! The pseudo-gradient, eq. (F(x)), is F(x) = col(∇_{x_1}J_1(x), …, ∇_{x_N}J_N(x)); under
//! Assumptions 3–4 the Nash equilibrium is the unique zero of F (Lemma `lm.NE`).
//!
//! In the closed loop a player never sees the true profile: it evaluates its gradient on its
//! *view*, ∇_{x_i}J_i(x_i, x̂_{−i}), its own true decision plus its estimates of the others
//! (eq. (s.alga)). [`View`] is that pair, and the same type evaluated on the true profile gives
//! F(x).

mod equilibrium;
mod expr;
mod formation;
mod market;
mod quadratic;

pub use equilibrium::{Equilibrium, EquilibriumError, NewtonOptions, solve_equilibrium};
pub use expr::ExprGame;
pub use formation::FormationGame;
pub use market::{MarketCosts, MarketGame, MarketPrice};
pub use quadratic::QuadraticGame;

use crate::graph::Player;
use nalgebra::DMatrix;

/// A player's view of the decision profile: its own decision and its estimates of the others.
///
/// `estimates` has length N·m, ordered by player; its block `player` (the self-estimate x̂_i^i)
/// is ignored: [`View::decision`] returns `own` there. A full-information view
/// ([`View::strided`]) reads the others' true decisions where they lie in a closed-loop state,
/// a fixed stride apart.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    player: Player,
    own: &'a [f64],
    estimates: &'a [f64],
    /// Where player j's block starts in `estimates`: j·stride (m for estimates).
    stride: usize,
    players: usize,
}

impl<'a> View<'a> {
    /// Player `player`'s view: its own decision `own` (m values) and `estimates` (N·m values).
    pub fn new(player: Player, own: &'a [f64], estimates: &'a [f64]) -> Self {
        debug_assert!(estimates.len().is_multiple_of(own.len().max(1)));
        View {
            player,
            own,
            estimates,
            stride: own.len(),
            players: estimates.len() / own.len().max(1),
        }
    }

    /// Player `player`'s view of the true profile `x` (N·m values).
    pub fn of_profile(player: Player, x: &'a [f64], dim: usize) -> Self {
        let i = player.index();
        View::new(player, &x[i * dim..(i + 1) * dim], x)
    }

    /// Player `player`'s view of `players` decisions of m = `own.len()` values that start
    /// `stride` apart in `values` (player j's at j·stride), its own read from `own`: the true
    /// profile as it lies in a closed-loop state, read in place.
    pub fn strided(
        player: Player,
        own: &'a [f64],
        values: &'a [f64],
        stride: usize,
        players: usize,
    ) -> Self {
        debug_assert!(stride >= own.len());
        debug_assert!(players == 0 || values.len() >= (players - 1) * stride + own.len());
        View {
            player,
            own,
            estimates: values,
            stride,
            players,
        }
    }

    /// N.
    pub fn players(&self) -> usize {
        self.players
    }

    /// The owner of the view.
    pub fn player(&self) -> Player {
        self.player
    }

    /// The owner's own decision x_i.
    pub fn own(&self) -> &'a [f64] {
        self.own
    }

    /// The decision of player `j` as seen by the owner: x_i itself when j = i, else x̂_j^i.
    pub fn decision(&self, j: Player) -> &'a [f64] {
        if j == self.player {
            self.own
        } else {
            let start = j.index() * self.stride;
            &self.estimates[start..start + self.own.len()]
        }
    }

    /// Component `k` of Σ_j x_j as seen by the owner.
    pub fn sum_component(&self, k: usize) -> f64 {
        let m = self.own.len();
        let (i, stride) = (self.player.index(), self.stride);
        // Σ over every estimate, then the self-estimate swapped for the own decision: one
        // branch-free (vectorisable) pass instead of a loop that skips j = i
        let all: f64 = if stride == 1 {
            sum4(&self.estimates[..self.players])
        } else {
            let values = self.estimates[k..].iter().step_by(stride);
            values.take(self.players).sum()
        };
        debug_assert!(k < m);
        all - self.estimates[i * stride + k] + self.own[k]
    }
}

/// Σ v with four independent partial sums (the additions of one long chain wait on each
/// other; four chains keep the floating-point unit busy and vectorise).
fn sum4(v: &[f64]) -> f64 {
    let mut lanes = [0.0; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for (l, x) in lanes.iter_mut().zip(c) {
            *l += x;
        }
    }
    let tail: f64 = chunks.remainder().iter().sum();
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) + tail
}

/// A noncooperative game of N players with decisions in R^m.
///
/// Implementations provide the cost, its partial gradient ∇_{x_i}J_i and the directional
/// derivative of that gradient (one row block of the Jacobian of F applied to a direction),
/// which the stiff integrators and the equilibrium solver use. No method may allocate.
pub trait Game: Send + Sync {
    /// N.
    fn players(&self) -> usize;

    /// m, the dimension of each decision.
    fn dim(&self) -> usize;

    /// J_i evaluated on the view of its owner i.
    fn cost(&self, view: &View<'_>) -> f64;

    /// ∇_{x_i}J_i on the view of its owner i, written into `out` (m values).
    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]);

    /// The derivative of ∇_{x_i}J_i at `view` in the direction `direction` (a view of the same
    /// owner: the perturbation of x_i and of the estimates), written into `out` (m values).
    fn gradient_jvp_into(&self, view: &View<'_>, direction: &View<'_>, out: &mut [f64]);

    /// A short name for reports, e.g. `"market"` (default `"custom"`).
    fn kind(&self) -> &'static str {
        "custom"
    }

    /// True when the Jacobian of F is the same everywhere (F affine): then ω and θ computed
    /// at one point are exact. Default: false (the checker samples).
    fn jacobian_is_constant(&self) -> bool {
        false
    }

    /// ∇_{x_i}J_i on `view`, allocating.
    fn gradient(&self, view: &View<'_>) -> Vec<f64> {
        let mut g = vec![0.0; self.dim()];
        self.gradient_into(view, &mut g);
        g
    }
}

/// `Game` for references and smart pointers to games (`&G`, `Box<dyn Game>`, `Arc<dyn Game>`), forwarding every
/// method.
macro_rules! forward_game {
    ($pointer:ty) => {
        impl<G: Game + ?Sized> Game for $pointer {
            fn players(&self) -> usize {
                (**self).players()
            }
            fn dim(&self) -> usize {
                (**self).dim()
            }
            fn cost(&self, view: &View<'_>) -> f64 {
                (**self).cost(view)
            }
            fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
                (**self).gradient_into(view, out)
            }
            fn gradient_jvp_into(&self, view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
                (**self).gradient_jvp_into(view, direction, out)
            }
            fn kind(&self) -> &'static str {
                (**self).kind()
            }
            fn jacobian_is_constant(&self) -> bool {
                (**self).jacobian_is_constant()
            }
        }
    };
}

forward_game!(Box<G>);
forward_game!(std::sync::Arc<G>);
forward_game!(&G);

/// The pseudo-gradient F(x), eq. (F(x)), written into `out` (N·m values).
pub fn pseudo_gradient_into<G: Game + ?Sized>(game: &G, x: &[f64], out: &mut [f64]) {
    let m = game.dim();
    for i in Player::all(game.players()) {
        let view = View::of_profile(i, x, m);
        game.gradient_into(&view, &mut out[i.index() * m..(i.index() + 1) * m]);
    }
}

/// The pseudo-gradient F(x), allocating.
pub fn pseudo_gradient<G: Game + ?Sized>(game: &G, x: &[f64]) -> Vec<f64> {
    let mut f = vec![0.0; x.len()];
    pseudo_gradient_into(game, x, &mut f);
    f
}

/// The Jacobian of F at x (dense, N·m × N·m), assembled column by column from
/// [`Game::gradient_jvp_into`]: exact, no finite differences.
/// # Examples
///
/// The market game's Jacobian is the constant diag(2c_i + p1) + p1·1 1ᵀ:
///
/// ```
/// use nashflow::game::{MarketCosts, MarketGame, MarketPrice, pseudo_gradient_jacobian};
///
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 3.0] },
///     MarketPrice { p0: 10.0, p1: 0.5 },
///     1,
/// )?;
/// let j = pseudo_gradient_jacobian(&game, &[0.3, -0.7]);
/// assert_eq!((j[(0, 0)], j[(0, 1)], j[(1, 1)]), (3.0, 0.5, 7.0));
/// # Ok::<(), nashflow::game::GameError>(())
/// ```
pub fn pseudo_gradient_jacobian<G: Game + ?Sized>(game: &G, x: &[f64]) -> DMatrix<f64> {
    let (n, m) = (game.players(), game.dim());
    let nm = n * m;
    let mut jac = DMatrix::zeros(nm, nm);
    let mut dir = vec![0.0; nm];
    let mut col = vec![0.0; m];
    for c in 0..nm {
        dir[c] = 1.0;
        for i in Player::all(n) {
            let view = View::of_profile(i, x, m);
            let dview = View::of_profile(i, &dir, m);
            game.gradient_jvp_into(&view, &dview, &mut col);
            for k in 0..m {
                jac[(i.index() * m + k, c)] = col[k];
            }
        }
        dir[c] = 0.0;
    }
    jac
}

/// Errors in the parameters of a built-in game.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GameError {
    /// A per-player list of the wrong length.
    #[error("`{key}` has {found} entries, expected {expected}")]
    WrongLength {
        /// The parameter's name.
        key: String,
        /// Entries found.
        found: usize,
        /// Entries expected.
        expected: usize,
    },
    /// A parameter outside its allowed range.
    #[error("`{key}` = {value}: {reason}")]
    BadValue {
        /// The parameter's name.
        key: String,
        /// The value.
        value: f64,
        /// What is wrong.
        reason: String,
    },
    /// Zero players or zero dimension.
    #[error(
        "a game needs at least one player and dimension ≥ 1 (players = {players}, dim = {dim})"
    )]
    Empty {
        /// N.
        players: usize,
        /// m.
        dim: usize,
    },
}

pub(crate) fn check_length(key: &str, found: usize, expected: usize) -> Result<(), GameError> {
    if found != expected {
        return Err(GameError::WrongLength {
            key: key.to_owned(),
            found,
            expected,
        });
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod testing {
    //! Finite-difference checks shared by the game tests (test-only oracles).
    use super::*;

    /// Checks ∇_{x_i}J_i against central differences of J_i and the JVP against central
    /// differences of the gradient, at profile `x`.
    pub fn check_derivatives<G: Game>(game: &G, x: &[f64], tol: f64) {
        let (n, m) = (game.players(), game.dim());
        let h = 1e-5;
        for i in Player::all(n) {
            let g = game.gradient(&View::of_profile(i, x, m));
            for k in 0..m {
                let mut xp = x.to_vec();
                let mut xm = x.to_vec();
                xp[i.index() * m + k] += h;
                xm[i.index() * m + k] -= h;
                let fd = (game.cost(&View::of_profile(i, &xp, m))
                    - game.cost(&View::of_profile(i, &xm, m)))
                    / (2.0 * h);
                assert!(
                    (fd - g[k]).abs() <= tol * (1.0 + g[k].abs()),
                    "grad {fd} vs {}",
                    g[k]
                );
            }
        }
        let jac = pseudo_gradient_jacobian(game, x);
        for c in 0..n * m {
            let mut xp = x.to_vec();
            let mut xm = x.to_vec();
            xp[c] += h;
            xm[c] -= h;
            let fp = pseudo_gradient(game, &xp);
            let fm = pseudo_gradient(game, &xm);
            for r in 0..n * m {
                let fd = (fp[r] - fm[r]) / (2.0 * h);
                assert!(
                    (fd - jac[(r, c)]).abs() <= tol * (1.0 + fd.abs()),
                    "jac ({r},{c})"
                );
            }
        }
    }
}
