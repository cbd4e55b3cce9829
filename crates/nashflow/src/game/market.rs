//! The electricity-market (Nash–Cournot) game of the paper's Example 2 (`tab.tur`):
//! J_i(x) = a_i + b_i x_i + c_i x_i² − p(σ) x_i with the price p = p0 − p1·Σ_j x_j
//! (the paper's p(σ) = 200 − 0.1·N·σ with σ = Σ_j P_j / N).
//!
//! ∇_{x_i}J_i = b_i + 2 c_i x_i − p0 + p1 Σ_j x_j + p1 x_i, so the Jacobian of F is the constant
//! diag(2c_i + p1) + p1·1 1ᵀ and the equilibrium solves that linear system.
//! For m > 1 each component is an independent market with the same coefficients.

use super::{Game, GameError, View, check_length};

/// The market game; see the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct MarketGame {
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    p0: f64,
    p1: f64,
    dim: usize,
}

impl MarketGame {
    /// A market of `a.len()` players with generation costs a_i + b_i x + c_i x² and price
    /// p0 − p1·Σx, in `dim` independent components. Requires c_i ≥ 0 and p1 ≥ 0 (convexity,
    /// Assumption 3) and equal lengths.
    /// # Errors
    /// [`GameError`] for lists of different lengths or a negative c_i or p1.
    ///
    /// # Examples
    ///
    /// ∇_{x_i}J_i = b_i + (2c_i + p1)·x_i − p0 + p1·Σ_j x_j, here at x = (1, 2):
    ///
    /// ```
    /// use nashflow::game::{MarketCosts, MarketGame, MarketPrice, pseudo_gradient};
    ///
    /// let game = MarketGame::new(
    ///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
    ///     MarketPrice { p0: 10.0, p1: 0.1 },
    ///     1,
    /// )?;
    /// let f = pseudo_gradient(&game, &[1.0, 2.0]);
    /// assert!((f[0] + 6.6).abs() < 1e-12 && (f[1] + 3.5).abs() < 1e-12);
    /// # Ok::<(), nashflow::game::GameError>(())
    /// ```
    pub fn new(cost: MarketCosts, price: MarketPrice, dim: usize) -> Result<Self, GameError> {
        let n = cost.a.len();
        if n == 0 || dim == 0 {
            return Err(GameError::Empty { players: n, dim });
        }
        check_length("cost.b", cost.b.len(), n)?;
        check_length("cost.c", cost.c.len(), n)?;
        for (i, &c) in cost.c.iter().enumerate() {
            if c < 0.0 {
                return Err(GameError::BadValue {
                    key: format!("cost.c[{}]", i + 1),
                    value: c,
                    reason: "must be ≥ 0 for J_i to be convex in x_i".into(),
                });
            }
        }
        if price.p1 < 0.0 {
            return Err(GameError::BadValue {
                key: "price.p1".into(),
                value: price.p1,
                reason: "must be ≥ 0 (the price falls with supply)".into(),
            });
        }
        Ok(MarketGame {
            a: cost.a,
            b: cost.b,
            c: cost.c,
            p0: price.p0,
            p1: price.p1,
            dim,
        })
    }
}

/// Per-player generation-cost coefficients a_i + b_i x + c_i x².
#[derive(Clone, Debug, PartialEq)]
pub struct MarketCosts {
    /// a_i (fixed cost).
    pub a: Vec<f64>,
    /// b_i (linear cost).
    pub b: Vec<f64>,
    /// c_i (quadratic cost).
    pub c: Vec<f64>,
}

/// Price p(s) = p0 − p1·s of total supply s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarketPrice {
    /// p0.
    pub p0: f64,
    /// p1.
    pub p1: f64,
}

impl Game for MarketGame {
    fn players(&self) -> usize {
        self.a.len()
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn kind(&self) -> &'static str {
        "market"
    }

    fn jacobian_is_constant(&self) -> bool {
        true
    }

    fn cost(&self, view: &View<'_>) -> f64 {
        let i = view.player().index();
        (0..self.dim)
            .map(|k| {
                let x = view.own()[k];
                let price = self.p0 - self.p1 * view.sum_component(k);
                self.b[i] * x + self.c[i] * x * x - price * x
            })
            .sum::<f64>()
            + self.a[i]
    }

    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
        let i = view.player().index();
        for (k, o) in out.iter_mut().enumerate() {
            let x = view.own()[k];
            *o = self.b[i] + (2.0 * self.c[i] + self.p1) * x - self.p0
                + self.p1 * view.sum_component(k);
        }
    }

    fn gradient_jvp_into(&self, view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
        let i = view.player().index();
        for (k, o) in out.iter_mut().enumerate() {
            *o = (2.0 * self.c[i] + self.p1) * direction.own()[k]
                + self.p1 * direction.sum_component(k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::testing::check_derivatives;

    #[test]
    fn derivatives_match_finite_differences() {
        let g = MarketGame::new(
            MarketCosts {
                a: vec![7.0, 20.0, 60.0],
                b: vec![36.8, 13.73, 17.14],
                c: vec![0.27, 0.15, 0.23],
            },
            MarketPrice { p0: 200.0, p1: 0.1 },
            2,
        )
        .unwrap();
        check_derivatives(&g, &[10.0, 20.0, -5.0, 3.0, 100.0, 7.0], 1e-6);
    }
}
