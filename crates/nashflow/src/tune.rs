//! Gain suggestion (`nashflow tune`): a deterministic search over (ε, α1, α2, α3[, μ]) within
//! user bounds, with one of two goals:
//! - [`Goal::Rate`]: maximise the predicted local decay rate −max Re λ of the closed-loop
//!   Jacobian at its equilibrium (see [`crate::check`]);
//! - [`Goal::Certificate`]: satisfy the paper's sufficient conditions (ρ1..ρ4 > 0, or
//!   ρ̂1..ρ̂5 > 0 for the output law) with the least gain, measured as Σ ln(gain).
//!
//! The search samples the log-scaled box with a Halton sequence, then refines the best point
//! by a compass (pattern) search whose step halves when no neighbour improves. Every candidate
//! is a full scenario rebuilt with the new gains, so nothing outside the algorithm changes.

use crate::check::{CheckOptions, Halton, Report, check};
use crate::scenario::{Scenario, ScenarioError, ScenarioFile, spec::AlgorithmKind};
use std::path::Path;

/// What to optimise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Goal {
    /// Maximise the predicted local rate.
    Rate,
    /// Satisfy the sufficient conditions with the least gain.
    Certificate,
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
    fn to_vec(self) -> Vec<f64> {
        let mut v = vec![self.eps, self.alpha1, self.alpha2, self.alpha3];
        v.extend(self.mu);
        v
    }

    fn from_slice(v: &[f64]) -> Self {
        TunedGains {
            eps: v[0],
            alpha1: v[1],
            alpha2: v[2],
            alpha3: v[3],
            mu: v.get(4).copied(),
        }
    }

    /// The gains of a scenario.
    pub fn of(spec: &ScenarioFile) -> Self {
        let a = &spec.algorithm;
        TunedGains {
            eps: a.eps,
            alpha1: a.alpha1,
            alpha2: a.alpha2,
            alpha3: a.alpha3,
            mu: a.mu.filter(|_| a.kind == AlgorithmKind::Output),
        }
    }

    /// `spec` with these gains.
    pub fn apply(&self, spec: &ScenarioFile) -> ScenarioFile {
        let mut s = spec.clone();
        s.algorithm.eps = self.eps;
        s.algorithm.alpha1 = self.alpha1;
        s.algorithm.alpha2 = self.alpha2;
        s.algorithm.alpha3 = self.alpha3;
        if self.mu.is_some() {
            s.algorithm.mu = self.mu;
        }
        s
    }
}

/// Closed intervals [lo, hi] (0 < lo ≤ hi) for each gain, in the order ε, α1, α2, α3, μ.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds(pub Vec<(f64, f64)>);

impl Bounds {
    /// [g/10, 10·g] around the scenario's own gains.
    pub fn around(gains: &TunedGains) -> Self {
        Bounds(
            gains
                .to_vec()
                .iter()
                .map(|g| (g / 10.0, g * 10.0))
                .collect(),
        )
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
    /// The scenario's own gains, evaluated the same way.
    pub original: Candidate,
    /// Whether any evaluated candidate satisfied the certificate.
    pub certificate_found: bool,
    /// Number of candidates evaluated.
    pub evaluated: usize,
}

fn evaluate(spec: &ScenarioFile, file: &Path, gains: TunedGains) -> Option<Candidate> {
    let sc = Scenario::build(gains.apply(spec), file).ok()?;
    let report: Report = check(&sc.closed_loop, &CheckOptions::default());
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
            Some(m) if m > 0.0 => 1e6 - c.gains.to_vec().iter().map(|g| g.ln()).sum::<f64>(),
            Some(m) => -1e6 + m.max(-1e5),
            None => f64::NEG_INFINITY,
        },
    }
}

/// Searches `bounds` for the best gains for `goal`, evaluating at most `budget` candidates.
pub fn tune(
    spec: &ScenarioFile,
    file: &Path,
    bounds: &Bounds,
    goal: Goal,
    budget: usize,
) -> Result<Tuned, ScenarioError> {
    // the scenario itself must build
    Scenario::build(spec.clone(), file)?;
    let original_gains = TunedGains::of(spec);
    let dims = original_gains.to_vec().len();
    if bounds.0.len() != dims {
        return Err(ScenarioError::Invalid {
            file: file.to_path_buf(),
            key: "algorithm".into(),
            message: format!(
                "tune needs {dims} bounds (ε, α1, α2, α3[, μ]), got {}",
                bounds.0.len()
            ),
        });
    }
    let original = evaluate(spec, file, original_gains).ok_or_else(|| ScenarioError::Invalid {
        file: file.to_path_buf(),
        key: "algorithm".into(),
        message: "the scenario's own gains cannot be evaluated".into(),
    })?;
    let lo: Vec<f64> = bounds.0.iter().map(|b| b.0.ln()).collect();
    let hi: Vec<f64> = bounds.0.iter().map(|b| b.1.ln()).collect();
    let to_gains =
        |u: &[f64]| TunedGains::from_slice(&u.iter().map(|v| v.exp()).collect::<Vec<_>>());
    let mut evaluated = 1;
    let mut certificate_found = original.certificate_margin.is_some_and(|m| m > 0.0);
    let mut best = original.clone();
    let mut best_u: Vec<f64> = original_gains.to_vec().iter().map(|g| g.ln()).collect();
    let global = budget * 3 / 4;
    let halton = Halton::new(dims);
    for s in 1..=global {
        let u: Vec<f64> = (0..dims)
            .map(|d| lo[d] + (hi[d] - lo[d]) * halton.coordinate(s, d))
            .collect();
        if let Some(c) = evaluate(spec, file, to_gains(&u)) {
            certificate_found |= c.certificate_margin.is_some_and(|m| m > 0.0);
            if score(&c, goal) > score(&best, goal) {
                best = c;
                best_u = u;
            }
        }
        evaluated += 1;
    }
    // compass search from the best point
    let mut step = 0.25;
    while evaluated < budget && step > 1e-3 {
        let mut improved = false;
        'dims: for d in 0..dims {
            for sign in [1.0, -1.0] {
                if evaluated >= budget {
                    break 'dims;
                }
                let mut u = best_u.clone();
                u[d] = (u[d] + sign * step).clamp(lo[d], hi[d]);
                evaluated += 1;
                if let Some(c) = evaluate(spec, file, to_gains(&u)) {
                    certificate_found |= c.certificate_margin.is_some_and(|m| m > 0.0);
                    if score(&c, goal) > score(&best, goal) {
                        best = c;
                        best_u = u;
                        improved = true;
                    }
                }
            }
        }
        if !improved {
            step /= 2.0;
        }
    }
    Ok(Tuned {
        best,
        original,
        certificate_found,
        evaluated,
    })
}
