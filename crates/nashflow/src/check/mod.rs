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
mod conditions;
mod halton;
mod lemma_m;
pub mod local;
pub mod lyapunov;
mod monotonicity;
pub mod sampled;
mod trajectory;
mod verdict;
mod wording;

pub use conditions::{GainConditions, gain_conditions};
pub use halton::Halton;
pub use lemma_m::{LemmaM, MAX_LEMMA_M_PLAYERS, strong_connectivity};
pub use monotonicity::{Monotonicity, monotonicity};
pub use verdict::{Basis, CheckId, Evidence, Item, Verdict, Witness};

use crate::closed_loop::ClosedLoop;
use crate::dynamics::{LipschitzBound, PlayerDynamics};
use crate::game::{Game, NewtonOptions, solve_equilibrium};
use crate::graph::Player;
use serde::Serialize;

/// Options of the checker.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct CheckOptions {
    /// Bound on |x^(l)| components within which non-global Lipschitz constants are computed
    /// (default 10).
    pub region: f64,
    /// Half-width of the box around x* sampled for ω and θ when the Jacobian of F is not
    /// constant; default max(1, ‖x*‖∞/2).
    pub box_radius: Option<f64>,
    /// Number of sample points in that box (default 64).
    pub samples: usize,
    /// Largest closed loop whose Jacobian is assembled densely for the local picture
    /// (default 3000).
    pub max_dense_states: usize,
    /// Messages and a digital controller, for the sampled theory ([`sampled`]); default
    /// none (the continuous loop only).
    pub sampling: crate::sampled::Sampling,
    /// Search the largest stable periods and delay (`check --limits`).
    pub limits: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            region: 10.0,
            box_radius: None,
            samples: 64,
            max_dense_states: 3000,
            sampling: crate::sampled::Sampling::default(),
            limits: false,
        }
    }
}

impl CheckOptions {
    /// The options with the Lipschitz region `region`.
    pub fn with_region(mut self, region: f64) -> Self {
        self.region = region;
        self
    }

    /// The options with the hybrid configuration `sampling` (and, with `limits`, the
    /// searches for the largest stable periods and delay).
    pub fn with_sampling(mut self, sampling: crate::sampled::Sampling, limits: bool) -> Self {
        self.sampling = sampling;
        self.limits = limits;
        self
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
    /// Under a law other than the paper's: how far from x* (Euclidean, over the decisions) the
    /// closed loop comes to rest, the equilibrium the local picture is taken at.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rest_distance: Option<f64>,
    /// −spectral_abscissa: the predicted local exponential rate (1/s).
    pub predicted_rate: Option<f64>,
    /// Filled by callers that simulate (`check --run`).
    pub measured_rate: Option<f64>,
    /// Why the run of `check --run` stopped before t_end (diverged, step cap, …); absent
    /// when it finished or there was no run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_stopped: Option<String>,
    /// The largest |x^(l)| component per level l = 0..n−1 a run reached (`check --run`; see
    /// [`Report::confront_run`]).
    pub run_extent: Option<Vec<f64>>,
    /// The linearised theory of the hybrid run (`[network]`, `[controller]`): null without
    /// those sections.
    pub sampled: Option<sampled::SampledReport>,
    /// Every item.
    pub verdicts: Vec<Item>,
}

impl Report {
    /// The item of condition `id`, if it was decided.
    pub fn item(&self, id: CheckId) -> Option<&Item> {
        self.verdicts.iter().find(|i| i.id == id)
    }
}

/// The graph's verdicts, Assumption 1 and Lemma `lem.M`: not applicable to a law that reads
/// the true profile (they are the estimator's conditions, and it has none).
fn graph_items<G: Game, D: PlayerDynamics>(cl: &ClosedLoop<G, D>, lemma: &LemmaM) -> Vec<Item> {
    let mut items = vec![strong_connectivity(cl.graph())];
    items.extend(lemma.items());
    if cl.layout().full_information() {
        let why = format!(
            "not applicable: `{}` reads every player's true decision and uses no graph",
            cl.law().name()
        );
        for item in &mut items {
            *item = Item::new(item.id, Verdict::unknown(why.clone()), Evidence::None);
        }
    }
    items
}

/// Checks a closed loop: every condition of the paper on its own graph, game, dynamics and
/// gains, and the local picture at its equilibrium.
///
/// # Examples
///
/// A graph that is not strongly connected fails Assumption 1, decided from the graph itself:
///
/// ```
/// use nashflow::prelude::*;
///
/// // 1 → 2 only: player 1 hears nobody
/// let graph = Digraph::from_arrows(2, &[(1, 2)])?;
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
///     MarketPrice { p0: 10.0, p1: 0.1 },
///     1,
/// )?;
/// let law = StateLaw::new(Gains::new(1.0, 1.0, 1.0, 1.0), HurwitzPolynomial::binomial(1, 1.0))?;
/// let cl = ClosedLoop::new(graph, game, Integrator::new(2)?, law)?;
/// let report = check(&cl, &CheckOptions::default());
/// let a1 = report.item(CheckId::StronglyConnected).unwrap();
/// assert!(a1.verdict.fails());
/// assert!(!report.strongly_connected);
/// # Ok::<(), nashflow::Error>(())
/// ```
pub fn check<G: Game, D: PlayerDynamics>(cl: &ClosedLoop<G, D>, options: &CheckOptions) -> Report {
    let graph = cl.graph();
    let layout = *cl.layout();
    let lemma = LemmaM::of(graph);
    let mut verdicts = graph_items(cl, &lemma);
    let strongly_connected = graph.check_strongly_connected().is_ok();
    let balance = graph.balance();
    let lip = cl.dynamics().lipschitz(options.region);
    verdicts.push(drift_item(lip.as_ref(), cl.dynamics().kind()));
    let eq = solve_equilibrium(cl.game(), &NewtonOptions::default());
    let x_star = eq.as_ref().ok().map(|e| e.x.clone());
    let mono = monotonicity(cl.game(), x_star.as_deref(), options);
    verdicts.extend(mono.items());
    if let Err(e) = &eq {
        verdicts.push(Item::new(
            CheckId::ReferenceEquilibrium,
            Verdict::unknown(e.to_string()),
            Evidence::None,
        ));
    }
    let gains = gain_conditions(
        cl.law(),
        cl.observer(),
        layout.players(),
        lip.as_ref(),
        &mono,
    );
    verdicts.extend(gains.items.iter().cloned());
    let (local, rest_distance) = local_item(cl, x_star.as_deref(), options);
    let spectral_abscissa = match &local.evidence {
        Evidence::Local { abscissa } => Some(*abscissa),
        _ => None,
    };
    verdicts.push(local);
    let dense = layout.len() <= options.max_dense_states;
    let sampled = match (&x_star, dense) {
        (Some(x), true) => sampled::sampled(cl, x, &options.sampling, options.limits),
        _ => None,
    };
    Report {
        strongly_connected,
        balanced: balance.iter().all(|b| b.is_balanced()),
        degrees: balance
            .iter()
            .map(|b| [b.in_degree, b.out_degree])
            .collect(),
        lemma_m_min_real_eig: lemma.min_real_eig,
        q_min_eig: lemma.q.map(|q| q.0),
        q_condition: lemma.q_condition(),
        q_residual: lemma.q.map(|q| q.2),
        l_x: lip.as_ref().map(|l| l.l_x),
        l_derivatives: lip.as_ref().map(|l| l.l_derivatives.clone()),
        lipschitz_region: lip.as_ref().and_then(|l| l.region),
        equilibrium: x_star,
        omega: Some(mono.omega).filter(|v| v.is_finite()),
        theta: Some(mono.theta).filter(|v| v.is_finite()),
        monotonicity_estimated: mono.estimated(),
        monotonicity_witness: mono.witness.clone(),
        convexity_min_eig: Some(mono.convexity).filter(|v| v.is_finite()),
        p_residual: gains.p_residual,
        p_bar: gains.p_bar,
        r_residual: gains.r_residual,
        mu_bar: gains.mu_bar,
        rho: gains.rho,
        rho_hat: gains.rho_hat,
        guideline: gains.guideline,
        spectral_abscissa,
        rest_distance,
        predicted_rate: spectral_abscissa.map(|s| -s),
        measured_rate: None,
        run_stopped: None,
        run_extent: None,
        sampled,
        verdicts,
    }
}

impl crate::closed_loop::DynClosedLoop {
    /// [`check`] of the type-erased loop, compiled once here
    /// ([`crate::closed_loop::DynClosedLoop`]).
    pub fn check(&self, options: &CheckOptions) -> Report {
        check(self, options)
    }
}

/// Assumption 2 from the dynamics' own constants (`kind` names them when they have none).
fn drift_item(lip: Option<&LipschitzBound>, kind: &str) -> Item {
    match lip {
        Some(l) => Item::new(
            CheckId::DriftLipschitz,
            Verdict::Holds { margin: None },
            Evidence::Lipschitz(l.clone()),
        )
        .estimated(l.region.is_some()),
        None => Item::new(
            CheckId::DriftLipschitz,
            Verdict::unknown(format!("the {kind} dynamics give no Lipschitz constants")),
            Evidence::None,
        ),
    }
}

/// The local picture: the spectral abscissa of the closed loop's Jacobian at its equilibrium
/// (x*, x^(l) = 0, y* = f*/α2, x̂ = 1 ⊗ x*, z* = x* under the paper's laws; where another law
/// comes to rest, [`local::rest_point`]), whose negation is the local rate; and under another
/// law, how far from x* that equilibrium is.
fn local_item<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    x_star: Option<&[f64]>,
    options: &CheckOptions,
) -> (Item, Option<f64>) {
    let unknown = |reason: String| {
        Item::new(
            CheckId::LocalStability,
            Verdict::unknown(reason),
            Evidence::None,
        )
    };
    let states = cl.layout().len();
    let Some(x) = x_star else {
        return (unknown("no reference equilibrium".into()), None);
    };
    if states > options.max_dense_states {
        let why = format!(
            "{states} states: above the dense limit of {}",
            options.max_dense_states
        );
        return (unknown(why), None);
    }
    let rest = match local::rest_point(cl, x) {
        Ok(rest) => rest,
        Err(why) => {
            return (
                unknown(format!("no equilibrium of the closed loop: {why}")),
                None,
            );
        }
    };
    let l = cl.layout();
    let distance = cl.law().paper().is_none().then(|| {
        Player::all(l.players())
            .flat_map(|i| rest[l.decision(i)].iter().zip(&x[i.index() * l.dim()..]))
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    });
    let jac = local::jacobian(cl, &rest);
    let item = match local::spectral_abscissa(&jac) {
        Some(abscissa) => Item::new(
            CheckId::LocalStability,
            Verdict::positive(-abscissa),
            Evidence::Local { abscissa },
        ),
        None => unknown("the eigenvalue iteration did not converge".into()),
    };
    (item, distance)
}
