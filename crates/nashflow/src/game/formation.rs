//! The formation game of the paper's Example 1 (eq. (g.for)):
//! J_i(x) = 1/(2N)‖x_i − 2 d_i‖² + (1/N) x_iᵀ Σ_j x_j.
//!
//! ∇_{x_i}J_i = (1/N)(2 x_i − 2 d_i + Σ_j x_j), so the Jacobian of F is the constant
//! (1/N)(2 I_N + 1 1ᵀ) ⊗ I_m (ω = 2/N, θ = (N+2)/N), and the equilibrium is
//! x_i* = d_i − Σ_j d_j/(N+2): the relative positions x_i* − x_j* = d_i − d_j form the shape.

use super::{Game, GameError, View, check_length};

/// The formation game; see the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct FormationGame {
    /// d_i, N blocks of m values.
    offsets: Vec<f64>,
    players: usize,
    dim: usize,
}

impl FormationGame {
    /// A formation game with desired offsets `offsets[i]` = d_i ∈ R^m.
    /// # Errors
    /// [`GameError`] for no offsets or rows of different lengths.
    ///
    /// # Examples
    ///
    /// The equilibrium x_i* = d_i − Σ_j d_j/(N+2) in closed form:
    ///
    /// ```
    /// use nashflow::game::{FormationGame, NewtonOptions, solve_equilibrium};
    ///
    /// let game = FormationGame::new(&[vec![2.0], vec![0.0]])?;
    /// let eq = solve_equilibrium(&game, &NewtonOptions::default())?;
    /// assert!((eq.x[0] - 1.5).abs() < 1e-12 && (eq.x[1] + 0.5).abs() < 1e-12);
    /// # Ok::<(), nashflow::Error>(())
    /// ```
    pub fn new(offsets: &[Vec<f64>]) -> Result<Self, GameError> {
        let players = offsets.len();
        let dim = offsets.first().map_or(0, Vec::len);
        if players == 0 || dim == 0 {
            return Err(GameError::Empty { players, dim });
        }
        for (i, d) in offsets.iter().enumerate() {
            check_length(&format!("offsets[{}]", i + 1), d.len(), dim)?;
        }
        Ok(FormationGame {
            offsets: offsets.concat(),
            players,
            dim,
        })
    }

    /// d_i.
    pub fn offset(&self, i: usize) -> &[f64] {
        &self.offsets[i * self.dim..(i + 1) * self.dim]
    }
}

impl Game for FormationGame {
    fn players(&self) -> usize {
        self.players
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn kind(&self) -> &'static str {
        "formation"
    }

    fn jacobian_is_constant(&self) -> bool {
        true
    }

    fn cost(&self, view: &View<'_>) -> f64 {
        let n = self.players as f64;
        let d = self.offset(view.player().index());
        (0..self.dim)
            .map(|k| {
                let x = view.own()[k];
                (x - 2.0 * d[k]).powi(2) / (2.0 * n) + x * view.sum_component(k) / n
            })
            .sum()
    }

    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
        let n = self.players as f64;
        let d = self.offset(view.player().index());
        for (k, o) in out.iter_mut().enumerate() {
            *o = (2.0 * view.own()[k] - 2.0 * d[k] + view.sum_component(k)) / n;
        }
    }

    fn gradient_jvp_into(&self, _view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
        let n = self.players as f64;
        for (k, o) in out.iter_mut().enumerate() {
            *o = (2.0 * direction.own()[k] + direction.sum_component(k)) / n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::testing::check_derivatives;
    use crate::game::{NewtonOptions, solve_equilibrium};

    #[test]
    fn derivatives_and_closed_form_equilibrium() {
        let d = vec![
            vec![1.0, 0.0],
            vec![0.0, 2.0],
            vec![-1.0, 0.5],
            vec![3.0, -1.0],
        ];
        let g = FormationGame::new(&d).unwrap();
        check_derivatives(&g, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0], 1e-6);
        let eq = solve_equilibrium(&g, &NewtonOptions::default()).unwrap();
        let n = 4.0;
        for k in 0..2 {
            let s: f64 = d.iter().map(|v| v[k]).sum();
            for (i, di) in d.iter().enumerate() {
                let expected = di[k] - s / (n + 2.0);
                assert!((eq.x[i * 2 + k] - expected).abs() < 1e-12);
            }
        }
    }
}
