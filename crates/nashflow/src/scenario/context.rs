//! The context of validation: the file named in messages, the checks every section uses, and
//! the collector that gathers every error of a scenario so they are reported at once.

use super::ScenarioError;
use std::path::Path;

/// Where errors are reported.
pub(super) struct Ctx<'a> {
    /// The scenario file.
    pub(super) file: &'a Path,
}

impl Ctx<'_> {
    pub(super) fn err(&self, key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            message: message.into(),
            cause: None,
        }
    }

    /// An error at `key` caused by a typed error of a lower layer, kept whole as the cause.
    pub(super) fn caused(
        &self,
        key: impl Into<String>,
        cause: impl Into<crate::Error>,
    ) -> ScenarioError {
        let cause = cause.into();
        ScenarioError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            message: cause.to_string(),
            cause: Some(Box::new(cause)),
        }
    }

    /// A count that must be in `lo..=hi`.
    pub(super) fn count(
        &self,
        key: &str,
        value: i64,
        lo: i64,
        hi: i64,
    ) -> Result<usize, ScenarioError> {
        if value < lo || value > hi {
            return Err(self.err(
                key,
                format!("{value} is out of range: must be between {lo} and {hi}"),
            ));
        }
        Ok(value as usize)
    }

    /// An N × m table of rows.
    pub(super) fn rows(
        &self,
        key: &str,
        rows: &[Vec<f64>],
        n: usize,
        m: usize,
    ) -> Result<Vec<f64>, ScenarioError> {
        if rows.len() != n {
            return Err(self.err(
                key,
                format!("has {} rows, expected {n} (one per player)", rows.len()),
            ));
        }
        for (i, r) in rows.iter().enumerate() {
            if r.len() != m {
                return Err(self.err(
                    format!("{key}[{}]", i + 1),
                    format!(
                        "has {} values, expected {m} (the decision dimension)",
                        r.len()
                    ),
                ));
            }
        }
        Ok(rows.concat())
    }
}

/// Every error found while validating, in the order found. Formula diagnostics are merged
/// into one [`ScenarioError::Formula`] (they share the scenario text they point into).
#[derive(Default)]
pub(super) struct Collector {
    errors: Vec<ScenarioError>,
}

impl Collector {
    /// Records `error`.
    pub(super) fn push(&mut self, error: ScenarioError) {
        match error {
            ScenarioError::Several(list) => list.into_iter().for_each(|e| self.push(e)),
            ScenarioError::Formula {
                origin,
                diagnostics,
            } => {
                let earlier = self.errors.iter_mut().find_map(|e| match e {
                    ScenarioError::Formula { diagnostics, .. } => Some(diagnostics),
                    _ => None,
                });
                match earlier {
                    Some(earlier) => earlier.extend(diagnostics),
                    None => self.errors.push(ScenarioError::Formula {
                        origin,
                        diagnostics,
                    }),
                }
            }
            other => self.errors.push(other),
        }
    }

    /// The value of `result`, or `None` with its error recorded.
    pub(super) fn take<T>(&mut self, result: Result<T, ScenarioError>) -> Option<T> {
        result.map_err(|e| self.push(e)).ok()
    }

    /// The errors recorded as one: the error itself when there is one.
    pub(super) fn into_error(mut self) -> ScenarioError {
        match self.errors.len() {
            1 => self.errors.pop().expect("one error"),
            _ => ScenarioError::Several(self.errors),
        }
    }

    /// `Ok` when nothing was recorded.
    pub(super) fn finish(self) -> Result<(), ScenarioError> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(self.into_error())
        }
    }
}
