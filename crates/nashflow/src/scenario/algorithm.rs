//! `[algorithm]`: the law and its keys.
//!
//! - `state`: the law (s.al) with its gains and k; `output`: the same law fed by the
//!   high-gain observer of (o.al), with μ and β. k and β default to the binomial polynomials
//!   (s+1)^{n−1} and (s+1)^n of the order; the resolved scenario lists them.
//! - any other kind: a law of [`crate::control::registry::LAWS`], which reads its own keys;
//!   a key it does not read is refused as not used by it, and the defaults it takes are
//!   written into the resolved scenario.

use super::ScenarioError;
use super::context::Ctx;
use super::spec::*;
use crate::control::keys::{self, LawKeyError, LawKeys};
use crate::control::registry;
use crate::control::{Gains, HurwitzPolynomial, Law, Observer, StateLaw};
use std::sync::Arc;

/// Keys that only the output law reads, refused with every other law.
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

/// The law of `spec` for dynamics of order `order`; records in `spec` the defaults it took
/// (k of the paper's law, `apply` of a first-order one).
pub(super) fn build_law(
    cx: &Ctx<'_>,
    spec: &mut ScenarioFile,
    order: usize,
) -> Result<Arc<dyn Law>, ScenarioError> {
    let kind = spec.algorithm.kind;
    if kind != AlgorithmKind::Output {
        refuse_output_keys(cx, spec)?;
    }
    let alg = &mut spec.algorithm;
    let law = match kind {
        AlgorithmKind::State | AlgorithmKind::Output => Arc::new(paper_law(cx, alg, order)?),
        AlgorithmKind::Registered(name) => registered_law(cx, alg, name, order)?,
    };
    Ok(law)
}

/// (s.al) from α1, α2, α3, ε and k.
fn paper_law(
    cx: &Ctx<'_>,
    alg: &mut AlgorithmSpec,
    order: usize,
) -> Result<StateLaw, ScenarioError> {
    let mut keys = SpecKeys::new(alg);
    let gains = (|| {
        Ok::<_, LawKeyError>(Gains {
            alpha1: keys.gain("alpha1")?,
            alpha2: keys.gain("alpha2")?,
            alpha3: keys.gain("alpha3")?,
            eps: keys.gain("eps")?,
        })
    })()
    .map_err(|e| key_error(cx, e))?;
    if alg.apply.is_some() {
        return Err(cx.err(
            "algorithm.apply",
            format!(
                "not used by kind = \"{}\" (the paper's law drives players of any order itself)",
                alg.kind.name()
            ),
        ));
    }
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
    StateLaw::new(gains, k).map_err(|e| cx.caused(format!("algorithm.{}", e.name), e))
}

/// A law of the registry, from the keys it reads; every other key present is refused.
fn registered_law(
    cx: &Ctx<'_>,
    alg: &mut AlgorithmSpec,
    kind: &'static str,
    order: usize,
) -> Result<Arc<dyn Law>, ScenarioError> {
    let entry = registry::find(kind).expect("a kind parsed from the registry");
    let mut keys = SpecKeys::new(alg);
    let law = (entry.build)(&mut keys, order).map_err(|e| key_error(cx, e))?;
    let (taken, defaults) = (keys.taken, keys.defaults);
    for (key, present) in alg.present() {
        if present && !taken.contains(&key) {
            let reads: Vec<&str> = taken.clone();
            return Err(cx.err(
                format!("algorithm.{key}"),
                format!(
                    "not used by kind = \"{kind}\" (it reads {})",
                    reads.join(", ")
                ),
            ));
        }
    }
    for (key, value) in defaults {
        if key == "apply" {
            alg.apply = Some(value.to_owned());
        }
    }
    Ok(law)
}

fn key_error(cx: &Ctx<'_>, e: LawKeyError) -> ScenarioError {
    cx.err(format!("algorithm.{}", e.key), e.message)
}

/// The `[algorithm]` keys of a scenario as a law reads them, and which it read.
struct SpecKeys<'s> {
    spec: &'s AlgorithmSpec,
    taken: Vec<&'static str>,
    /// Choices left out and taken at their default.
    defaults: Vec<(&'static str, &'static str)>,
}

impl<'s> SpecKeys<'s> {
    fn new(spec: &'s AlgorithmSpec) -> Self {
        SpecKeys {
            spec,
            taken: Vec::new(),
            defaults: Vec::new(),
        }
    }
}

impl LawKeys for SpecKeys<'_> {
    fn gain(&mut self, name: &'static str) -> Result<f64, LawKeyError> {
        self.taken.push(name);
        let value = match name {
            "alpha1" => self.spec.alpha1,
            "alpha2" => self.spec.alpha2,
            "alpha3" => self.spec.alpha3,
            "eps" => self.spec.eps,
            "mu" => self.spec.mu,
            _ => None,
        };
        let kind = self.spec.kind.name();
        let value = value.ok_or_else(|| {
            LawKeyError::new(name, format!("missing: kind = \"{kind}\" needs {name} > 0"))
        })?;
        if !(value.is_finite() && value > 0.0) {
            return Err(LawKeyError::new(
                name,
                format!("gain `{name}` = {value}: must be finite and > 0"),
            ));
        }
        Ok(value)
    }

    fn choice(
        &mut self,
        name: &'static str,
        options: &[&'static str],
        default: &'static str,
    ) -> Result<&'static str, LawKeyError> {
        self.taken.push(name);
        let given = match name {
            "apply" => self.spec.apply.as_deref(),
            _ => None,
        };
        let Some(given) = given else {
            self.defaults.push((name, default));
            return Ok(default);
        };
        keys::pick(name, given, options)
    }
}

impl AlgorithmSpec {
    /// Each key besides `kind`, and whether the scenario gives it.
    fn present(&self) -> [(&'static str, bool); 8] {
        [
            ("apply", self.apply.is_some()),
            ("alpha1", self.alpha1.is_some()),
            ("alpha2", self.alpha2.is_some()),
            ("alpha3", self.alpha3.is_some()),
            ("eps", self.eps.is_some()),
            ("k", self.k.is_some()),
            ("mu", self.mu.is_some()),
            ("beta", self.beta.is_some()),
        ]
    }
}

/// The observer of the output law (`None` for any other); records β in `spec`.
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
    let Some(eps) = alg.eps else {
        return Ok(None); // its law has said that eps is missing
    };
    Observer::new(eps, mu, beta).map(Some).ok_or_else(|| {
        let why = "mu and eps must be finite and > 0, and the powers of eps/mu up to the \
                       order finite and nonzero";
        cx.err("algorithm.mu", why)
    })
}
