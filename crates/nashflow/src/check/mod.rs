//! `nashflow check`: the paper's assumptions, its gain certificates, and the true local picture,
//! each as a verdict (holds / fails with a margin / unknown with a reason) with its numbers.
//!
//! - Assumption 1 (`ass.G`): strong connectivity; the in/out-degree balance is reported too.
//! - Lemma `lem.M`: H = L ⊗ I_N + M has its spectrum in the open right half-plane and
//!   Q H + Hᵀ Q = I has a solution Q > 0. In the estimator's about-major order H decouples into
//!   N blocks H_j = L + diag(a_1j, …, a_Nj), one per estimated player j, so Q is block-diagonal
//!   there and only N×N problems are solved. (The printed "L + M positive definite" is false as
//!   a quadratic form on unbalanced digraphs; we test the spectrum.)
//! - Assumption 2 (`ass.non`): the drift's Lipschitz-like constants from the dynamics.
//! - Assumptions 3–4: convexity of J_i in x_i (the diagonal blocks of the Jacobian of F),
//!   ω = min λ of the symmetric part of the Jacobian of F (strong monotonicity read as
//!   (x−y)ᵀ(F(x)−F(y)) ≥ ω‖x−y‖²), θ = max spectral norm; exact when the Jacobian is constant,
//!   else sampled over a box around x* and marked "estimated".
//! - Lemma `lem.cp`: P (PA + AᵀP = −I) and, for the output law, R (RB + BᵀR = −I).
//! - Theorems `lem.con1` / `Th.con2`: ρ1..ρ4, ρ̂1..ρ̂5 and the guideline (see [`certificate`]).
//! - The local picture: the spectral abscissa of the closed-loop Jacobian at its equilibrium
//!   (x*, x^(l) = 0, y* = f*/α2, x̂ = 1 ⊗ x*, z* = x*), whose negation is the predicted local
//!   exponential rate.

pub mod certificate;
pub mod local;
pub mod lyapunov;

use crate::closed_loop::ClosedLoop;
use crate::dynamics::PlayerDynamics;
use crate::game::{
    Game, NewtonOptions, pseudo_gradient, pseudo_gradient_jacobian, solve_equilibrium,
};
use crate::graph::GraphError;
use certificate::{CertificateInputs, observer_matrix};
use nalgebra::DMatrix;
use serde::Serialize;

/// A verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// The condition holds (`margin` ≥ 0 says by how much where it has a size).
    Holds,
    /// The condition fails (`margin` < 0 says by how much).
    Fails,
    /// Cannot be decided; `reason` says why.
    Unknown,
}

/// One checked item.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Item {
    /// What is checked, with the paper's label.
    pub item: String,
    /// The verdict.
    pub verdict: Verdict,
    /// The signed margin where the condition is an inequality (> 0 holds).
    pub margin: Option<f64>,
    /// The numbers behind it, or why it is unknown.
    pub reason: String,
    /// True when the numbers come from sampling rather than exact computation.
    pub estimated: bool,
}

/// A pair of points showing that F is not monotone: (x − y)ᵀ(F(x) − F(y)) < 0.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Witness {
    /// x.
    pub x: Vec<f64>,
    /// y.
    pub y: Vec<f64>,
    /// (x − y)ᵀ(F(x) − F(y)).
    pub inner_product: f64,
}

/// Options of the checker.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckOptions {
    /// Bound on |x^(l)| components within which non-global Lipschitz constants are computed.
    pub region: f64,
    /// Half-width of the box around x* sampled for ω and θ when the Jacobian of F is not
    /// constant; default max(1, ‖x*‖∞/2).
    pub box_radius: Option<f64>,
    /// Number of sample points in that box (default 64).
    pub samples: usize,
    /// Largest closed loop whose Jacobian is assembled densely for the local picture.
    pub max_dense_states: usize,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            region: 10.0,
            box_radius: None,
            samples: 64,
            max_dense_states: 3000,
        }
    }
}

/// The checker's report; `verdicts` lists every item.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// Assumption 1.
    pub strongly_connected: bool,
    /// d_in = d_out for every player.
    pub balanced: bool,
    /// (d_in, d_out) per player.
    pub degrees: Vec<[f64; 2]>,
    /// min Re λ(L ⊗ I_N + M).
    pub lemma_m_min_real_eig: f64,
    /// min λ(Q), when Q exists.
    pub q_min_eig: Option<f64>,
    /// λ_max(Q)/λ_min(Q).
    pub q_condition: Option<f64>,
    /// max |Q H + Hᵀ Q − I| over the blocks.
    pub q_residual: Option<f64>,
    /// l_x of Assumption 2.
    pub l_x: Option<f64>,
    /// l_{x^(l)} of Assumption 2.
    pub l_derivatives: Option<Vec<f64>>,
    /// The region the Lipschitz constants hold in (null: global).
    pub lipschitz_region: Option<f64>,
    /// The reference NE x*.
    pub equilibrium: Option<Vec<f64>>,
    /// ω.
    pub omega: Option<f64>,
    /// θ.
    pub theta: Option<f64>,
    /// Whether ω, θ and convexity come from sampling.
    pub monotonicity_estimated: bool,
    /// Witness of non-monotonicity, if found.
    pub monotonicity_witness: Option<Witness>,
    /// min over players of λ_min(∇²_{x_i x_i} J_i).
    pub convexity_min_eig: Option<f64>,
    /// max |PA + AᵀP + I|.
    pub p_residual: Option<f64>,
    /// p̄.
    pub p_bar: Option<f64>,
    /// max |RB + BᵀR + I| (output law).
    pub r_residual: Option<f64>,
    /// μ̄ (output law).
    pub mu_bar: Option<f64>,
    /// ρ1..ρ4.
    pub rho: Option<[f64; 4]>,
    /// ρ̂1..ρ̂5 (output law only).
    pub rho_hat: Option<[f64; 5]>,
    /// ε^{n−1} < α2 < α1 < εⁿ.
    pub guideline: Option<bool>,
    /// max Re λ of the closed-loop Jacobian at its equilibrium.
    pub spectral_abscissa: Option<f64>,
    /// −spectral_abscissa: the predicted local exponential rate (1/s).
    pub predicted_rate: Option<f64>,
    /// Filled by callers that simulate (`check --run`).
    pub measured_rate: Option<f64>,
    /// Every item.
    pub verdicts: Vec<Item>,
}

impl Report {
    /// The first item whose name starts with `prefix`.
    pub fn item(&self, prefix: &str) -> Option<&Item> {
        self.verdicts.iter().find(|i| i.item.starts_with(prefix))
    }
}

fn item(
    name: &str,
    verdict: Verdict,
    margin: Option<f64>,
    reason: String,
    estimated: bool,
) -> Item {
    Item {
        item: name.to_owned(),
        verdict,
        margin,
        reason,
        estimated,
    }
}

fn sign_verdict(margin: f64) -> Verdict {
    if margin > 0.0 {
        Verdict::Holds
    } else {
        Verdict::Fails
    }
}

/// Checks a closed loop. `connectivity` is the strong-connectivity error of its graph, if any
/// (see [`crate::scenario::Scenario::build_unconnected`]).
pub fn check<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    connectivity: Option<&GraphError>,
    options: &CheckOptions,
) -> Report {
    let graph = cl.graph();
    let layout = *cl.layout();
    let (n_players, order) = (layout.players(), layout.order());
    let mut verdicts = Vec::new();

    // Assumption 1
    let strongly_connected = connectivity.is_none();
    verdicts.push(item(
        "Assumption 1 (ass.G): strongly connected",
        if strongly_connected {
            Verdict::Holds
        } else {
            Verdict::Fails
        },
        None,
        connectivity.map_or(
            "every player reaches every other".into(),
            ToString::to_string,
        ),
        false,
    ));
    let balance = graph.balance();
    let balanced = balance.iter().all(|b| b.is_balanced());

    // Lemma lem.M, block by block
    let lap = graph.laplacian();
    let adj = graph.adjacency();
    let mut min_re = f64::INFINITY;
    let mut q_stats: Option<(f64, f64, f64)> = Some((f64::INFINITY, 0.0, 0.0));
    for j in 0..n_players {
        let mut h = lap.clone();
        for i in 0..n_players {
            h[(i, i)] += adj[(i, j)];
        }
        match local::eigenvalues(&h) {
            Some(ev) => ev.iter().for_each(|l| min_re = min_re.min(l.re)),
            None => min_re = f64::NAN,
        }
        let eye = DMatrix::identity(n_players, n_players);
        q_stats = match (q_stats, lyapunov::solve(&h, &eye)) {
            (Some((lo, hi, res)), Ok(q)) => {
                let ev = q.symmetric_eigenvalues();
                Some((
                    lo.min(ev.min()),
                    hi.max(ev.max()),
                    res.max(lyapunov::residual(&h, &q, &eye)),
                ))
            }
            _ => None,
        };
    }
    verdicts.push(item(
        "Lemma lem.M (i): spectrum of L⊗I_N + M in the open right half-plane",
        sign_verdict(min_re),
        Some(min_re),
        format!("min Re λ = {min_re:.6e}"),
        false,
    ));
    let (q_min_eig, q_condition, q_residual) = match q_stats {
        Some((lo, hi, res)) => (Some(lo), Some(hi / lo), Some(res)),
        None => (None, None, None),
    };
    verdicts.push(match q_min_eig {
        Some(lo) => item(
            "Lemma lem.M (ii): Q > 0 with Q(L⊗I_N + M) + (…)ᵀQ = I",
            sign_verdict(lo),
            Some(lo),
            format!(
                "λ_min(Q) = {lo:.6e}, cond(Q) = {:.4e}, residual {:.1e}",
                q_condition.unwrap_or(f64::NAN),
                q_residual.unwrap_or(f64::NAN)
            ),
            false,
        ),
        None => item(
            "Lemma lem.M (ii): Q > 0 with Q(L⊗I_N + M) + (…)ᵀQ = I",
            Verdict::Fails,
            None,
            "the Lyapunov equation is singular".into(),
            false,
        ),
    });

    // Assumption 2
    let lip = cl.dynamics().lipschitz(options.region);
    verdicts.push(match &lip {
        Some(l) => item(
            "Assumption 2 (ass.non): Lipschitz-like drift",
            Verdict::Holds,
            None,
            match l.region {
                None => format!("global: l_x = {}, l_x^(l) = {:?}", l.l_x, l.l_derivatives),
                Some(r) => format!(
                    "within |x^(l)| ≤ {r} per component: l_x = {}, l_x^(l) = {:?}",
                    l.l_x, l.l_derivatives
                ),
            },
            l.region.is_some(),
        ),
        None => item(
            "Assumption 2 (ass.non): Lipschitz-like drift",
            Verdict::Unknown,
            None,
            format!(
                "the {} dynamics give no Lipschitz constants",
                cl.dynamics().kind()
            ),
            false,
        ),
    });

    // Assumptions 3-4
    let game = cl.game();
    let eq = solve_equilibrium(game, &NewtonOptions::default());
    let x_star = eq.as_ref().ok().map(|e| e.x.clone());
    let mono = monotonicity(game, x_star.as_deref(), options);
    let (omega, theta, conv) = (mono.omega, mono.theta, mono.convexity);
    verdicts.push(item(
        "Assumption 3 (ass.fun): J_i convex in x_i",
        if conv >= 0.0 {
            Verdict::Holds
        } else {
            Verdict::Fails
        },
        Some(conv),
        format!(
            "min over players of λ_min(∂²J_i/∂x_i²) = {conv:.6e}{}",
            mono.where_
        ),
        mono.estimated,
    ));
    verdicts.push(item(
        "Assumption 4 (ass.func): F ω-strongly monotone",
        sign_verdict(omega),
        Some(omega),
        match &mono.witness {
            Some(w) => format!(
                "ω = {omega:.6e}{}; witness: x = {:?}, y = {:?} give (x−y)ᵀ(F(x)−F(y)) = {:.6e} < 0",
                mono.where_, w.x, w.y, w.inner_product
            ),
            None => format!("ω = λ_min(sym ∇F) = {omega:.6e}{}", mono.where_),
        },
        mono.estimated,
    ));
    verdicts.push(item(
        "Assumption 4 (ass.func): F θ-Lipschitz",
        if theta.is_finite() {
            Verdict::Holds
        } else {
            Verdict::Unknown
        },
        None,
        format!("θ = max ‖∇F‖₂ = {theta:.6e}{}", mono.where_),
        mono.estimated,
    ));
    if let Err(e) = &eq {
        verdicts.push(item(
            "reference equilibrium",
            Verdict::Unknown,
            None,
            e.to_string(),
            false,
        ));
    }

    // Lemma lem.cp and the certificates
    let law = cl.law();
    let gains = *law.gains();
    let k = law.polynomial().coefficients().to_vec();
    let mut p_residual = None;
    let mut p_bar = None;
    let mut rho = None;
    let mut rho_hat = None;
    let mut guideline = None;
    let mut r_residual = None;
    let mut mu_bar = None;
    if order < 2 {
        verdicts.push(item(
            "Theorem lem.con1: ρ1..ρ4 > 0",
            Verdict::Unknown,
            None,
            "n = 1: the proofs need n ≥ 2; no certificate applies".into(),
            false,
        ));
    } else {
        let (p_solution, p_item) = lyapunov_verdict(
            "Lemma lem.cp: P > 0 with PA + AᵀP = −I",
            "P",
            &law.polynomial().companion(),
        );
        verdicts.push(p_item);
        if let Some((p, res)) = p_solution {
            p_residual = Some(res);
            let (l_x, l_derivatives) = match &lip {
                Some(l) => (l.l_x, l.l_derivatives.clone()),
                None => (f64::NAN, vec![f64::NAN; order - 1]),
            };
            let inputs = CertificateInputs {
                order,
                players: n_players,
                k: k.clone(),
                alpha1: gains.alpha1,
                alpha2: gains.alpha2,
                alpha3: gains.alpha3,
                eps: gains.eps,
                omega,
                theta,
                l_x,
                l_derivatives,
                p,
            };
            p_bar = Some(inputs.p_bar());
            let g = inputs.guideline();
            guideline = Some(g);
            let r4 = inputs.rho();
            rho = Some(r4);
            verdicts.push(certificate_item(
                "Theorem lem.con1: ρ1..ρ4 > 0",
                "ρ",
                &r4,
                mono.estimated,
            ));
            verdicts.push(item(
                "guideline ε^{n−1} < α2 < α1 < ε^n",
                if g { Verdict::Holds } else { Verdict::Fails },
                None,
                format!(
                    "ε^{{n−1}} = {}, α2 = {}, α1 = {}, ε^n = {}",
                    gains.eps.powi(order as i32 - 1),
                    gains.alpha2,
                    gains.alpha1,
                    gains.eps.powi(order as i32)
                ),
                false,
            ));
            if let Some(obs) = cl.observer() {
                let beta: Vec<f64> = obs
                    .polynomial()
                    .coefficients()
                    .iter()
                    .rev()
                    .copied()
                    .collect();
                let (r_solution, r_item) = lyapunov_verdict(
                    "Lemma lem.cp: R > 0 with RB + BᵀR = −I (observer)",
                    "R",
                    &observer_matrix(&beta),
                );
                verdicts.push(r_item);
                if let Some((r, res)) = r_solution {
                    r_residual = Some(res);
                    mu_bar = Some(inputs.mu_bar(obs.mu()));
                    let r5 = inputs.rho_hat(obs.mu(), &r);
                    rho_hat = Some(r5);
                    verdicts.push(certificate_item(
                        "Theorem Th.con2: ρ̂1..ρ̂5 > 0",
                        "ρ̂",
                        &r5,
                        mono.estimated,
                    ));
                }
            }
        }
    }

    // the local picture
    let (spectral_abscissa, local_item) = match &x_star {
        None => (
            None,
            item(
                "local exponential stability at the equilibrium",
                Verdict::Unknown,
                None,
                "no reference equilibrium".into(),
                false,
            ),
        ),
        Some(_) if layout.len() > options.max_dense_states => (
            None,
            item(
                "local exponential stability at the equilibrium",
                Verdict::Unknown,
                None,
                format!(
                    "{} states: above the dense limit of {}",
                    layout.len(),
                    options.max_dense_states
                ),
                false,
            ),
        ),
        Some(x) => {
            let jac = local::jacobian(cl, &cl.equilibrium_state(x));
            match local::spectral_abscissa(&jac) {
                Some(sa) => (
                    Some(sa),
                    item(
                        "local exponential stability at the equilibrium",
                        sign_verdict(-sa),
                        Some(-sa),
                        format!(
                            "spectral abscissa {sa:.6e}: predicted local rate {:.6e}/s",
                            -sa
                        ),
                        false,
                    ),
                ),
                None => (
                    None,
                    item(
                        "local exponential stability at the equilibrium",
                        Verdict::Unknown,
                        None,
                        "the eigenvalue iteration did not converge".into(),
                        false,
                    ),
                ),
            }
        }
    };
    verdicts.push(local_item);
    Report {
        strongly_connected,
        balanced,
        degrees: balance
            .iter()
            .map(|b| [b.in_degree, b.out_degree])
            .collect(),
        lemma_m_min_real_eig: min_re,
        q_min_eig,
        q_condition,
        q_residual,
        l_x: lip.as_ref().map(|l| l.l_x),
        l_derivatives: lip.as_ref().map(|l| l.l_derivatives.clone()),
        lipschitz_region: lip.as_ref().and_then(|l| l.region),
        equilibrium: x_star,
        omega: Some(omega).filter(|v| v.is_finite()),
        theta: Some(theta).filter(|v| v.is_finite()),
        monotonicity_estimated: mono.estimated,
        monotonicity_witness: mono.witness,
        convexity_min_eig: Some(conv).filter(|v| v.is_finite()),
        p_residual,
        p_bar,
        r_residual,
        mu_bar,
        rho,
        rho_hat,
        guideline,
        spectral_abscissa,
        predicted_rate: spectral_abscissa.map(|s| -s),
        measured_rate: None,
        verdicts,
    }
}

/// Solves X A + Aᵀ X = −I and reports X > 0 as the verdict `name` (`symbol` is X's name in
/// the reason); returns X with its residual when the equation is solvable.
fn lyapunov_verdict(
    name: &str,
    symbol: &str,
    a: &DMatrix<f64>,
) -> (Option<(DMatrix<f64>, f64)>, Item) {
    let minus_i = -DMatrix::<f64>::identity(a.nrows(), a.nrows());
    match lyapunov::solve(a, &minus_i) {
        Ok(x) => {
            let res = lyapunov::residual(a, &x, &minus_i);
            let min = x.symmetric_eigenvalues().min();
            let it = item(
                name,
                sign_verdict(min),
                Some(min),
                format!("λ_min({symbol}) = {min:.6e}, residual {res:.1e}"),
                false,
            );
            (Some((x, res)), it)
        }
        Err(e) => (None, item(name, Verdict::Fails, None, e.to_string(), false)),
    }
}

fn certificate_item(name: &str, symbol: &str, values: &[f64], estimated: bool) -> Item {
    let margin = values.iter().copied().fold(f64::INFINITY, f64::min);
    let listed: Vec<String> = values
        .iter()
        .enumerate()
        .map(|(i, v)| format!("{symbol}{} = {v:.6e}", i + 1))
        .collect();
    let failing: Vec<String> = values
        .iter()
        .enumerate()
        .filter(|(_, v)| **v <= 0.0 || v.is_nan())
        .map(|(i, _)| format!("{symbol}{}", i + 1))
        .collect();
    let verdict = if margin.is_nan() {
        Verdict::Unknown
    } else {
        sign_verdict(margin)
    };
    let reason = if failing.is_empty() {
        listed.join(", ")
    } else {
        format!(
            "{} (not positive: {}; the conditions are sufficient, not necessary)",
            listed.join(", "),
            failing.join(", ")
        )
    };
    item(
        name,
        verdict,
        Some(margin).filter(|m| !m.is_nan()),
        reason,
        estimated,
    )
}

/// ω, θ and convexity of a game (Assumptions 3–4).
pub struct Monotonicity {
    /// ω = min λ of the symmetric part of the Jacobian of F.
    pub omega: f64,
    /// θ = max spectral norm of the Jacobian of F.
    pub theta: f64,
    /// min over players of λ_min(∂²J_i/∂x_i²).
    pub convexity: f64,
    /// True when sampled (the Jacobian of F is not constant).
    pub estimated: bool,
    /// A pair of points where monotonicity fails, if found.
    pub witness: Option<Witness>,
    where_: String,
}

/// ω, θ and convexity from the Jacobian of F: at one point when it is constant, else over a
/// deterministic (Halton) sample of the box around x*.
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
        std::iter::once(centre.clone())
            .chain((1..=options.samples).map(|s| {
                (0..nm)
                    .map(|d| centre[d] + r * (2.0 * halton(s, d) - 1.0))
                    .collect()
            }))
            .collect()
    };
    let estimated = points.len() > 1;
    let (mut omega, mut theta, mut conv) = (f64::INFINITY, 0.0f64, f64::INFINITY);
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
            conv = conv.min(block.symmetric_eigenvalues().min());
        }
    }
    let witness = match worst {
        Some((x, v)) if omega < 0.0 => {
            let h = 1e-2 * (1.0 + x.iter().fold(0.0f64, |a, b| a.max(b.abs())));
            let y: Vec<f64> = x.iter().zip(v.iter()).map(|(a, d)| a + h * d).collect();
            let (fx, fy) = (pseudo_gradient(game, &x), pseudo_gradient(game, &y));
            let ip: f64 = (0..nm).map(|d| (x[d] - y[d]) * (fx[d] - fy[d])).sum();
            (ip < 0.0).then_some(Witness {
                x,
                y,
                inner_product: ip,
            })
        }
        _ => None,
    };
    let where_ = if estimated {
        format!(
            " (estimated over {} points of a box around x*)",
            points.len()
        )
    } else {
        " (exact: the Jacobian of F is constant)".into()
    };
    Monotonicity {
        omega,
        theta,
        convexity: conv,
        estimated,
        witness,
        where_,
    }
}

/// The Halton sequence: element `index` (≥ 1) in dimension `dim`, in [0, 1).
pub(crate) fn halton(index: usize, dim: usize) -> f64 {
    const PRIMES: [usize; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];
    let base = PRIMES[dim % PRIMES.len()];
    let (mut f, mut r, mut i) = (1.0, 0.0, index);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}
