//! How a law reads its keys of `[algorithm]` ([`LawKeys`]), and what a law's entry in the
//! registry ([`super::registry::LAWS`]) is ([`LawEntry`]).

use super::law::Law;
use std::sync::Arc;

/// The `[algorithm]` keys as a law reads them; whatever it does not read is refused by the
/// reader as not used by that law.
pub trait LawKeys {
    /// A gain the law needs (`alpha1`, …): present, finite and > 0.
    ///
    /// # Errors
    /// The key named, missing or out of range.
    fn gain(&mut self, name: &'static str) -> Result<f64, LawKeyError>;

    /// One of `options` (`default` when absent).
    ///
    /// # Errors
    /// The key named, with the options, for any other value.
    fn choice(
        &mut self,
        name: &'static str,
        options: &[&'static str],
        default: &'static str,
    ) -> Result<&'static str, LawKeyError>;
}

/// A key of `[algorithm]` a law cannot take, named (without the section).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct LawKeyError {
    /// The key, e.g. `alpha1`.
    pub key: &'static str,
    /// What is wrong with it.
    pub message: String,
}

impl LawKeyError {
    /// `key` with what is wrong.
    pub fn new(key: &'static str, message: impl Into<String>) -> Self {
        LawKeyError {
            key,
            message: message.into(),
        }
    }
}

/// The option of `options` that `given` names, as a `choice` of [`LawKeys`] takes it.
///
/// # Errors
/// `name` with the options, for any other value.
pub fn pick(
    name: &'static str,
    given: &str,
    options: &[&'static str],
) -> Result<&'static str, LawKeyError> {
    options
        .iter()
        .copied()
        .find(|o| *o == given)
        .ok_or_else(|| {
            let options: Vec<String> = options.iter().map(|o| format!("\"{o}\"")).collect();
            LawKeyError::new(
                name,
                format!("\"{given}\": expected one of {}", options.join(", ")),
            )
        })
}

/// A law as scenario files name it.
#[derive(Clone, Copy, Debug)]
pub struct LawEntry {
    /// Its `algorithm.kind`.
    pub kind: &'static str,
    /// Builds it for players of the given order from its keys.
    pub build: BuildLaw,
}

/// How an entry builds its law for players of the given order from its keys.
pub type BuildLaw = fn(&mut dyn LawKeys, usize) -> Result<Arc<dyn Law>, LawKeyError>;
