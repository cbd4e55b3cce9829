//! Helpers shared by the CLI test files.
#![allow(dead_code)] // not every helper is used

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};

/// The repository's root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs the `nashflow` binary with `args` in `cwd`.
pub fn nashflow(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("binary runs")
}

/// Sends SIGINT to `child` (as Ctrl-C would), waits for it and returns its output after
/// checking that it exited with 130 (the interrupted-run code).
pub fn interrupt(child: Child) -> Output {
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// `--set` before each of `keys`.
pub fn set(keys: &[&str]) -> Vec<String> {
    keys.iter()
        .flat_map(|s| ["--set".to_owned(), (*s).to_owned()])
        .collect()
}

/// `verb scenario --set … --no-plots --out out` in `dir`, which must succeed.
pub fn ran(verb: &str, scenario: &str, sets: &[String], dir: &Path, out: &str) {
    let scenario = repo().join(scenario);
    let mut args = vec![verb, scenario.to_str().unwrap()];
    args.extend(sets.iter().map(String::as_str));
    args.extend(["--no-plots", "--out", out]);
    let o = nashflow(&args, dir);
    assert!(
        o.status.success(),
        "{verb}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

pub fn json(dir: &Path, out: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join(out).join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The rows of `trajectory.csv` in `dir/out`, header skipped.
pub fn trajectory(dir: &Path, out: &str) -> Vec<Vec<f64>> {
    std::fs::read_to_string(dir.join(out).join("trajectory.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}
