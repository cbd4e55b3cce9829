//! `[algorithm]`: the law (s.al) with its gains and k, and for the output law (o.al) the
//! high-gain observer with μ and β. k and β default to the binomial polynomials (s+1)^{n−1}
//! and (s+1)^n of the order; the resolved scenario lists them.

use super::ScenarioError;
use super::context::Ctx;
use super::spec::*;
use crate::control::{Gains, HurwitzPolynomial, Observer, StateLaw};

/// Keys that only the output law reads, refused with the state law.
fn refuse_output_keys(cx: &Ctx<'_>, spec: &ScenarioFile) -> Result<(), ScenarioError> {
    let alg = &spec.algorithm;
    for (key, present) in [
        ("algorithm.mu", alg.mu.is_some()),
        ("algorithm.beta", alg.beta.is_some()),
        ("initial.observer", spec.initial.observer.is_some()),
    ] {
        if present {
            return Err(cx.err(key, "only used by the output-based law (kind = \"output\")"));
        }
    }
    Ok(())
}

/// The law (s.al) for dynamics of order `order`; records k in `spec`.
pub(super) fn build_law(
    cx: &Ctx<'_>,
    spec: &mut ScenarioFile,
    order: usize,
) -> Result<StateLaw, ScenarioError> {
    if spec.algorithm.kind == AlgorithmKind::State {
        refuse_output_keys(cx, spec)?;
    }
    let alg = &mut spec.algorithm;
    let k = match &alg.k {
        Some(k) => {
            if k.len() != order - 1 {
                return Err(cx.err(
                    "algorithm.k",
                    format!(
                        "has {} coefficients, expected order − 1 = {} (k_1..k_{{n−1}})",
                        k.len(),
                        order - 1
                    ),
                ));
            }
            HurwitzPolynomial::new(k.clone()).map_err(|e| cx.caused("algorithm.k", e))?
        }
        None => HurwitzPolynomial::binomial(order - 1, 1.0),
    };
    alg.k = Some(k.coefficients().to_vec());
    let gains = Gains {
        alpha1: alg.alpha1,
        alpha2: alg.alpha2,
        alpha3: alg.alpha3,
        eps: alg.eps,
    };
    StateLaw::new(gains, k).map_err(|e| cx.caused(format!("algorithm.{}", e.name), e))
}

/// The observer of the output law (`None` for the state law); records β in `spec`.
pub(super) fn build_observer(
    cx: &Ctx<'_>,
    alg: &mut AlgorithmSpec,
    order: usize,
) -> Result<Option<Observer>, ScenarioError> {
    if alg.kind != AlgorithmKind::Output {
        return Ok(None);
    }
    let mu = alg.mu.ok_or_else(|| {
        cx.err(
            "algorithm.mu",
            "the output-based law needs the observer gain mu > 0",
        )
    })?;
    if mu <= 0.0 {
        return Err(cx.err("algorithm.mu", format!("{mu} must be > 0")));
    }
    let beta = match &alg.beta {
        Some(b) => {
            if b.len() != order {
                return Err(cx.err(
                    "algorithm.beta",
                    format!(
                        "has {} coefficients, expected the order {order} (β_1..β_n)",
                        b.len()
                    ),
                ));
            }
            // β_l is the coefficient of s^{n−l}: constant term last
            HurwitzPolynomial::new(b.iter().rev().copied().collect())
                .map_err(|e| cx.caused("algorithm.beta", e))?
        }
        None => HurwitzPolynomial::binomial(order, 1.0),
    };
    alg.beta = Some(beta.coefficients().iter().rev().copied().collect());
    Observer::new(alg.eps, mu, beta)
        .map(Some)
        .ok_or_else(|| cx.err("algorithm.mu", "mu and eps must be finite and > 0"))
}
