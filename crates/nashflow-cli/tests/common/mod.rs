//! Helpers shared by the CLI test files.
#![allow(dead_code)] // each test file uses some of them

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
