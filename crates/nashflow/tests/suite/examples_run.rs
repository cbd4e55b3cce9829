//! The Rust-API example runs and converges, as part of the test suite: `cargo test` builds
//! the example beside the test binary (so it is compiled once, not again inside this one),
//! and this runs it and reads the relative distance it prints.

use std::path::PathBuf;
use std::process::Command;

/// `examples/NAME`, built by `cargo test` in the folder above this test binary's.
fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let path = exe
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("examples")
        .join(name);
    assert!(
        path.exists(),
        "{} is built by `cargo test` (or `cargo build --examples -p nashflow`)",
        path.display()
    );
    path
}

#[test]
fn custom_game_example_runs() {
    let o = Command::new(example("custom_game")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).unwrap();
    let rel: f64 = stdout
        .split("relative distance ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no relative distance in {stdout}"));
    assert!(rel < 1e-6, "relative distance {rel} at t_end: {stdout}");
}
