//! `[network]` and `[controller]` through the CLI: the summary's counters, reproducible
//! trajectories by seed, and the sampled theory in `check`.

use std::path::Path;

mod common;
use common::{nashflow, repo};

/// Example 2 (state law) to t = 30 with messages every 0.05 s, 20 % lost with `seed`, into
/// `out` under `dir`.
fn lossy_run(dir: &Path, out: &str, seed: u64) -> serde_json::Value {
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let loss = format!("network.loss={{ p = 0.2, seed = {seed} }}");
    let o = nashflow(
        &[
            "run",
            scenario.to_str().unwrap(),
            "--set",
            "network.period=0.05",
            "--set",
            &loss,
            "--set",
            "simulation.t_end=30",
            "--no-plots",
            "--out",
            out,
        ],
        dir,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(dir.join(out).join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_the_counters_add_up() {
    let dir = tempfile::tempdir().unwrap();
    let a = lossy_run(dir.path(), "a", 11);
    lossy_run(dir.path(), "b", 11);
    lossy_run(dir.path(), "c", 12);
    let bytes = |name: &str| std::fs::read(dir.path().join(name).join("trajectory.csv")).unwrap();
    assert_eq!(bytes("a"), bytes("b"), "same seed, same trajectory");
    assert_ne!(bytes("a"), bytes("c"), "another seed, another trajectory");
    let net = &a["network"];
    let count = |k: &str| net[k].as_u64().unwrap();
    assert_eq!(
        count("messages_sent"),
        count("delivered") + count("lost") + count("in_flight")
    );
    // 601 sends of 8 links each, a fifth of them lost
    assert_eq!(count("messages_sent"), 601 * 8);
    let lost = count("lost") as f64 / count("messages_sent") as f64;
    assert!((lost - 0.2).abs() < 0.03, "{net}");
    assert!(net["max_age"].as_f64().unwrap() >= 0.05);
    assert!(
        a.get("controller").is_none(),
        "no [controller], no controller key"
    );
    // the resolved scenario carries the section, and reruns as it is
    let resolved = std::fs::read_to_string(dir.path().join("a/scenario.resolved.toml")).unwrap();
    assert!(
        resolved.contains("[network]") && resolved.contains("seed = 11"),
        "{resolved}"
    );
}

#[test]
fn check_reports_the_sampled_theory_and_its_limits() {
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let o = nashflow(
        &[
            "check",
            scenario.to_str().unwrap(),
            "--set",
            "controller.period=0.001",
            "--set",
            "controller.method=euler",
            "--limits",
            "--json",
        ],
        &repo(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = &v["sampled"];
    assert_eq!(s["control_method"], "euler");
    assert_eq!(s["verdict"], "stable");
    let rho = s["spectral_radius"].as_f64().unwrap();
    assert!(rho < 1.0 && rho > 0.99, "{s}");
    // Euler at these gains: the loop must run faster than about 1.5 ms
    let limit = s["max_control_period"].as_f64().unwrap();
    assert!((1e-3..2e-3).contains(&limit), "{s}");
    // without the sections the key is null
    let o = nashflow(&["check", scenario.to_str().unwrap(), "--json"], &repo());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["sampled"].is_null());
}
