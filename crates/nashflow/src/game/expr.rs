//! Games written as formulas (`[game] kind = "expr"`): one cost formula for every player or one
//! per player, compiled once (see [`crate::expr`]). ∇_{x_i}J_i is computed by forward-mode
//! automatic differentiation (`Dual64`, one pass per component of x_i) and its directional
//! derivative by hyper-dual numbers (`HyperDual64`: ∂/∂x_ik along e_k and along the direction),
//! so the Jacobian of F is exact too. Nothing allocates per evaluation.

use super::{Game, View};
use crate::expr::{Env, Frame, MAX_SUMS, Node, ParamValue};
use crate::graph::Player;
use num_dual::{Dual64, HyperDual64};

/// A game whose costs are compiled formulas.
#[derive(Debug, Clone, PartialEq)]
pub struct ExprGame {
    players: usize,
    dim: usize,
    /// The compiled formulas; `owner_formula[i]` indexes the one of player i.
    formulas: Vec<Node>,
    owner_formula: Vec<usize>,
    params: Vec<ParamValue>,
}

impl ExprGame {
    /// A game of `players` players in R^`dim` whose player i minimises
    /// `formulas[owner_formula[i]]`, with parameter table `params`.
    pub fn new(
        players: usize,
        dim: usize,
        formulas: Vec<Node>,
        owner_formula: Vec<usize>,
        params: Vec<ParamValue>,
    ) -> Self {
        assert_eq!(owner_formula.len(), players, "one formula index per player");
        ExprGame {
            players,
            dim,
            formulas,
            owner_formula,
            params,
        }
    }

    fn frame(&self, owner: usize) -> Frame<'_> {
        Frame {
            owner,
            players: self.players,
            params: &self.params,
        }
    }

    fn formula(&self, owner: usize) -> &Node {
        &self.formulas[self.owner_formula[owner]]
    }
}

struct Plain<'a>(&'a View<'a>);

impl Env<f64> for Plain<'_> {
    fn decision(&self, player: usize, k: usize) -> f64 {
        self.0.decision(Player::new(player))[k]
    }
    fn state(&self, _: usize, _: usize) -> f64 {
        f64::NAN
    }
    fn time(&self) -> f64 {
        f64::NAN
    }
}

/// Seeds ∂/∂(x_owner)_k.
struct Seeded<'a> {
    view: &'a View<'a>,
    k: usize,
}

impl Env<Dual64> for Seeded<'_> {
    fn decision(&self, player: usize, k: usize) -> Dual64 {
        let v = self.view.decision(Player::new(player))[k];
        let seed = (player == self.view.player().index() && k == self.k) as u8 as f64;
        Dual64::new(v, seed)
    }
    fn state(&self, _: usize, _: usize) -> Dual64 {
        Dual64::from(f64::NAN)
    }
    fn time(&self) -> Dual64 {
        Dual64::from(f64::NAN)
    }
}

/// Seeds ∂/∂(x_owner)_k in eps1 and the direction in eps2.
struct Hyper<'a> {
    view: &'a View<'a>,
    direction: &'a View<'a>,
    k: usize,
}

impl Env<HyperDual64> for Hyper<'_> {
    fn decision(&self, player: usize, k: usize) -> HyperDual64 {
        let p = Player::new(player);
        let v = self.view.decision(p)[k];
        let seed = (player == self.view.player().index() && k == self.k) as u8 as f64;
        HyperDual64::new(v, seed, self.direction.decision(p)[k], 0.0)
    }
    fn state(&self, _: usize, _: usize) -> HyperDual64 {
        HyperDual64::from(f64::NAN)
    }
    fn time(&self) -> HyperDual64 {
        HyperDual64::from(f64::NAN)
    }
}

impl Game for ExprGame {
    fn players(&self) -> usize {
        self.players
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn kind(&self) -> &'static str {
        "expr"
    }

    fn cost(&self, view: &View<'_>) -> f64 {
        let i = view.player().index();
        self.formula(i)
            .eval(&Plain(view), &self.frame(i), &mut [0; MAX_SUMS])
    }

    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
        let i = view.player().index();
        for (k, o) in out.iter_mut().enumerate() {
            *o = self
                .formula(i)
                .eval(&Seeded { view, k }, &self.frame(i), &mut [0; MAX_SUMS])
                .eps;
        }
    }

    fn gradient_jvp_into(&self, view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
        let i = view.player().index();
        for (k, o) in out.iter_mut().enumerate() {
            *o = self
                .formula(i)
                .eval(
                    &Hyper { view, direction, k },
                    &self.frame(i),
                    &mut [0; MAX_SUMS],
                )
                .eps1eps2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expr::compile::{Context, compile};
    use crate::game::testing::check_derivatives;

    #[test]
    fn gradients_and_jacobians_match_finite_differences_at_random_points() {
        let ctx = Context::Cost { players: 3, dim: 2 };
        let names = vec!["a".to_string(), "c".to_string()];
        let formulas = [
            "x[1]^4/4 + x[2]^2 + c*x[1]*(sum(j, x_j[2]) - x[2]) + a*x[1] + sin(x[1]*x_2[1])",
            "exp(x[1]/3) + x[2]^2*abs(x_1[1]) + tanh(x[2]) + sqrt(1 + x[1]^2) + max(x[1], x_3[2])*x[2]",
            "pow(x[1], 2) + log(2 + cos(x[2])) + x[1]*x[2]*i/N + min(x[1], 0.5)^2 + 2^x[2]",
        ];
        let nodes: Vec<Node> = formulas
            .iter()
            .map(|f| compile(f, &ctx, &names).unwrap())
            .collect();
        let game = ExprGame::new(
            3,
            2,
            nodes,
            vec![0, 1, 2],
            vec![
                ParamValue::PerPlayer(vec![1.0, -2.0, 0.5]),
                ParamValue::Scalar(0.3),
            ],
        );
        // deterministic pseudo-random points, away from the kinks of abs/min/max
        for s in 0..8 {
            let x: Vec<f64> = (0..6)
                .map(|k| (((s * 37 + k * 11) % 23) as f64 / 23.0 - 0.5) * 3.0 + 0.05)
                .collect();
            check_derivatives(&game, &x, 1e-5);
        }
    }
}
