//! What the benches share.

use nashflow::scenario::Problem;
use std::path::PathBuf;

/// The scenario at `file` (relative to the repository) with `sets` applied.
pub fn load(file: &str, sets: &[&str]) -> Problem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(file);
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Problem::load(&path, &sets).unwrap()
}
