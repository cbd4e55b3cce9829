//! Gain suggestion (`nashflow tune`): a deterministic search over (ε, α1, α2, α3[, μ]) within
//! user bounds, with one of two goals:
//! - [`Goal::Rate`]: maximise the predicted local decay rate −max Re λ of the closed-loop
//!   Jacobian at its equilibrium (see [`crate::check`]);
//! - [`Goal::Certificate`]: satisfy the paper's sufficient conditions (ρ1..ρ4 > 0, or
//!   ρ̂1..ρ̂5 > 0 for the output law) with the least gain, measured as Σ ln(gain).
//!
//! The search samples the log-scaled box with a Halton sequence, then refines the best point
//! by a compass (pattern) search whose step halves when no neighbour improves. Candidates are
//! closed loops built by the caller's `Fn(&TunedGains) -> Result<ClosedLoop, Error>` (for a
//! scenario, [`crate::Problem::tuner`]: its closed loop with the law's gains
//! replaced), so nothing outside the algorithm changes and no file is read again.

use crate::Error;
use crate::check::{CheckOptions, Halton, check};
use crate::closed_loop::ClosedLoop;
use crate::dynamics::PlayerDynamics;
use crate::game::Game;

/// What to optimise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Goal {
    /// Maximise the predicted local rate.
    Rate,
    /// Satisfy the sufficient conditions with the least gain.
    Certificate,
}

impl Goal {
    /// `rate` or `certificate`, as `nashflow tune --goal` names it.
    pub fn name(self) -> &'static str {
        match self {
            Goal::Rate => "rate",
            Goal::Certificate => "certificate",
        }
    }
}

/// One gain the search moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum GainAxis {
    /// ε.
    Eps,
    /// α1.
    Alpha1,
    /// α2.
    Alpha2,
    /// α3.
    Alpha3,
    /// μ (output law only).
    Mu,
}

impl GainAxis {
    /// Every axis, μ last.
    pub const ALL: [GainAxis; 5] = [
        GainAxis::Eps,
        GainAxis::Alpha1,
        GainAxis::Alpha2,
        GainAxis::Alpha3,
        GainAxis::Mu,
    ];

    /// The name in scenario files and on the command line: `eps`, `alpha1`, …, `mu`.
    pub fn name(self) -> &'static str {
        match self {
            GainAxis::Eps => "eps",
            GainAxis::Alpha1 => "alpha1",
            GainAxis::Alpha2 => "alpha2",
            GainAxis::Alpha3 => "alpha3",
            GainAxis::Mu => "mu",
        }
    }

    /// The axis called `name`.
    pub fn from_name(name: &str) -> Option<GainAxis> {
        GainAxis::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// The tuned gains (μ only for the output law).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TunedGains {
    /// ε.
    pub eps: f64,
    /// α1.
    pub alpha1: f64,
    /// α2.
    pub alpha2: f64,
    /// α3.
    pub alpha3: f64,
    /// μ.
    pub mu: Option<f64>,
}

impl TunedGains {
    /// The axes these gains have: ε, α1, α2, α3, and μ when set.
    pub fn axes(&self) -> &'static [GainAxis] {
        let n = if self.mu.is_some() { 5 } else { 4 };
        &GainAxis::ALL[..n]
    }

    /// The gain on `axis` (NaN for μ of the state law).
    pub fn get(&self, axis: GainAxis) -> f64 {
        match axis {
            GainAxis::Eps => self.eps,
            GainAxis::Alpha1 => self.alpha1,
            GainAxis::Alpha2 => self.alpha2,
            GainAxis::Alpha3 => self.alpha3,
            GainAxis::Mu => self.mu.unwrap_or(f64::NAN),
        }
    }

    /// These gains with `axis` set to `value`.
    pub fn with(mut self, axis: GainAxis, value: f64) -> Self {
        match axis {
            GainAxis::Eps => self.eps = value,
            GainAxis::Alpha1 => self.alpha1 = value,
            GainAxis::Alpha2 => self.alpha2 = value,
            GainAxis::Alpha3 => self.alpha3 = value,
            GainAxis::Mu => self.mu = Some(value),
        }
        self
    }

    /// The gains of a closed loop under the paper's law (μ when it has an observer); `None`
    /// under another law.
    pub fn of_closed_loop<G: Game, D: PlayerDynamics>(cl: &ClosedLoop<G, D>) -> Option<Self> {
        let g = cl.law().paper()?.gains();
        Some(TunedGains {
            eps: g.eps,
            alpha1: g.alpha1,
            alpha2: g.alpha2,
            alpha3: g.alpha3,
            mu: cl.observer().map(|o| o.mu()),
        })
    }
}

/// Closed intervals [lo, hi] (0 < lo ≤ hi) for each gain the search moves.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds(pub Vec<(GainAxis, f64, f64)>);

impl Bounds {
    /// [g/10, 10·g] around each of `gains`.
    pub fn around(gains: &TunedGains) -> Self {
        Bounds(
            gains
                .axes()
                .iter()
                .map(|&a| (a, gains.get(a) / 10.0, gains.get(a) * 10.0))
                .collect(),
        )
    }

    /// Sets the interval of `axis`; false when the bounds have no such axis.
    pub fn set(&mut self, axis: GainAxis, lo: f64, hi: f64) -> bool {
        match self.0.iter_mut().find(|b| b.0 == axis) {
            Some(b) => {
                (b.1, b.2) = (lo, hi);
                true
            }
            None => false,
        }
    }
}

/// One evaluated candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// The gains.
    pub gains: TunedGains,
    /// −max Re λ at the equilibrium (None if it could not be computed).
    pub predicted_rate: Option<f64>,
    /// min ρ (or ρ̂): > 0 means the certificate holds.
    pub certificate_margin: Option<f64>,
}

/// The outcome of a search.
#[derive(Clone, Debug, PartialEq)]
pub struct Tuned {
    /// The best candidate for the goal.
    pub best: Candidate,
    /// The starting gains, evaluated the same way.
    pub original: Candidate,
    /// Whether any evaluated candidate satisfied the certificate.
    pub certificate_found: bool,
    /// Number of candidates evaluated.
    pub evaluated: usize,
}

/// The closed loop `build` makes for `gains`, checked; `None` when it cannot be built.
fn evaluate<G: Game, D: PlayerDynamics>(
    build: &impl Fn(&TunedGains) -> Result<ClosedLoop<G, D>, Error>,
    gains: TunedGains,
) -> Option<Candidate> {
    let report = check(&build(&gains).ok()?, &CheckOptions::default());
    let certificate_margin = match (&report.rho_hat, &report.rho) {
        (Some(r), _) => Some(r.iter().copied().fold(f64::INFINITY, f64::min)),
        (None, Some(r)) => Some(r.iter().copied().fold(f64::INFINITY, f64::min)),
        _ => None,
    };
    Some(Candidate {
        gains,
        predicted_rate: report.predicted_rate,
        certificate_margin: certificate_margin.filter(|m| m.is_finite()),
    })
}

/// Larger is better.
fn score(c: &Candidate, goal: Goal) -> f64 {
    match goal {
        Goal::Rate => c.predicted_rate.unwrap_or(f64::NEG_INFINITY),
        Goal::Certificate => match c.certificate_margin {
            // feasible points beat infeasible ones; among them, the least total gain wins
            Some(m) if m > 0.0 => {
                1e6 - c
                    .gains
                    .axes()
                    .iter()
                    .map(|&a| c.gains.get(a).ln())
                    .sum::<f64>()
            }
            Some(m) => -1e6 + m.max(-1e5),
            None => f64::NEG_INFINITY,
        },
    }
}

/// The best candidate so far and its point in log space.
struct Search<'b, B> {
    build: &'b B,
    goal: Goal,
    start: TunedGains,
    axes: Vec<GainAxis>,
    best: Candidate,
    best_u: Vec<f64>,
    certificate_found: bool,
    evaluated: usize,
}

impl<B> Search<'_, B> {
    /// Evaluates the point `u` (ln of each axis' gain) and keeps it if it is better.
    fn try_point<G: Game, D: PlayerDynamics>(&mut self, u: Vec<f64>) -> bool
    where
        B: Fn(&TunedGains) -> Result<ClosedLoop<G, D>, Error>,
    {
        self.evaluated += 1;
        let gains = self
            .axes
            .iter()
            .zip(&u)
            .fold(self.start, |g, (&a, v)| g.with(a, v.exp()));
        let Some(c) = evaluate(self.build, gains) else {
            return false;
        };
        self.certificate_found |= c.certificate_margin.is_some_and(|m| m > 0.0);
        let better = score(&c, self.goal) > score(&self.best, self.goal);
        if better {
            self.best = c;
            self.best_u = u;
        }
        better
    }
}

/// Searches `bounds` around the gains `start` for the best gains for `goal`, evaluating at
/// most `budget` candidates, each the closed loop `build` makes for them.
///
/// # Errors
/// [`Error::Invalid`] when the starting gains cannot be built or checked.
///
/// # Examples
///
/// Faster gains for a two-player market on second-order integrators:
///
/// ```
/// use nashflow::prelude::*;
/// use nashflow::tune::{Bounds, Goal, TunedGains, tune};
///
/// let build = |g: &TunedGains| -> Result<_, Error> {
///     let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)])?;
///     let game = MarketGame::new(
///         MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
///         MarketPrice { p0: 10.0, p1: 0.1 },
///         1,
///     )?;
///     let gains = Gains::new(g.alpha1, g.alpha2, g.alpha3, g.eps);
///     let law = StateLaw::new(gains, HurwitzPolynomial::binomial(1, 1.0))?;
///     Ok(ClosedLoop::new(graph, game, Integrator::new(2)?, law)?)
/// };
/// let start = TunedGains { eps: 1.0, alpha1: 1.0, alpha2: 1.0, alpha3: 1.0, mu: None };
/// let tuned = tune(build, start, &Bounds::around(&start), Goal::Rate, 40)?;
/// assert!(tuned.best.predicted_rate > tuned.original.predicted_rate);
/// # Ok::<(), nashflow::Error>(())
/// ```
pub fn tune<G, D, B>(
    build: B,
    start: TunedGains,
    bounds: &Bounds,
    goal: Goal,
    budget: usize,
) -> Result<Tuned, Error>
where
    G: Game,
    D: PlayerDynamics,
    B: Fn(&TunedGains) -> Result<ClosedLoop<G, D>, Error>,
{
    build(&start)?;
    let original = evaluate(&build, start).ok_or_else(|| Error::Invalid {
        what: "algorithm".into(),
        message: "the starting gains cannot be evaluated".into(),
    })?;
    let axes: Vec<GainAxis> = bounds.0.iter().map(|b| b.0).collect();
    let lo: Vec<f64> = bounds.0.iter().map(|b| b.1.ln()).collect();
    let hi: Vec<f64> = bounds.0.iter().map(|b| b.2.ln()).collect();
    let mut search = Search {
        build: &build,
        goal,
        start,
        best_u: axes.iter().map(|&a| start.get(a).ln()).collect(),
        axes,
        certificate_found: original.certificate_margin.is_some_and(|m| m > 0.0),
        best: original.clone(),
        evaluated: 1,
    };
    let dims = lo.len();
    let halton = Halton::new(dims);
    for s in 1..=budget * 3 / 4 {
        let u = (0..dims)
            .map(|d| lo[d] + (hi[d] - lo[d]) * halton.coordinate(s, d))
            .collect();
        search.try_point(u);
    }
    // compass search from the best point
    let mut step = 0.25;
    while search.evaluated < budget && step > 1e-3 {
        let mut improved = false;
        'dims: for d in 0..dims {
            for sign in [1.0, -1.0] {
                if search.evaluated >= budget {
                    break 'dims;
                }
                let mut u = search.best_u.clone();
                u[d] = (u[d] + sign * step).clamp(lo[d], hi[d]);
                improved |= search.try_point(u);
            }
        }
        if !improved {
            step /= 2.0;
        }
    }
    Ok(Tuned {
        best: search.best,
        original,
        certificate_found: search.certificate_found,
        evaluated: search.evaluated,
    })
}
