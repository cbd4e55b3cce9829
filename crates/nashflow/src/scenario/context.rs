//! The context of validation: the file named in messages, and the checks every section uses.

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
