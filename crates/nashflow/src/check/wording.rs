//! The checker's results in words: a title per [`CheckId`] and a reason per [`Item`], built
//! from the numbers the checks return. One wording for the CLI's text and JSON and for the
//! bindings, so that they say the same thing.

use super::verdict::{Basis, CheckId, Evidence, Item, Verdict};

impl CheckId {
    /// The condition, with the paper's label, e.g. `Assumption 1 (ass.G): strongly connected`.
    pub fn title(self) -> &'static str {
        match self {
            CheckId::StronglyConnected => "Assumption 1 (ass.G): strongly connected",
            CheckId::LemmaMSpectrum => {
                "Lemma lem.M (i): spectrum of L⊗I_N + M in the open right half-plane"
            }
            CheckId::LemmaMLyapunov => "Lemma lem.M (ii): Q > 0 with Q(L⊗I_N + M) + (…)ᵀQ = I",
            CheckId::DriftLipschitz => "Assumption 2 (ass.non): Lipschitz-like drift",
            CheckId::Convexity => "Assumption 3 (ass.fun): J_i convex in x_i",
            CheckId::StrongMonotonicity => "Assumption 4 (ass.func): F ω-strongly monotone",
            CheckId::GradientLipschitz => "Assumption 4 (ass.func): F θ-Lipschitz",
            CheckId::ReferenceEquilibrium => "reference equilibrium",
            CheckId::LyapunovP => "Lemma lem.cp: P > 0 with PA + AᵀP = −I",
            CheckId::StateCertificate => "Theorem lem.con1: ρ1..ρ4 > 0",
            CheckId::Guideline => "guideline ε^{n−1} < α2 < α1 < ε^n",
            CheckId::LyapunovR => "Lemma lem.cp: R > 0 with RB + BᵀR = −I (observer)",
            CheckId::OutputCertificate => "Theorem Th.con2: ρ̂1..ρ̂5 > 0",
            CheckId::LocalStability => "local exponential stability at the equilibrium",
        }
    }
}

impl Basis {
    /// ` (exact: …)` or ` (estimated over … points …)`, appended to the numbers.
    pub(super) fn suffix(self) -> String {
        match self {
            Basis::Exact => " (exact: the Jacobian of F is constant)".into(),
            Basis::Box { points } => {
                format!(" (estimated over {points} points of a box around x*)")
            }
        }
    }
}

impl Item {
    /// The numbers behind the verdict in a sentence, or why it is unknown.
    pub fn reason(&self) -> String {
        if let Verdict::Unknown { reason } = &self.verdict {
            return reason.clone();
        }
        match &self.evidence {
            Evidence::None => String::new(),
            Evidence::Connectivity(None) => "every player reaches every other".into(),
            Evidence::Connectivity(Some(e)) => e.to_string(),
            Evidence::Spectrum { min_real } => format!("min Re λ = {min_real:.6e}"),
            Evidence::Lyapunov {
                symbol,
                min_eig,
                condition: Some(cond),
                residual,
            } => format!(
                "λ_min({symbol}) = {min_eig:.6e}, cond({symbol}) = {cond:.4e}, residual {residual:.1e}"
            ),
            Evidence::Lyapunov {
                symbol,
                min_eig,
                condition: None,
                residual,
            } => format!("λ_min({symbol}) = {min_eig:.6e}, residual {residual:.1e}"),
            Evidence::LyapunovSingular(message) => message.clone(),
            Evidence::Lipschitz(l) => match l.region {
                None => format!("global: l_x = {}, l_x^(l) = {:?}", l.l_x, l.l_derivatives),
                Some(r) => format!(
                    "assuming every |x^(l)| component, l = 1..n−1, stays within {r} (check --run tests a run against it): l_x = {}, l_x^(l) = {:?}",
                    l.l_x, l.l_derivatives
                ),
            },
            Evidence::LipschitzOnRun { bound, reached } => format!(
                "the run stays within the region |x^(l)| ≤ {} (l = 1..n−1; it reaches {reached:.4}): l_x = {}, l_x^(l) = {:?}",
                bound.region.unwrap_or(f64::INFINITY),
                bound.l_x,
                bound.l_derivatives
            ),
            Evidence::Gradient {
                value,
                sampling,
                witness,
            } => {
                let at = sampling.suffix();
                match (self.id, witness) {
                    (CheckId::Convexity, _) => {
                        format!("min over players of λ_min(∂²J_i/∂x_i²) = {value:.6e}{at}")
                    }
                    (CheckId::GradientLipschitz, _) => format!("θ = max ‖∇F‖₂ = {value:.6e}{at}"),
                    (_, Some(w)) => format!(
                        "ω = {value:.6e}{at}; witness: x = {:?}, y = {:?} give (x−y)ᵀ(F(x)−F(y)) = {:.6e} < 0",
                        w.x, w.y, w.inner_product
                    ),
                    (_, None) => format!("ω = λ_min(sym ∇F) = {value:.6e}{at}"),
                }
            }
            Evidence::Certificate { symbol, values } => certificate_reason(symbol, values),
            Evidence::Guideline {
                eps_low,
                alpha2,
                alpha1,
                eps_high,
            } => format!("ε^{{n−1}} = {eps_low}, α2 = {alpha2}, α1 = {alpha1}, ε^n = {eps_high}"),
            Evidence::Local { abscissa } => format!(
                "spectral abscissa {abscissa:.6e}: predicted local rate {:.6e}/s",
                -abscissa
            ),
        }
    }
}

/// `ρ1 = …, ρ2 = …` and, when some are not positive, which.
fn certificate_reason(symbol: &str, values: &[f64]) -> String {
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
    if failing.is_empty() {
        listed.join(", ")
    } else {
        format!(
            "{} (not positive: {}; the conditions are sufficient, not necessary)",
            listed.join(", "),
            failing.join(", ")
        )
    }
}
