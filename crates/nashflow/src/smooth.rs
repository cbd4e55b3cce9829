//! Costs and drifts written once, differentiated automatically.
//!
//! Implement [`SmoothGame`] (the cost J_i of eq. (q)) or [`SmoothDynamics`] (the drift f_i of
//! eq. (sys)) generically over a number type `D: Scalar` and wrap it in [`Smooth`]: the
//! wrapper is a [`Game`] or a [`PlayerDynamics`] whose gradient ∇_{x_i}J_i comes from dual
//! numbers (one pass per component of x_i) and whose Jacobian-vector products come from
//! hyper-dual numbers (∂/∂x_ik in one direction, the JVP's direction in the other), all from
//! `num-dual`: exact to rounding, no finite differences, nothing allocated for m ≤ 8. A
//! hand-written [`Game`] stays possible where speed matters.

use crate::dynamics::PlayerDynamics;
use crate::game::{Game, View};
use crate::graph::Player;
use num_dual::{Dual64, DualNum, HyperDual64};

/// The numbers a cost or a drift is written for: `f64` and the dual numbers of `num-dual`.
pub trait Scalar: DualNum<Primitive = f64> + Copy + From<f64> {}

impl<T: DualNum<Primitive = f64> + Copy + From<f64>> Scalar for T {}

/// The decision profile as player i sees it, in numbers `D`: its own x_i and its estimates
/// x̂_j^i of the others.
pub struct Profile<'a, D> {
    view: &'a View<'a>,
    lift: &'a dyn Fn(Player, usize, f64) -> D,
}

impl<D: Scalar> Profile<'_, D> {
    /// The player i who sees the profile.
    pub fn player(&self) -> Player {
        self.view.player()
    }

    /// N.
    pub fn players(&self) -> usize {
        self.view.players()
    }

    /// m.
    pub fn dim(&self) -> usize {
        self.view.own().len()
    }

    /// Component `c` of player `j`'s decision as i sees it (x_i itself when j = i).
    pub fn x(&self, j: Player, c: usize) -> D {
        (self.lift)(j, c, self.view.decision(j)[c])
    }

    /// Component `c` of i's own decision.
    pub fn own(&self, c: usize) -> D {
        self.x(self.player(), c)
    }
}

/// A game whose costs are written once, for any [`Scalar`].
pub trait SmoothGame: Send + Sync {
    /// N.
    fn players(&self) -> usize;
    /// m.
    fn dim(&self) -> usize;
    /// J_i on the profile as player i = `x.player()` sees it.
    fn cost<D: Scalar>(&self, x: &Profile<'_, D>) -> D;
}

/// A player's plant state x_i, x_i^(1), …, x_i^(n−1) in numbers `D`.
pub struct PlantState<'a, D> {
    state: &'a [f64],
    dim: usize,
    lift: &'a dyn Fn(usize, f64) -> D,
}

impl<D: Scalar> PlantState<'_, D> {
    /// Component `c` of the derivative of order `level` (0: x_i itself).
    pub fn x(&self, level: usize, c: usize) -> D {
        let e = level * self.dim + c;
        (self.lift)(e, self.state[e])
    }
}

/// Dynamics whose drift is written once, for any [`Scalar`].
pub trait SmoothDynamics: Send + Sync {
    /// The order n ≥ 1.
    fn order(&self) -> usize;
    /// f_i(x_i, …, x_i^(n−1), w_i) at time `t` into `out` (m values).
    fn drift<D: Scalar>(&self, player: Player, t: f64, x: &PlantState<'_, D>, out: &mut [D]);
}

/// A [`SmoothGame`] as a [`Game`], or [`SmoothDynamics`] as [`PlayerDynamics`], with
/// derivatives by dual numbers.
///
/// # Examples
///
/// J_i = ½x_i² − x_i·Σ_{j≠i} x_j/4: the gradient is derived, not written.
///
/// ```
/// use nashflow::prelude::*;
///
/// struct Coupled;
/// impl SmoothGame for Coupled {
///     fn players(&self) -> usize { 3 }
///     fn dim(&self) -> usize { 1 }
///     fn cost<D: Scalar>(&self, x: &Profile<'_, D>) -> D {
///         let others = Player::all(3)
///             .filter(|&j| j != x.player())
///             .fold(D::from(0.0), |s, j| s + x.x(j, 0));
///         x.own(0) * x.own(0) * 0.5 - x.own(0) * others * 0.25
///     }
/// }
/// let game = Smooth(Coupled);
/// let profile = [1.0, 2.0, 3.0];
/// let f = nashflow::game::pseudo_gradient(&game, &profile);
/// assert!((f[0] - (1.0 - 5.0 / 4.0)).abs() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Smooth<T>(pub T);

/// Up to this many components, the dual drift buffers live on the stack.
const STACK_DIM: usize = 8;

impl<T: SmoothGame> Game for Smooth<T> {
    fn players(&self) -> usize {
        self.0.players()
    }

    fn dim(&self) -> usize {
        self.0.dim()
    }

    fn cost(&self, view: &View<'_>) -> f64 {
        let lift = |_: Player, _: usize, v: f64| v;
        self.0.cost(&Profile { view, lift: &lift })
    }

    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
        let owner = view.player();
        for (k, o) in out.iter_mut().enumerate() {
            let lift = |j: Player, c: usize, v: f64| {
                Dual64::new(v, if j == owner && c == k { 1.0 } else { 0.0 })
            };
            *o = self.0.cost(&Profile { view, lift: &lift }).eps;
        }
    }

    fn gradient_jvp_into(&self, view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
        let owner = view.player();
        for (k, o) in out.iter_mut().enumerate() {
            let lift = |j: Player, c: usize, v: f64| {
                let seed = if j == owner && c == k { 1.0 } else { 0.0 };
                HyperDual64::new(v, seed, direction.decision(j)[c], 0.0)
            };
            *o = self.0.cost(&Profile { view, lift: &lift }).eps1eps2;
        }
    }
}

impl<T: SmoothDynamics> PlayerDynamics for Smooth<T> {
    fn order(&self) -> usize {
        self.0.order()
    }

    fn drift_into(&self, player: Player, t: f64, state: &[f64], out: &mut [f64]) {
        let lift = |_: usize, v: f64| v;
        let dim = out.len();
        let x = PlantState {
            state,
            dim,
            lift: &lift,
        };
        self.0.drift(player, t, &x, out);
    }

    fn drift_jvp_into(
        &self,
        player: Player,
        t: f64,
        state: &[f64],
        direction: &[f64],
        out: &mut [f64],
    ) {
        let lift = |e: usize, v: f64| Dual64::new(v, direction[e]);
        let dim = out.len();
        let x = PlantState {
            state,
            dim,
            lift: &lift,
        };
        let mut stack = [Dual64::from(0.0); STACK_DIM];
        let mut heap = Vec::new();
        let duals = if dim <= STACK_DIM {
            &mut stack[..dim]
        } else {
            heap.resize(dim, Dual64::from(0.0));
            &mut heap[..]
        };
        self.0.drift(player, t, &x, duals);
        for (o, d) in out.iter_mut().zip(duals.iter()) {
            *o = d.eps;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::testing::check_derivatives;

    /// J_i = ½ q_i x_i·x_i + β x_i,1 tanh(Σ_{j≠i} x_j,2) + sin(x_i,2)·x_i,1 over m = 2.
    struct Tanh;
    impl SmoothGame for Tanh {
        fn players(&self) -> usize {
            3
        }
        fn dim(&self) -> usize {
            2
        }
        fn cost<D: Scalar>(&self, x: &Profile<'_, D>) -> D {
            let q = 1.0 + x.player().index() as f64;
            let others = Player::all(3)
                .filter(|&j| j != x.player())
                .fold(D::from(0.0), |s, j| s + x.x(j, 1));
            (x.own(0) * x.own(0) + x.own(1) * x.own(1)) * (0.5 * q)
                + x.own(0) * others.tanh() * 0.7
                + x.own(1).sin() * x.own(0)
        }
    }

    #[test]
    fn derived_gradients_and_jvps_match_finite_differences() {
        for s in 0..5 {
            let x: Vec<f64> = (0..6)
                .map(|k| ((s * 7 + k * 3) % 11) as f64 / 5.0 - 1.0)
                .collect();
            check_derivatives(&Smooth(Tanh), &x, 1e-6);
        }
    }

    /// x'' = −sin(x) − c·x'·|x'| per component, m = 2.
    struct Pendulum;
    impl SmoothDynamics for Pendulum {
        fn order(&self) -> usize {
            2
        }
        fn drift<D: Scalar>(&self, _: Player, _: f64, x: &PlantState<'_, D>, out: &mut [D]) {
            for (c, o) in out.iter_mut().enumerate() {
                *o = -x.x(0, c).sin() - x.x(1, c) * x.x(1, c).abs() * 0.3;
            }
        }
    }

    #[test]
    fn derived_drift_jvp_matches_central_differences() {
        let p = Smooth(Pendulum);
        let state = [0.4, -1.1, 0.7, -0.2];
        let dir = [0.3, -0.5, 1.0, 0.25];
        let mut jvp = [0.0; 2];
        p.drift_jvp_into(Player::new(0), 0.0, &state, &dir, &mut jvp);
        let h = 1e-6;
        let shifted = |s: f64| -> [f64; 2] {
            let y: Vec<f64> = state.iter().zip(&dir).map(|(a, d)| a + s * d).collect();
            let mut f = [0.0; 2];
            p.drift_into(Player::new(0), 0.0, &y, &mut f);
            f
        };
        let (fp, fm) = (shifted(h), shifted(-h));
        for c in 0..2 {
            let fd = (fp[c] - fm[c]) / (2.0 * h);
            assert!((fd - jvp[c]).abs() < 1e-8, "{c}: {fd} vs {}", jvp[c]);
        }
    }
}
