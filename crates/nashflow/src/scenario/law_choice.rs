//! One scenario under another law: `nashflow compare --laws state,consensus-gradient:cascade`.
//!
//! A [`LawChoice`] is a kind (`algorithm.kind`) and, for a first-order law, how it drives the
//! players (`algorithm.apply`), written `KIND[:APPLY]`. Rewriting a scenario for it sets both
//! and leaves out every key of `[algorithm]` the law does not read, so the keys the scenario
//! gives for one law (the paper's α2, its k, the observer's μ) do not stop another from
//! running; `initial.y` (the law's own states) and `initial.observer` are kept only for the
//! file's own law and the output law, `initial.estimates` only for laws that keep estimates
//! (not the full-information reference). The keys a law of the registry reads are found by
//! building it once on placeholder values, so they are its own, never a copy kept here.

use super::spec::AlgorithmKind;
use crate::control::EstimatorKind;
use crate::control::keys::{self, LawKeyError, LawKeys};
use crate::control::registry;

/// A law to run a scenario under: its kind and, for a first-order law, its application.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LawChoice {
    /// `algorithm.kind`.
    pub kind: AlgorithmKind,
    /// `algorithm.apply`, when given.
    pub apply: Option<String>,
}

impl LawChoice {
    /// `KIND` or `KIND:APPLY`, e.g. `consensus-gradient:cascade`.
    ///
    /// # Errors
    /// An unknown kind, or an application given to a law that takes none.
    pub fn parse(text: &str) -> Result<LawChoice, String> {
        let (kind, apply) = match text.split_once(':') {
            Some((k, a)) => (k, Some(a.trim().to_owned())),
            None => (text, None),
        };
        let kind = AlgorithmKind::try_from(kind.trim().to_owned())?;
        if apply.is_some() && !matches!(kind, AlgorithmKind::Registered(_)) {
            return Err(format!(
                "`{text}`: the paper's law `{}` takes no application",
                kind.name()
            ));
        }
        Ok(LawChoice { kind, apply })
    }

    /// How tables and figures name it: `KIND` or `KIND:APPLY`.
    pub fn label(&self) -> String {
        match &self.apply {
            Some(a) => format!("{}:{a}", self.kind.name()),
            None => self.kind.name().to_owned(),
        }
    }

    /// The keys of `[algorithm]` besides `kind` that the law reads, and whether it keeps
    /// estimates.
    fn reads(&self) -> (Vec<&'static str>, bool) {
        match self.kind {
            AlgorithmKind::State => (vec!["alpha1", "alpha2", "alpha3", "eps", "k"], true),
            AlgorithmKind::Output => (
                vec!["alpha1", "alpha2", "alpha3", "eps", "k", "mu", "beta"],
                true,
            ),
            AlgorithmKind::Registered(kind) => {
                let entry = registry::find(kind).expect("a kind parsed from the registry");
                let mut keys = Placeholder {
                    apply: self.apply.clone(),
                    taken: Vec::new(),
                };
                // built once for its keys; orders 2 and up take every application
                let law = (entry.build)(&mut keys, 2);
                let estimates =
                    law.map_or(true, |l| l.estimator() != EstimatorKind::FullInformation);
                (keys.taken, estimates)
            }
        }
    }

    /// `table` (a scenario after its overrides) rewritten for this law.
    pub(super) fn rewrite(&self, table: &mut toml::Table) {
        let (reads, estimates) = self.reads();
        let own_law = table
            .get("algorithm")
            .and_then(|a| a.get("kind"))
            .and_then(toml::Value::as_str)
            == Some(self.kind.name());
        if let Some(toml::Value::Table(alg)) = table.get_mut("algorithm") {
            alg.retain(|key, _| reads.contains(&key));
            alg.insert("kind".into(), self.kind.name().into());
            if let Some(apply) = &self.apply {
                alg.insert("apply".into(), apply.clone().into());
            }
        }
        if let Some(toml::Value::Table(initial)) = table.get_mut("initial") {
            if !own_law {
                initial.remove("y");
            }
            if self.kind != AlgorithmKind::Output {
                initial.remove("observer");
            }
            if !estimates {
                initial.remove("estimates");
            }
        }
    }
}

/// Keys answered with placeholders, recording which a law reads.
struct Placeholder {
    apply: Option<String>,
    taken: Vec<&'static str>,
}

impl LawKeys for Placeholder {
    fn gain(&mut self, name: &'static str) -> Result<f64, LawKeyError> {
        self.taken.push(name);
        Ok(1.0)
    }

    fn choice(
        &mut self,
        name: &'static str,
        options: &[&'static str],
        default: &'static str,
    ) -> Result<&'static str, LawKeyError> {
        self.taken.push(name);
        let given = if name == "apply" {
            self.apply.as_deref()
        } else {
            None
        };
        // an application the law does not know is its own error when it is built for real
        Ok(given
            .and_then(|g| keys::pick(name, g, options).ok())
            .unwrap_or(default))
    }
}

/// Refuses one law asked for twice in a comparison, under any spelling: `laws[i]` as given
/// (`state`, ` state`, `consensus-gradient` and its default application spelt out) and
/// `labels[i]`, the law the scenario resolved it to ([`super::Problem::law_label`]).
///
/// # Errors
/// The first two spellings of one law, and the law.
pub fn distinct_laws(laws: &[impl AsRef<str>], labels: &[String]) -> Result<(), String> {
    for (j, label) in labels.iter().enumerate() {
        if let Some(i) = labels[..j].iter().position(|l| l == label) {
            return Err(format!(
                "`{}` and `{}` are one law ({label}): give each law once",
                laws[i].as_ref(),
                laws[j].as_ref()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_law_keeps_only_its_own_keys() {
        let mut table: toml::Table = toml::from_str(
            "[algorithm]\nkind = \"state\"\nalpha1 = 1.0\nalpha2 = 2.0\nalpha3 = 3.0\neps = 4.0\nk = [1.0]\n\
             [initial]\nx = [[0.0]]\ny = [[0.0]]\n",
        )
        .unwrap();
        let direct = LawChoice::parse("consensus-gradient").unwrap();
        let mut t = table.clone();
        direct.rewrite(&mut t);
        let keys: Vec<&str> = t["algorithm"]
            .as_table()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        assert_eq!(keys, ["alpha1", "alpha3", "kind"]);
        assert!(t["initial"].get("y").is_none());
        let cascade = LawChoice::parse("consensus-gradient:cascade").unwrap();
        cascade.rewrite(&mut table);
        let alg = table["algorithm"].as_table().unwrap();
        assert_eq!(alg["apply"].as_str(), Some("cascade"));
        assert_eq!(alg["eps"].as_float(), Some(4.0));
        assert!(alg.get("alpha2").is_none() && alg.get("k").is_none());
        assert!(LawChoice::parse("state:cascade").is_err());
        assert!(LawChoice::parse("gradient-descent").is_err());
        assert_eq!(cascade.label(), "consensus-gradient:cascade");
    }
}
