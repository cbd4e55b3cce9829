//! Quadratic games over the full profile: J_i(x) = ½ xᵀ Q_i x + q_iᵀ x, x ∈ R^{Nm}, Q_i
//! symmetric. ∇_{x_i}J_i = (Q_i x + q_i) restricted to player i's block, so F(x) = G x + g with
//! G stacking the i-th block rows of each Q_i; the equilibrium solves G x* = −g.

use super::{Game, GameError, View, check_length};

/// A quadratic game; see the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct QuadraticGame {
    /// Q_i, row-major Nm × Nm each.
    q_mat: Vec<Vec<f64>>,
    q_vec: Vec<Vec<f64>>,
    players: usize,
    dim: usize,
}

impl QuadraticGame {
    /// A quadratic game of N = `q_mat.len()` players with decisions in R^`dim`.
    /// `q_mat[i]` is Q_i as Nm rows of Nm values (symmetric to 1e-12 relative), `q_vec[i]` is q_i.
    /// # Errors
    /// [`GameError`] for matrices or vectors of the wrong size, or a Q_i that is not symmetric.
    ///
    /// # Examples
    ///
    /// F(x) = (2x₁ + x₂/2 − 1, x₁/2 + 2x₂ − 1): the equilibrium is x₁ = x₂ = 0.4.
    ///
    /// ```
    /// use nashflow::game::{NewtonOptions, QuadraticGame, solve_equilibrium};
    ///
    /// let q1 = vec![vec![2.0, 0.5], vec![0.5, 0.0]];
    /// let q2 = vec![vec![0.0, 0.5], vec![0.5, 2.0]];
    /// let game = QuadraticGame::new(1, &[q1, q2], &[vec![-1.0, 0.0], vec![0.0, -1.0]])?;
    /// let eq = solve_equilibrium(&game, &NewtonOptions::default())?;
    /// assert!(eq.x.iter().all(|x| (x - 0.4).abs() < 1e-12));
    /// # Ok::<(), nashflow::Error>(())
    /// ```
    pub fn new(dim: usize, q_mat: &[Vec<Vec<f64>>], q_vec: &[Vec<f64>]) -> Result<Self, GameError> {
        let players = q_mat.len();
        if players == 0 || dim == 0 {
            return Err(GameError::Empty { players, dim });
        }
        let nm = players * dim;
        check_length("q", q_vec.len(), players)?;
        let mut flat = Vec::with_capacity(players);
        for (i, qi) in q_mat.iter().enumerate() {
            check_length(&format!("Q[{}]", i + 1), qi.len(), nm)?;
            for (r, row) in qi.iter().enumerate() {
                check_length(&format!("Q[{}][{}]", i + 1, r + 1), row.len(), nm)?;
            }
            for (r, row) in qi.iter().enumerate() {
                for (c, &a) in row.iter().enumerate().take(r) {
                    let b = qi[c][r];
                    if (a - b).abs() > 1e-12 * a.abs().max(b.abs()).max(1.0) {
                        return Err(GameError::BadValue {
                            key: format!("Q[{}][{}][{}]", i + 1, r + 1, c + 1),
                            value: a,
                            reason: format!(
                                "Q_{} must be symmetric, but entry ({},{}) is {b}",
                                i + 1,
                                c + 1,
                                r + 1
                            ),
                        });
                    }
                }
            }
            flat.push(qi.concat());
            check_length(&format!("q[{}]", i + 1), q_vec[i].len(), nm)?;
        }
        Ok(QuadraticGame {
            q_mat: flat,
            q_vec: q_vec.to_vec(),
            players,
            dim,
        })
    }

    /// Row `r` of Q_i applied to the view: Σ_c Q_i[r, c] · x_c.
    fn row_dot(&self, i: usize, r: usize, view: &View<'_>) -> f64 {
        let nm = self.players * self.dim;
        let row = &self.q_mat[i][r * nm..(r + 1) * nm];
        (0..self.players)
            .map(|j| {
                let xj = view.decision(crate::graph::Player::new(j));
                row[j * self.dim..(j + 1) * self.dim]
                    .iter()
                    .zip(xj)
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
            })
            .sum()
    }
}

impl Game for QuadraticGame {
    fn players(&self) -> usize {
        self.players
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn kind(&self) -> &'static str {
        "quadratic"
    }

    fn jacobian_is_constant(&self) -> bool {
        true
    }

    fn cost(&self, view: &View<'_>) -> f64 {
        let i = view.player().index();
        let mut total = 0.0;
        for j in 0..self.players {
            let xj = view.decision(crate::graph::Player::new(j));
            for (k, &x) in xj.iter().enumerate() {
                let r = j * self.dim + k;
                total += x * (0.5 * self.row_dot(i, r, view) + self.q_vec[i][r]);
            }
        }
        total
    }

    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
        let i = view.player().index();
        for (k, o) in out.iter_mut().enumerate() {
            let r = i * self.dim + k;
            *o = self.row_dot(i, r, view) + self.q_vec[i][r];
        }
    }

    fn gradient_jvp_into(&self, _view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
        let i = direction.player().index();
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.row_dot(i, i * self.dim + k, direction);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::testing::check_derivatives;

    #[test]
    fn derivatives_match_finite_differences() {
        // N = 2, m = 2
        let q1 = vec![
            vec![2.0, 0.5, 0.3, 0.0],
            vec![0.5, 3.0, 0.0, 0.1],
            vec![0.3, 0.0, 1.0, 0.0],
            vec![0.0, 0.1, 0.0, 1.0],
        ];
        let q2 = vec![
            vec![1.0, 0.0, 0.2, 0.4],
            vec![0.0, 1.0, 0.0, 0.0],
            vec![0.2, 0.0, 4.0, 1.0],
            vec![0.4, 0.0, 1.0, 2.0],
        ];
        let g = QuadraticGame::new(
            2,
            &[q1, q2],
            &[vec![1.0, -1.0, 0.0, 2.0], vec![0.5, 0.0, -3.0, 1.0]],
        )
        .unwrap();
        check_derivatives(&g, &[0.3, -1.2, 2.0, 0.7], 1e-6);
    }

    #[test]
    fn asymmetric_q_is_rejected() {
        let q = vec![vec![1.0, 2.0], vec![0.0, 1.0]];
        let err =
            QuadraticGame::new(1, &[q.clone(), q], &[vec![0.0; 2], vec![0.0; 2]]).unwrap_err();
        assert!(err.to_string().contains("symmetric"), "{err}");
    }
}
