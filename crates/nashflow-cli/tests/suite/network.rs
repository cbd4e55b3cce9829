//! `[network]` and `[controller]` through the CLI: the summary's counters, reproducible
//! trajectories by seed, and the sampled theory in `check`.

use std::path::Path;

use crate::common::{nashflow, repo};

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

/// A switching schedule whose second graph is generated: the resolved scenario lists its
/// edges (and reruns to the same bytes), the figures are drawn with the switches marked, and
/// `check --json` reports each graph of the schedule.
#[test]
fn a_schedule_resolves_to_its_edges_and_check_reports_each_graph() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let sets = [
        r#"graph.edges=["1->2", "3->4", "5->6", "1->5"]"#,
        "network.period=0.05",
        "network.schedule_period=1.0",
        r#"network.schedule=[{ at = 0.5, generator = { kind = "ring", chords = 2, seed = 3 } }]"#,
        "simulation.t_end=5",
    ];
    let mut args = vec!["run", scenario.to_str().unwrap(), "--out", "a"];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let o = nashflow(&args, dir.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resolved = std::fs::read_to_string(dir.path().join("a/scenario.resolved.toml")).unwrap();
    let table: toml::Table = resolved.parse().unwrap();
    let entry = &table["network"]["schedule"][0];
    assert!(entry.get("generator").is_none(), "{resolved}");
    assert_eq!(
        entry["edges"].as_array().unwrap().len(),
        6 + 2,
        "{resolved}"
    );
    assert!(dir.path().join("a/convergence.svg").exists());
    let svg = std::fs::read_to_string(dir.path().join("a/convergence.svg")).unwrap();
    assert!(
        svg.contains("topology switch"),
        "the switches are in the legend"
    );
    let rerun = nashflow(
        &[
            "run",
            "a/scenario.resolved.toml",
            "--out",
            "b",
            "--no-plots",
        ],
        dir.path(),
    );
    assert!(
        rerun.status.success(),
        "{}",
        String::from_utf8_lossy(&rerun.stderr)
    );
    let bytes = |name: &str| std::fs::read(dir.path().join(name).join("trajectory.csv")).unwrap();
    assert_eq!(bytes("a"), bytes("b"));
    let mut args = vec!["check", scenario.to_str().unwrap(), "--json"];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let o = nashflow(&args, dir.path());
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let frozen = report["sampled"]["schedule"].as_array().unwrap();
    assert_eq!(frozen.len(), 2);
    assert_eq!(frozen[0]["strongly_connected"], false);
    assert_eq!(frozen[1]["strongly_connected"], true, "a ring is");
    assert_eq!(report["strongly_connected"], true, "the union is");
}

#[test]
fn a_run_that_stops_between_samples_measures_ages_to_where_it_got() {
    // three grid points (0, 10, 20) and a step cap near t = 14: the ages were once integrated
    // back to the last grid point, giving a mean age far above the largest
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/ring-10-state.toml");
    let sets = [
        "network.period=0.05",
        "simulation.max_steps=300",
        "simulation.samples=3",
    ];
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--no-plots",
        "--out",
        "o",
    ];
    args.extend(sets.iter().flat_map(|s| ["--set", s]));
    let o = nashflow(&args, dir.path());
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(dir.path().join("o/summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["stop_kind"], "step_limit");
    let net = &summary["network"];
    let (mean, max) = (
        net["mean_age"].as_f64().unwrap(),
        net["max_age"].as_f64().unwrap(),
    );
    // messages every 0.05 s, no delay: ages run from 0 to one period
    assert!(mean > 0.0 && mean <= max && max <= 0.05 + 1e-9, "{net}");
}

#[test]
fn a_sampled_theory_it_cannot_evaluate_says_why_and_prints_no_nan() {
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let scenario = scenario.to_str().unwrap();
    // a delay of 50 message periods (too many messages in memory), a period whose
    // exponential overflows
    for (sets, why) in [
        (
            ["network.period=0.05", "network.delay=2.5"],
            "50 message periods",
        ),
        (["network.period=1e308", "network.delay=0"], "not finite"),
    ] {
        let mut args = vec!["check", scenario];
        args.extend(sets.iter().flat_map(|s| ["--set", *s]));
        let text = nashflow(&args, &repo());
        let out = String::from_utf8_lossy(&text.stdout);
        assert!(!out.contains("NaN") && out.contains(why), "{out}");
        args.push("--json");
        let json = nashflow(&args, &repo());
        let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
        let sampled = &v["sampled"];
        assert_eq!(sampled["verdict"], "unknown", "{sampled}");
        assert!(sampled["spectral_radius"].is_null(), "{sampled}");
        let notes = sampled["notes"].as_array().unwrap();
        assert!(
            notes
                .iter()
                .any(|n| n.as_str().unwrap().starts_with("not evaluated: ")),
            "{sampled}"
        );
    }
}
