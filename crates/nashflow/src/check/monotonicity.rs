//! Assumptions 3–4 (`ass.fun`, `ass.func`) from the Jacobian of the pseudo-gradient F:
//! convexity of J_i in x_i (the own-blocks of the symmetric part), ω = min λ of the symmetric
//! part (strong monotonicity read as (x−y)ᵀ(F(x)−F(y)) ≥ ω‖x−y‖²) and θ = max spectral norm.
//! Exact at one point when the Jacobian is constant, else over a Halton sample of a box
//! around x* (an estimate).

use super::CheckOptions;
use super::halton::Halton;
use super::verdict::{Basis, CheckId, Evidence, Item, Verdict, Witness};
use crate::game::{Game, pseudo_gradient, pseudo_gradient_jacobian};

/// ω, θ and convexity of a game (Assumptions 3–4).
#[derive(Clone, Debug, PartialEq)]
pub struct Monotonicity {
    /// ω = min λ of the symmetric part of the Jacobian of F.
    pub omega: f64,
    /// θ = max spectral norm of the Jacobian of F.
    pub theta: f64,
    /// min over players of λ_min(∂²J_i/∂x_i²).
    pub convexity: f64,
    /// Exact or sampled.
    pub sampling: Basis,
    /// A pair of points where monotonicity fails, if found.
    pub witness: Option<Witness>,
}

impl Monotonicity {
    /// True when sampled (the Jacobian of F is not constant).
    pub fn estimated(&self) -> bool {
        self.sampling != Basis::Exact
    }

    /// The verdicts of Assumption 3 and of both halves of Assumption 4.
    pub fn items(&self) -> [Item; 3] {
        let gradient = |value, witness| Evidence::Gradient {
            value,
            sampling: self.sampling,
            witness,
        };
        let estimated = self.estimated();
        [
            Item::new(
                CheckId::Convexity,
                Verdict::non_negative(self.convexity),
                gradient(self.convexity, None),
            ),
            Item::new(
                CheckId::StrongMonotonicity,
                Verdict::positive(self.omega),
                gradient(self.omega, self.witness.clone()),
            ),
            Item::new(
                CheckId::GradientLipschitz,
                if self.theta.is_finite() {
                    Verdict::Holds { margin: None }
                } else {
                    Verdict::unknown(format!(
                        "θ = max ‖∇F‖₂ = {:.6e}{}",
                        self.theta,
                        self.sampling.suffix()
                    ))
                },
                gradient(self.theta, None),
            ),
        ]
        .map(|item| item.estimated(estimated))
    }
}

/// ω, θ and convexity from the Jacobian of F: at one point when it is constant, else over a
/// deterministic (Halton) sample of the box around x* (`x_star`, or 0 when unknown).
/// # Examples
///
/// For the formation game ω = 2/N and θ = (N+2)/N exactly:
///
/// ```
/// use nashflow::check::{CheckOptions, monotonicity};
/// use nashflow::game::FormationGame;
///
/// let game = FormationGame::new(&[vec![1.0], vec![0.0], vec![-1.0], vec![2.0]])?;
/// let m = monotonicity(&game, None, &CheckOptions::default());
/// assert!((m.omega - 0.5).abs() < 1e-12 && (m.theta - 1.5).abs() < 1e-12 && !m.estimated());
/// # Ok::<(), nashflow::game::GameError>(())
/// ```
pub fn monotonicity<G: Game + ?Sized>(
    game: &G,
    x_star: Option<&[f64]>,
    options: &CheckOptions,
) -> Monotonicity {
    let (n, m) = (game.players(), game.dim());
    let nm = n * m;
    let centre: Vec<f64> = x_star.map_or_else(|| vec![0.0; nm], <[f64]>::to_vec);
    let points: Vec<Vec<f64>> = if game.jacobian_is_constant() {
        vec![centre.clone()]
    } else {
        let r = options
            .box_radius
            .unwrap_or_else(|| (0.5 * centre.iter().fold(0.0f64, |a, v| a.max(v.abs()))).max(1.0));
        let halton = Halton::new(nm);
        std::iter::once(centre.clone())
            .chain((1..=options.samples).map(|s| {
                halton
                    .point(s)
                    .zip(&centre)
                    .map(|(u, c)| c + r * (2.0 * u - 1.0))
                    .collect()
            }))
            .collect()
    };
    let sampling = if points.len() > 1 {
        Basis::Box {
            points: points.len(),
        }
    } else {
        Basis::Exact
    };
    let (mut omega, mut theta, mut convexity) = (f64::INFINITY, 0.0f64, f64::INFINITY);
    let mut worst: Option<(Vec<f64>, nalgebra::DVector<f64>)> = None;
    for x in &points {
        let j = pseudo_gradient_jacobian(game, x);
        let sym = (&j + j.transpose()) * 0.5;
        let eig = sym.clone().symmetric_eigen();
        let (imin, lmin) =
            eig.eigenvalues
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |(bi, bv), (i, v)| if *v < bv { (i, *v) } else { (bi, bv) },
                );
        if lmin < omega {
            omega = lmin;
            worst = Some((x.clone(), eig.eigenvectors.column(imin).into_owned()));
        }
        theta = theta.max(j.clone().singular_values().max());
        for i in 0..n {
            let block = sym.view((i * m, i * m), (m, m)).into_owned();
            convexity = convexity.min(block.symmetric_eigenvalues().min());
        }
    }
    let witness = match worst {
        Some((x, v)) if omega < 0.0 => witness(game, x, &v),
        _ => None,
    };
    Monotonicity {
        omega,
        theta,
        convexity,
        sampling,
        witness,
    }
}

/// A step from `x` along the eigenvector `v` of the most negative eigenvalue, kept when it
/// shows (x − y)ᵀ(F(x) − F(y)) < 0.
fn witness<G: Game + ?Sized>(game: &G, x: Vec<f64>, v: &nalgebra::DVector<f64>) -> Option<Witness> {
    let h = 1e-2 * (1.0 + x.iter().fold(0.0f64, |a, b| a.max(b.abs())));
    let y: Vec<f64> = x.iter().zip(v.iter()).map(|(a, d)| a + h * d).collect();
    let (fx, fy) = (pseudo_gradient(game, &x), pseudo_gradient(game, &y));
    let ip: f64 = (0..x.len()).map(|d| (x[d] - y[d]) * (fx[d] - fy[d])).sum();
    (ip < 0.0).then_some(Witness {
        x,
        y,
        inner_product: ip,
    })
}
