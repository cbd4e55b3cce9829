//! Helpers shared by the CLI test files.

use std::process::{Child, Command, Output};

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
