//! The `nashflow` binary end to end: outputs, exit codes and bad-input messages.

use std::path::Path;
use std::process::{Command, Output};

use crate::common::{nashflow, repo};

fn example2() -> String {
    std::fs::read_to_string(repo().join("scenarios/paper-example2-state.toml")).unwrap()
}

/// Writes `text` as a scenario in a fresh temp dir and runs `run` on it.
fn run_text(text: &str, extra: &[&str]) -> (Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let mut args = vec!["run", "s.toml", "--out", "out"];
    args.extend_from_slice(extra);
    (nashflow(&args, dir.path()), dir)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn readme_commands_are_the_ones_tested() {
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    assert!(readme.contains(
        "cargo run --release -p nashflow-cli -- run scenarios/paper-example2-state.toml"
    ));
    assert!(readme.contains("cargo test --workspace --release"));
    let ci = std::fs::read_to_string(repo().join(".ci/run")).unwrap();
    assert!(ci.contains("cargo test --workspace --release"));
}

#[test]
fn run_writes_the_output_folder_of_the_contract() {
    // the README's first command, run from the repository root with the default output folder
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("scenarios")).unwrap();
    std::fs::write(
        dir.path().join("scenarios/paper-example2-state.toml"),
        example2(),
    )
    .unwrap();
    let o = nashflow(&["run", "scenarios/paper-example2-state.toml"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("out/paper-example2-state");
    // the folder holds exactly the files of the contract (names spelled out, not derived)
    let mut files: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            ".nashflow-run",
            "convergence.png",
            "convergence.svg",
            "decisions.png",
            "decisions.svg",
            "scenario.resolved.toml",
            "summary.json",
            "trajectory.csv"
        ],
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "algorithm",
        "players",
        "dim",
        "order",
        "t_end",
        "equilibrium",
        "initial_distance",
        "final",
        "converged",
        "settling_time",
        "convergence_rate",
        "solver",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    for key in ["t", "x", "distance", "relative_distance", "estimate_error"] {
        assert!(summary["final"].get(key).is_some(), "final lacks {key}");
    }
    for key in [
        "method",
        "steps",
        "rejected_steps",
        "rhs_evaluations",
        "jacobian_evaluations",
        "wall_seconds",
    ] {
        assert!(summary["solver"].get(key).is_some(), "solver lacks {key}");
    }
    assert_eq!(summary["converged"], true);
    assert!(summary["final"]["relative_distance"].as_f64().unwrap() <= 1e-6);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,x_1_1,x_2_1,x_3_1,x_4_1,x_5_1,x_6_1,distance,estimate_error"
    );
    assert_eq!(lines.count(), 2001);
    // the resolved scenario reruns as is and gives the same answer
    let resolved = std::fs::read_to_string(out.join("scenario.resolved.toml")).unwrap();
    assert!(
        resolved.contains("k = [1.0, 3.0, 3.0]") && resolved.contains("solver = \"bdf\""),
        "{resolved}"
    );
    let (o2, d2) = run_text(&resolved, &[]);
    assert!(o2.status.success(), "{}", stderr(&o2));
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d2.path().join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(again["final"]["x"], summary["final"]["x"]);
    // the README's first command a second time: the folder is nashflow's, so it is replaced
    let inode = |p: &Path| std::os::unix::fs::MetadataExt::ino(&std::fs::metadata(p).unwrap());
    let first = inode(&out.join("summary.json"));
    let o = nashflow(&["run", "scenarios/paper-example2-state.toml"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_ne!(inode(&out.join("summary.json")), first, "not rewritten");
    let marker: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(".nashflow-run")).unwrap()).unwrap();
    assert_eq!(marker["complete"], true);
    assert_eq!(marker["files"].as_array().unwrap().len(), 7, "{marker}");
    // nothing of the machinery is left beside the folder
    let beside: Vec<String> = std::fs::read_dir(dir.path().join("out"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(beside, ["paper-example2-state"]);
}

#[test]
fn equilibrium_and_examples() {
    let o = nashflow(
        &[
            "equilibrium",
            "scenarios/paper-example2-state.toml",
            "--json",
        ],
        &repo(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["residual"].as_f64().unwrap() < 1e-10);
    let o = nashflow(&["examples"], &repo());
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for entry in std::fs::read_dir(repo().join("scenarios")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        assert!(text.contains(&name), "examples does not list {name}");
    }
}

#[test]
fn every_shipped_scenario_parses_and_runs() {
    // what each shipped scenario must show: converged, settling time (to two sample steps)
    // and fitted rate (to 5 %); ring-10 is a benchmark horizon that stops before it settles
    let expected: [(&str, bool, Option<f64>, f64); 6] = [
        ("formula-quartic-n3", true, Some(126.5), 0.020329),
        ("paper-example1-output", true, Some(28.7), 0.22725),
        ("paper-example1-state", true, Some(29.5), 0.21129),
        ("paper-example2-output", true, Some(237.0), 0.021278),
        ("paper-example2-state", true, Some(237.0), 0.021267),
        ("ring-10-state", false, None, 0.19421),
    ];
    let mut seen = Vec::new();
    for entry in std::fs::read_dir(repo().join("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_str().unwrap().to_owned();
        let text = std::fs::read_to_string(&path).unwrap();
        let (o, d) = run_text(&text, &["--no-plots"]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let s = summary_of(d.path());
        let &(_, converged, settling, rate) = expected
            .iter()
            .find(|e| e.0 == name)
            .unwrap_or_else(|| panic!("{name}: add its expected values here"));
        let step = s["t_end"].as_f64().unwrap() / (csv_rows(d.path()) - 1) as f64;
        assert_eq!(s["stop_kind"], "finished", "{name}");
        assert_eq!(s["converged"], converged, "{name}");
        let rel = s["final"]["relative_distance"].as_f64().unwrap();
        assert!(rel < if converged { 1e-6 } else { 1e-1 }, "{name}: {rel}");
        match (settling, s["settling_time"].as_f64()) {
            (Some(want), Some(got)) => {
                assert!(
                    (got - want).abs() <= 2.0 * step,
                    "{name}: settled at {got}, not {want}"
                )
            }
            (None, None) => {}
            (want, got) => panic!("{name}: settling {got:?}, expected {want:?}"),
        }
        let got = s["convergence_rate"].as_f64().unwrap();
        assert!(
            (got - rate).abs() <= 0.05 * rate,
            "{name}: rate {got}, expected {rate}"
        );
        seen.push(name);
    }
    assert_eq!(seen.len(), expected.len(), "{seen:?}");
}

/// Each bad input exits 2 and names the key or the players.
#[test]
fn bad_input_exits_2_and_says_where() {
    let base = example2();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "graph is not strongly connected",
            base.replace(r#""6->1", "#, ""),
            vec!["not strongly connected", "cannot be reached"],
        ),
        (
            "self-loop",
            base.replace(r#""1->5""#, r#""5->5""#),
            vec!["graph.edges", "self-loop at player 5"],
        ),
        (
            "unknown key",
            base.replace("eps = 20.0", "eps = 20.0\nepsilon = 1.0"),
            vec!["epsilon", "line"],
        ),
        (
            "wrong-length initial vector",
            base.replace("[160.0], [90.0]]", "[160.0]]"),
            vec!["initial.x", "5 rows, expected 6"],
        ),
        (
            "non-Hurwitz k",
            base.replace("eps = 20.0", "eps = 20.0\nk = [1.0, -3.0, 3.0]"),
            vec!["algorithm.k", "not Hurwitz", "roots"],
        ),
        (
            "NaN in a parameter",
            base.replace("0.27, 0.15", "nan, 0.15"),
            vec!["game.cost.c[1]", "finite"],
        ),
        (
            "player out of range",
            base.replace(r#""4->2""#, r#""4->9""#),
            vec!["graph.edges[8]", "player 9"],
        ),
        (
            "negative gain",
            base.replace("alpha2 = 400.0", "alpha2 = -4.0"),
            vec!["algorithm.alpha2"],
        ),
        (
            "bad solver",
            base.replace(r#"solver = "auto""#, r#"solver = "rk4""#),
            vec!["simulation.solver", "rk4"],
        ),
    ];
    for (what, text, needles) in cases {
        let (o, _d) = run_text(&text, &[]);
        let err = stderr(&o);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{what}: exit {:?}, stderr {err}",
            o.status.code()
        );
        assert!(
            err.contains("s.toml"),
            "{what}: message does not name the file: {err}"
        );
        for n in needles {
            assert!(err.contains(n), "{what}: message lacks {n:?}: {err}");
        }
    }
    // a bad --set names the override
    let (o, _d) = run_text(&base, &["--set", "algorithm.k=[1.0, 2.0]"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("algorithm.k"), "{}", stderr(&o));
    let (o, _d) = run_text(&base, &["--set", "noequals"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("KEY=VALUE"), "{}", stderr(&o));
    // text after the value was once dropped silently; a 20 000-part key overflowed the stack
    let deep = format!("{}=1", vec!["a"; 20_000].join("."));
    for (set, needle) in [
        ("algorithm.alpha1=5\nalpha2=999", "one line"),
        ("algorithm.alpha1=5 alpha2 = 9", "alpha1"),
        (deep.as_str(), "parts"),
    ] {
        let (o, _d) = run_text(&base, &["--set", set]);
        assert_eq!(o.status.code(), Some(2), "{set:.40}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{set:.40}: {}", stderr(&o));
    }
}

#[test]
fn a_failed_run_exits_1_and_keeps_its_partial_results() {
    // a step cap far too small: the solver stops early with a reason
    let (o, d) = run_text(&example2(), &["--set", "simulation.max_steps=50"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("stopped early"), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["converged"], false);
    assert_eq!(summary["stop_kind"], "step_limit");
    assert!(
        summary["stop_reason"]
            .as_str()
            .unwrap()
            .contains("cap of 50 steps")
    );
    let csv = std::fs::read_to_string(d.path().join("out/trajectory.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert!((1..2001).contains(&rows), "{rows} rows");
    // the cap counts every integration of a run whose players are integrated one by one: a
    // digital controller's (over 100 000 steps uncapped) and players apart (drawn phases)
    for sets in [
        &["controller.period=1e-4", "controller.method=\"euler\""][..],
        &[
            "network.period=0.01",
            "network.phase={uniform=[0,0.01],seed=1}",
        ][..],
    ] {
        let mut args = vec!["--set", "simulation.max_steps=1000"];
        args.extend(sets.iter().flat_map(|s| ["--set", s]));
        let (o, d) = run_text(&example2(), &args);
        assert_eq!(o.status.code(), Some(1), "{sets:?}: {}", stderr(&o));
        let summary = summary_of(d.path());
        assert_eq!(summary["stop_kind"], "step_limit", "{sets:?}");
        let steps = summary["solver"]["steps"].as_u64().unwrap();
        // checked at every event: at most one period's steps of every player beyond the cap
        assert!((1000..1100).contains(&steps), "{sets:?}: {steps} steps");
    }
}

/// Where `check` puts a baseline's spectral abscissa above 0 the run diverges: exit 1,
/// `stop_kind = "diverged"`, and what it computed kept. Gradient play applied directly to
/// Example 2's fourth-order players (+3.46/s): the full-information reference, which every
/// output marks as not distributed.
#[test]
fn a_diverging_baseline_exits_1_and_keeps_what_it_computed() {
    let text = example2().replace(
        "kind = \"state\"\nalpha1 = 500.0\nalpha2 = 400.0\nalpha3 = 400.0\neps = 20.0",
        "kind = \"gradient-play\"\nalpha1 = 500.0",
    );
    assert!(
        text.contains("gradient-play"),
        "the scenario's [algorithm] changed"
    );
    let (o, d) = run_text(&text, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let summary = summary_of(d.path());
    assert_eq!(summary["stop_kind"], "diverged", "{summary}");
    assert_eq!(summary["distributed"], false);
    assert_eq!(summary["algorithm"], "gradient-play");
    let rows = csv_rows(d.path());
    assert!((2..2001).contains(&rows), "{rows} rows kept");
    let said = format!("{}{}", stderr(&o), String::from_utf8_lossy(&o.stdout));
    assert!(said.contains("not distributed"), "{said}");
    let o = nashflow(&["check", "s.toml", "--json"], d.path());
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["distributed"], false);
    assert!(
        report["spectral_abscissa"].as_f64().unwrap() > 3.0,
        "{report}"
    );
}

/// Solid series in an SVG written by plotters: each is one data polyline of width 2 plus one
/// legend sample of width 2.
fn solid_series(svg: &str) -> usize {
    svg.split("<polyline")
        .skip(1)
        .filter(|p| {
            p.split('>')
                .next()
                .unwrap_or("")
                .contains("stroke-width=\"2\"")
        })
        .count()
        / 2
}

fn check_png(path: &Path) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (1000, 700), "{}", path.display());
    // not blank: more than a handful of distinct colours
    let mut colours: Vec<&[u8]> = buf.chunks(3).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 20, "{} looks blank", path.display());
}

fn check_svg(path: &Path) -> String {
    let svg = std::fs::read_to_string(path).unwrap();
    assert!(
        svg.trim_start().starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
        "{}",
        path.display()
    );
    svg
}

#[test]
fn figures_render_with_the_expected_series() {
    let text = std::fs::read_to_string(repo().join("scenarios/paper-example1-state.toml")).unwrap();
    let (o, d) = run_text(&text, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = d.path().join("out");
    // N = 10 players, m = 2
    for (stem, series) in [("decisions", 20), ("paths", 10), ("convergence", 2)] {
        check_png(&out.join(format!("{stem}.png")));
        let svg = check_svg(&out.join(format!("{stem}.svg")));
        assert_eq!(solid_series(&svg), series, "{stem}");
        assert!(
            svg.contains("paper-example1-state (state-based law)"),
            "{stem}: title"
        );
    }
    let svg = check_svg(&out.join("decisions.svg"));
    assert!(
        svg.contains("position p_i (m)") && svg.contains("time (s)"),
        "axis labels"
    );
    assert!(svg.contains("Nash equilibrium (dashed)"));
    // m = 1: no paths figure; --no-plots: no figures at all
    let (o, d) = run_text(&example2(), &["--set", "simulation.t_end=10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(d.path().join("out/decisions.png").exists());
    assert!(!d.path().join("out/paths.png").exists());
    let (o, d) = run_text(&example2(), &["--no-plots", "--set", "simulation.t_end=10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!d.path().join("out/decisions.png").exists());
    assert!(d.path().join("out/summary.json").exists());
}

#[test]
fn compare_overlays_runs_and_tabulates_them() {
    let dir = tempfile::tempdir().unwrap();
    let a = repo().join("scenarios/paper-example2-state.toml");
    let b = repo().join("scenarios/paper-example2-output.toml");
    let o = nashflow(
        &[
            "compare",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            "cmp",
            "--set",
            "simulation.t_end=100",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("paper-example2-state") && table.contains("paper-example2-output"),
        "{table}"
    );
    assert!(
        table.contains("settling") && table.contains("wall"),
        "{table}"
    );
    let out = dir.path().join("cmp");
    check_png(&out.join("compare.png"));
    assert_eq!(solid_series(&check_svg(&out.join("compare.svg"))), 2);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!(json.as_array().unwrap().len(), 2);
    assert_eq!(json[1]["algorithm"], "output");
}

#[test]
fn compare_laws_runs_one_scenario_under_each_law() {
    let dir = tempfile::tempdir().unwrap();
    let a = repo().join("scenarios/paper-example2-state.toml");
    let a = a.to_str().unwrap();
    let o = nashflow(
        &[
            "compare",
            a,
            "--laws",
            "state,consensus-gradient:cascade,consensus-gradient",
            "--out",
            "laws",
            "--set",
            "simulation.t_end=20",
        ],
        dir.path(),
    );
    // a law that diverges is a finding, not a failed comparison
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("laws");
    assert_eq!(solid_series(&check_svg(&out.join("compare.svg"))), 3);
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("laws.json")).unwrap()).unwrap();
    let outcome: Vec<&str> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["outcome"].as_str().unwrap())
        .collect();
    assert_eq!(outcome, ["not settled", "converged", "diverged"]);
    assert_eq!(rows[2]["law"], "consensus-gradient:direct");
    let table = std::fs::read_to_string(out.join("compare.txt")).unwrap();
    assert!(
        table.contains("abscissa") && !table.contains("wrong point"),
        "{table}"
    );
    for (args, message) in [
        (
            vec!["compare", a],
            "two or more scenarios, or one with --laws",
        ),
        (
            vec!["compare", a, a, "--laws", "state"],
            "give one scenario, not 2",
        ),
        (
            vec!["compare", a, "--laws", "state,newton"],
            "unknown variant `newton`",
        ),
        (
            vec!["compare", a, "--laws", "state:cascade"],
            "takes no application",
        ),
        (vec!["compare", a, "--laws", "output"], "algorithm.mu"),
        // one law twice, under any spelling (issue 49, class 18)
        (
            vec!["compare", a, "--laws", "state,state"],
            "--laws: `state` and `state` are one law (state): give each law once",
        ),
        (
            vec![
                "compare",
                a,
                "--laws",
                "consensus-gradient:cascade, consensus-gradient: cascade",
            ],
            "are one law (consensus-gradient:cascade)",
        ),
    ] {
        let o = nashflow(&args, dir.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(message), "{args:?}: {}", stderr(&o));
    }
}

/// `check --json` keeps its shape: a snapshot of the keys, the verdicts and the headline
/// numbers (6 significant digits) for Example 2 with the output law.
#[test]
fn check_run_says_when_its_run_stopped_early() {
    // α1 far above the guideline: the loop diverges within a second
    let args = ["check", "scenarios/paper-example2-state.toml", "--run"];
    let set = ["--set", "algorithm.alpha1=1e7"];
    let text = nashflow(&[&args[..], &set[..]].concat(), &repo());
    let out = String::from_utf8_lossy(&text.stdout);
    assert!(
        out.contains("the run (--run) stopped early: diverged at t = "),
        "{out}"
    );
    let json = nashflow(&[&args[..], &set[..], &["--json"]].concat(), &repo());
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert!(
        v["run_stopped"].as_str().unwrap().starts_with("diverged"),
        "{v}"
    );
    // a run that finishes leaves the key out
    let fine = nashflow(&[&args[..], &["--json"]].concat(), &repo());
    let v: serde_json::Value = serde_json::from_slice(&fine.stdout).unwrap();
    assert!(
        v.get("run_stopped").is_none() && v["measured_rate"].is_number(),
        "{v}"
    );
}

#[test]
fn check_bounds_lemma_m_and_stops_when_told_to() {
    // `check` of the ring scenario with n players
    let ring = |n: usize| -> Vec<String> {
        let mut args = vec!["check".into(), "scenarios/ring-10-state.toml".into()];
        for key in ["graph.nodes", "game.players"] {
            args.extend(["--set".into(), format!("{key}={n}")]);
        }
        args
    };
    // above the players it solves: said, not computed (once minutes)
    let args = ring(nashflow::check::MAX_LEMMA_M_PLAYERS + 1);
    let o = nashflow(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        &repo(),
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        out.contains("[unknown] Lemma lem.M (ii)") && out.contains("not evaluated"),
        "{out}"
    );
    // at the limit it takes seconds: SIGINT ends it at once with exit 130
    let child = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .args(ring(nashflow::check::MAX_LEMMA_M_PLAYERS))
        .current_dir(repo())
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(500));
    let o = crate::common::interrupt(child);
    assert!(stderr(&o).contains("check interrupted"), "{}", stderr(&o));
}

/// `check --limits` on a loop above the size its scans evaluate says so at once (with the
/// size) instead of computing for minutes; the single period map is still evaluated.
#[test]
fn check_limits_are_bounded_by_the_loop_size() {
    // a ring of 17 second-order players: 17·2 + 17 + 17² = 340 states
    let mut args: Vec<String> = [
        "check",
        "scenarios/ring-10-state.toml",
        "--json",
        "--limits",
    ]
    .map(String::from)
    .to_vec();
    for set in [
        "graph.nodes=17",
        "game.players=17",
        "controller.period=0.001",
        "controller.method=\"euler\"",
    ] {
        args.extend(["--set".into(), set.into()]);
    }
    let o = nashflow(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        &repo(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = &v["sampled"];
    assert_eq!(s["verdict"], "stable", "{s}");
    let states = nashflow::check::sampled::MAX_LIMIT_STATES;
    let said = s["notes"].as_array().unwrap().iter().any(|n| {
        let n = n.as_str().unwrap();
        n.contains("limits not searched: 340 states") && n.contains(&states.to_string())
    });
    assert!(said && s.get("limits").is_none(), "{s}");
}

#[test]
fn check_json_is_stable() {
    let o = nashflow(
        &["check", "scenarios/paper-example2-output.toml", "--json"],
        &repo(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let obj = v.as_object().unwrap();
    for key in [
        "strongly_connected",
        "balanced",
        "omega",
        "theta",
        "lemma_m_min_real_eig",
        "rho",
        "rho_hat",
        "guideline",
        "spectral_abscissa",
        "predicted_rate",
        "verdicts",
    ] {
        assert!(obj.contains_key(key), "check --json lacks {key}");
    }
    let sig = |x: &serde_json::Value| {
        x.as_f64()
            .map_or("null".to_string(), |f| format!("{f:.5e}"))
    };
    let mut lines: Vec<String> = obj.keys().map(|k| format!("key {k}")).collect();
    for k in [
        "omega",
        "theta",
        "lemma_m_min_real_eig",
        "spectral_abscissa",
        "predicted_rate",
    ] {
        lines.push(format!("{k} = {}", sig(&v[k])));
    }
    for (k, arr) in [("rho", &v["rho"]), ("rho_hat", &v["rho_hat"])] {
        let vals: Vec<String> = arr.as_array().unwrap().iter().map(sig).collect();
        lines.push(format!("{k} = [{}]", vals.join(", ")));
    }
    for item in v["verdicts"].as_array().unwrap() {
        lines.push(format!(
            "{}: {}",
            item["verdict"].as_str().unwrap(),
            item["item"].as_str().unwrap()
        ));
    }
    insta::assert_snapshot!(lines.join("\n"));
}

#[test]
fn check_reports_a_disconnected_graph_and_tune_writes_a_scenario() {
    let text = example2().replace(r#""6->1", "#, "");
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), &text).unwrap();
    let o = nashflow(&["check", "s.toml"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("[FAILS  ] Assumption 1") && out.contains("cannot be reached"),
        "{out}"
    );
    let o = nashflow(&["tune", "s.toml"], dir.path());
    assert_eq!(
        o.status.code(),
        Some(2),
        "tune refuses a disconnected graph"
    );
    std::fs::write(dir.path().join("ok.toml"), example2()).unwrap();
    let o = nashflow(
        &["tune", "ok.toml", "--budget", "60", "--out", "tuned.toml"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let tuned = std::fs::read_to_string(dir.path().join("tuned.toml")).unwrap();
    assert!(tuned.contains("name = \"paper-example2-state-tuned\""));
    let o = nashflow(&["run", "tuned.toml", "--no-plots"], dir.path());
    assert!(
        o.status.success(),
        "the tuned scenario runs: {}",
        stderr(&o)
    );
    let o = nashflow(&["tune", "ok.toml", "--bound", "eps=5"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("LO:HI"));
}

/// `tune` ranks by the continuous loop's rate, so a scenario with a sampled section is refused,
/// naming the file and the section, before any search (issue 32, item 20).
#[test]
fn tune_refuses_a_sampled_loop_it_cannot_rank() {
    let dir = tempfile::tempdir().unwrap();
    for (section, table) in [
        (
            "controller",
            "[controller]\nperiod = 0.01\nmethod = \"euler\"\n",
        ),
        ("network", "[network]\nperiod = 0.05\n"),
    ] {
        std::fs::write(
            dir.path().join("s.toml"),
            format!("{}\n{table}", example2()),
        )
        .unwrap();
        let o = nashflow(&["tune", "s.toml", "--budget", "5"], dir.path());
        assert_eq!(o.status.code(), Some(2), "{section}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains("s.toml") && err.contains(&format!("[{section}]")),
            "{err}"
        );
        assert!(!dir.path().join("paper-example2-state-tuned.toml").exists());
    }
}

/// Each kind of formula error exits 2 and points at file:line:column with the span underlined.
#[test]
fn formula_diagnostics_point_into_the_file() {
    let base = std::fs::read_to_string(repo().join("scenarios/formula-quartic-n3.toml")).unwrap();
    let cost = r#"cost = "x^4/4 + x^2 + c*x*(sum(j, x_j) - x) + a*x""#;
    assert!(base.contains(cost));
    let line = base.lines().position(|l| l.starts_with("cost = ")).unwrap() + 1;
    let cases: Vec<(&str, String, Vec<String>)> = vec![
        (
            "parse error",
            base.replace(cost, r#"cost = "x^4/4 + * x""#),
            vec![format!("s.toml:{line}:17"), "expected a number".into()],
        ),
        (
            "unknown variable",
            base.replace(cost, r#"cost = "x^2 + q*x""#),
            vec![format!("s.toml:{line}:15"), "unknown name `q`".into()],
        ),
        (
            "unknown function",
            base.replace(cost, r#"cost = "x^2 + erf(x)""#),
            vec![format!("s.toml:{line}:15"), "unknown function `erf`".into()],
        ),
        (
            "wrong arity",
            base.replace(cost, r#"cost = "x^2 + max(x)""#),
            vec![
                format!("s.toml:{line}:15"),
                "`max` takes 2 arguments, got 1".into(),
            ],
        ),
        (
            "per-player array of the wrong length",
            base.replace("a = [1.0, -2.0, 0.5]", "a = [1.0, -2.0]"),
            vec![
                "`game.params.a`".into(),
                "has 2 values, expected one per player (3)".into(),
            ],
        ),
        (
            "NaN at the initial state",
            base.replace(cost, r#"cost = "x^2 + log(x - 5)""#),
            vec![format!("s.toml:{line}:9"), "at the initial state".into()],
        ),
    ];
    for (what, text, needles) in cases {
        let (o, _d) = run_text(&text, &[]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        for n in needles {
            assert!(err.contains(&n), "{what}: lacks {n:?} in\n{err}");
        }
        assert!(
            err.contains('^') || err.contains('┬') || err.contains('─'),
            "{what}: no underline\n{err}"
        );
    }
    // several errors, in the game and in the dynamics, are reported together
    let text = base
        .replace(cost, r#"cost = "x^2 + q*x + erf(x)""#)
        .replace("w = [0.1, 0.2, 0.3]", "w = [0.1]");
    let (o, _d) = run_text(&text, &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("`q`") && err.contains("`erf`") && err.contains("dynamics.unknown.w"),
        "{err}"
    );
}

/// The hostile-input corpus: every file exits with its expected code and message, none
/// panics (exit 101), hangs (60 s) or needs more than 1 GB of address space. The expectation
/// is in the file's first two comment lines.
#[test]
fn bad_scenario_corpus() {
    let dir = repo().join("tests/bad-scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue; // a file a case reads, such as an edge list
        }
        let bytes = std::fs::read(&path).unwrap();
        let head = String::from_utf8_lossy(&bytes);
        let mut lines = head.lines();
        let code: i32 = lines
            .next()
            .unwrap()
            .trim_start_matches("# expect-exit:")
            .trim()
            .parse()
            .unwrap();
        let fragment = lines
            .next()
            .unwrap()
            .trim_start_matches("# expect-message:")
            .trim()
            .to_string();
        let out = tempfile::tempdir().unwrap();
        // under a 1 GB address-space limit: a refusal that allocated first would abort
        let mut child = Command::new("bash")
            .args(["-c", "ulimit -v 1048576 && exec \"$0\" \"$@\""])
            .arg(env!("CARGO_BIN_EXE_nashflow"))
            // so that the limit measures allocations, not per-thread reservations on many cores
            .env("RAYON_NUM_THREADS", "2")
            .env("MALLOC_ARENA_MAX", "2")
            .args(["run", path.to_str().unwrap(), "--no-plots", "--out"])
            .arg(out.path().join("o"))
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // a case that hangs fails here instead of stalling the suite (the files are small:
        // every one finishes or is refused in well under a second)
        let started = std::time::Instant::now();
        while child.try_wait().unwrap().is_none() {
            if started.elapsed() > std::time::Duration::from_secs(60) {
                child.kill().unwrap();
                panic!("{}: still running after 60 s (a hang)", path.display());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let o = child.wait_with_output().unwrap();
        let err = stderr(&o);
        assert_ne!(
            o.status.code(),
            Some(101),
            "{}: panicked\n{err}",
            path.display()
        );
        assert_eq!(
            o.status.code(),
            Some(code),
            "{}: exit {:?}\n{err}",
            path.display(),
            o.status.code()
        );
        assert!(
            err.contains(&fragment),
            "{}: message lacks {fragment:?}\n{err}",
            path.display()
        );
        count += 1;
    }
    assert!(count >= 40, "only {count} bad scenarios");
}

/// Inputs that are not regular files, or too large, are refused before they are read: a
/// device never ends, a FIFO without a writer blocks.
#[test]
fn non_regular_and_oversized_inputs_are_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo.toml");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let big = dir.path().join("big.toml");
    std::fs::write(&big, vec![b' '; 17 << 20]).unwrap();
    let csv = dir.path().join("csv.toml");
    let text = std::fs::read_to_string(repo().join("scenarios/ring-10-state.toml"))
        .unwrap()
        .replace(
            r#"generator = { kind = "ring", chords = 10, seed = 1 }"#,
            r#"generator = { kind = "csv", path = "/dev/zero" }"#,
        );
    std::fs::write(&csv, text).unwrap();
    for (file, says) in [
        (Path::new("/dev/zero"), "not a regular file"),
        (fifo.as_path(), "not a regular file"),
        (big.as_path(), "above the limit"),
        (csv.as_path(), "not a regular file"),
    ] {
        let o = nashflow(&["run", file.to_str().unwrap(), "--no-plots"], dir.path());
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}: {}",
            file.display(),
            stderr(&o)
        );
        assert!(
            stderr(&o).contains(says),
            "{}: {}",
            file.display(),
            stderr(&o)
        );
    }
}

fn summary_of(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap()).unwrap()
}

fn csv_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("out/trajectory.csv"))
        .unwrap()
        .lines()
        .count()
        - 1
}

#[test]
fn divergence_stops_with_a_reason_a_hint_and_partial_files() {
    // ε = 2 makes Example 2's closed loop unstable
    let (o, d) = run_text(&example2(), &["--no-plots", "--set", "algorithm.eps=2"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("diverged at t =") && err.contains("hint:") && err.contains("nashflow check"),
        "{err}"
    );
    let s = summary_of(d.path());
    assert_eq!(s["stop_kind"], "diverged");
    assert_eq!(s["converged"], false);
    let rows = csv_rows(d.path());
    assert!((2..2001).contains(&rows), "{rows} rows kept");
}

#[test]
fn collapsing_step_size_stops_with_its_reason() {
    // a drift that blows up at t = 3: x''' = 1/(3 − t)²
    let text = std::fs::read_to_string(repo().join("scenarios/formula-quartic-n3.toml"))
        .unwrap()
        .replace(
            r#"drift = "-sin(x) + w*x1 - b*x2""#,
            r#"drift = "1/(3 - t)^2""#,
        );
    let (o, d) = run_text(
        &text,
        &["--no-plots", "--set", "simulation.divergence_bound=1e300"],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("step size collapsed"), "{err}");
    let s = summary_of(d.path());
    assert_eq!(s["stop_kind"], "step_size_too_small");
    assert!(s["final"]["t"].as_f64().unwrap() < 3.0);
    assert!(csv_rows(d.path()) >= 2);
}

/// `args` on Example 2 made long (tsit45 to t = 200 000), sent SIGINT after 1.5 s.
fn interrupted_after_1500_ms(args: &[&str], cwd: &Path) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .args(args)
        .args(["--set", "simulation.solver=tsit45"])
        .args(["--set", "simulation.t_end=200000"])
        .args(["--set", "simulation.samples=200001"])
        .current_dir(cwd)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    crate::common::interrupt(child)
}

#[test]
fn sigint_stops_at_the_next_step_keeps_partial_results_and_exits_130() {
    let dir = tempfile::tempdir().unwrap();
    // a long explicit run: Example 2 with tsit45 over a long horizon takes seconds
    std::fs::write(dir.path().join("s.toml"), example2()).unwrap();
    let o = interrupted_after_1500_ms(&["run", "s.toml", "--out", "out", "--no-plots"], dir.path());
    let err = stderr(&o);
    assert!(err.contains("interrupted at t ="), "{err}");
    let s = summary_of(dir.path());
    assert_eq!(s["stop_kind"], "interrupted");
    let rows = csv_rows(dir.path());
    assert!((1..200001).contains(&rows), "{rows} rows");
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    names
}

#[test]
fn a_rerun_replaces_nashflows_own_folder_and_keeps_what_is_not_its_own() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), example2()).unwrap();
    let short = [
        "run",
        "s.toml",
        "--out",
        "out",
        "--set",
        "simulation.t_end=5",
    ];
    assert!(nashflow(&short, dir.path()).status.success());
    let out = dir.path().join("out");
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    // a rerun without figures: the old figures go, the user's note stays
    let t6 = [&short[..4], &["--set", "simulation.t_end=6", "--no-plots"]].concat();
    let o = nashflow(&t6, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        names_in(&out),
        [
            ".nashflow-run",
            "notes.txt",
            "scenario.resolved.toml",
            "summary.json",
            "trajectory.csv"
        ]
    );
    assert_eq!(summary_of(dir.path())["t_end"], 6.0);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    // an interrupted rerun leaves those results whole and puts its own beside them
    let before = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let o = interrupted_after_1500_ms(&short[..4], dir.path());
    assert!(stderr(&o).contains("out.partial"), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("previous results in out are kept"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(out.join("summary.json")).unwrap(),
        before
    );
    let partial: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("out.partial/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(partial["stop_kind"], "interrupted");
    assert_eq!(names_in(dir.path()), ["out", "out.partial", "s.toml"]);
}

#[test]
fn a_foreign_folder_needs_force_and_force_replaces_only_the_runs_files() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), example2()).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("data.csv"), "keep me").unwrap();
    std::fs::write(out.join("summary.json"), "old").unwrap();
    let args = [
        "run",
        "s.toml",
        "--out",
        "out",
        "--no-plots",
        "--set",
        "simulation.t_end=5",
    ];
    let o = nashflow(&args, dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("not written by nashflow: pass --force"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(out.join("summary.json")).unwrap(),
        "old"
    );
    assert_eq!(
        names_in(dir.path()),
        ["out", "s.toml"],
        "nothing left beside it"
    );
    let o = nashflow(&[&args[..], &["--force"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary_of(dir.path())["t_end"], 5.0);
    assert_eq!(
        std::fs::read_to_string(out.join("data.csv")).unwrap(),
        "keep me"
    );
    // the folder is nashflow's now: the next run needs no --force
    assert!(nashflow(&args, dir.path()).status.success());
    assert_eq!(
        std::fs::read_to_string(out.join("data.csv")).unwrap(),
        "keep me"
    );
}

#[test]
fn a_second_writer_of_one_folder_is_refused_naming_the_first() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), example2()).unwrap();
    let long = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .args(["run", "s.toml", "--out", "out", "--no-plots"])
        .args([
            "--set",
            "simulation.solver=tsit45",
            "--set",
            "simulation.t_end=200000",
        ])
        .current_dir(dir.path())
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = long.id().to_string();
    // wait until the first run holds the lock
    let lock = dir.path().join(".out.lock");
    for _ in 0..100 {
        if std::fs::read_to_string(&lock).is_ok_and(|s| s == pid) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    for verb in [
        &["run", "s.toml"][..],
        &["compare", "s.toml", "s.toml"],
        &["sweep", "s.toml", "--grid", "algorithm.eps=2,3"],
    ] {
        let o = nashflow(&[verb, &["--out", "out"]].concat(), dir.path());
        assert_eq!(o.status.code(), Some(2), "{verb:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(&format!(
                "being written by another nashflow run (process {pid})"
            )),
            "{verb:?}: {err}"
        );
    }
    crate::common::interrupt(long);
    assert_eq!(summary_of(dir.path())["stop_kind"], "interrupted");
    assert_eq!(names_in(dir.path()), ["out", "s.toml"]);
    // a writer killed outright leaves its lock and staging folder; the next run clears both
    let mut killed = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .args([
            "run",
            "s.toml",
            "--out",
            "again",
            "--set",
            "simulation.t_end=200000",
        ])
        .args(["--set", "simulation.solver=tsit45"])
        .current_dir(dir.path())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(500));
    killed.kill().unwrap();
    killed.wait().unwrap();
    assert!(
        names_in(dir.path())
            .iter()
            .any(|n| n.starts_with(".again.staging-"))
    );
    let o = nashflow(
        &["run", "s.toml", "--out", "again", "--no-plots"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names_in(dir.path()), ["again", "out", "s.toml"]);
}

#[test]
fn a_non_finite_state_derivative_stops_the_run_naming_the_block() {
    // Q = 1e308·I overflows the gradient at x(0) = 10: the right-hand side is infinite at t = 0
    let text = r#"
[scenario]
name = "overflow"
[graph]
nodes = 2
edges = ["1->2", "2->1"]
[game]
kind = "quadratic"
players = 2
dim = 1
Q = [[[1e308, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]]
q = [[1.0, 0.0], [0.0, 1.0]]
[dynamics]
kind = "integrator"
order = 2
[algorithm]
kind = "state"
alpha1 = 1.0
alpha2 = 1.0
alpha3 = 1.0
eps = 1.0
[initial]
x = [[10.0], [0.0]]
[simulation]
t_end = 1.0
"#;
    let (o, d) = run_text(text, &["--no-plots"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("non-finite") && err.contains("x_1^(1)"),
        "{err}"
    );
    let s = summary_of(d.path());
    assert_eq!(s["stop_kind"], "non_finite");
    assert_eq!(csv_rows(d.path()), 1, "the initial sample is kept");
}

/// A reader that goes away ends the output quietly; a full disk is an error, exit 1. Both
/// once panicked in `println!`.
#[test]
fn a_closed_pipe_is_quiet_and_a_full_disk_fails() {
    let bin = env!("CARGO_BIN_EXE_nashflow");
    // a pipe whose reader is gone before the first write: every write is EPIPE
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let o = Command::new(bin)
        .arg("examples")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
    if Path::new("/dev/full").exists() {
        let o = Command::new("bash")
            .args(["-c", "\"$0\" examples >/dev/full"])
            .arg(bin)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("cannot write to standard output"),
            "{}",
            stderr(&o)
        );
    }
}

/// An output that cannot be used is refused before anything is computed (it once failed
/// after the whole run, exit 1), and `tune --out` overwrites nothing it was not asked to:
/// never its input, never a folder, an existing file only with --force.
#[test]
fn unusable_outputs_are_refused_before_computing() {
    let dir = tempfile::tempdir().unwrap();
    let at = dir.path();
    std::fs::write(at.join("s.toml"), example2()).unwrap();
    std::fs::write(at.join("afile"), "").unwrap();
    std::fs::write(at.join("mine.toml"), "keep").unwrap();
    let long = "x".repeat(300);
    let tune = ["tune", "s.toml", "--budget", "5", "--no-run"];
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["run", "s.toml", "--out", "afile"], "cannot be written"),
        (vec!["run", "s.toml", "--out", &long], "cannot be written"),
        ([&tune[..], &["--out", "s.toml"]].concat(), "input scenario"),
        ([&tune[..], &["--out", "."]].concat(), "is a folder"),
        ([&tune[..], &["--out", "mine.toml"]].concat(), "--force"),
    ];
    for (args, says) in cases {
        // exit 2, not the 1 of a run that computed and then could not write
        let o = nashflow(&args, at);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
    assert_eq!(
        std::fs::read_to_string(at.join("mine.toml")).unwrap(),
        "keep"
    );
    assert_eq!(
        std::fs::read_to_string(at.join("s.toml")).unwrap(),
        example2()
    );
    let o = nashflow(
        &[&tune[..], &["--out", "mine.toml", "--force"]].concat(),
        at,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        std::fs::read_to_string(at.join("mine.toml"))
            .unwrap()
            .contains("[algorithm]")
    );
    // the default file is nashflow's own: a second tune replaces it
    for _ in 0..2 {
        let o = nashflow(&tune, at);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    // the probe leaves nothing behind
    assert!(!at.join("out/.nashflow-probe").exists());
}

/// An interrupted `compare` exits 130 (it once exited 1) and its table marks the cut run
/// instead of showing it as settled.
#[test]
fn an_interrupted_compare_exits_130_and_says_which_run_was_cut() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), example2()).unwrap();
    let o = interrupted_after_1500_ms(&["compare", "s.toml", "s.toml", "--out", "out"], dir.path());
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let table = std::fs::read_to_string(dir.path().join("out/compare.txt")).unwrap();
    let rows: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{table}");
    for row in rows {
        assert!(row.ends_with("interrupted"), "{table}");
        let settling = row.split_whitespace().nth(3).unwrap();
        assert_eq!(settling, "-", "{table}");
    }
}

/// Our integrators' step floor is relative to the horizon: a run to t = 1e-15 finishes (it
/// once stopped at once with `step_size_too_small` and a hint about stiffness).
#[test]
fn a_tiny_horizon_finishes() {
    for solver in ["dopri5", "bdf_krylov", "tr_bdf2_krylov"] {
        let (o, d) = run_text(
            &example2(),
            &[
                "--no-plots",
                "--set",
                "simulation.t_end=1e-15",
                "--set",
                &format!("simulation.solver={solver}"),
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{solver}: {}", stderr(&o));
        assert_eq!(summary_of(d.path())["stop_kind"], "finished", "{solver}");
    }
}

/// Completions and the man page come from the command definitions: every verb is in them.
#[test]
fn completions_and_man_page_name_every_verb() {
    let dir = tempfile::tempdir().unwrap();
    let verbs = [
        "run",
        "check",
        "tune",
        "sweep",
        "sweep-merge",
        "compare",
        "equilibrium",
    ];
    for shell in ["bash", "zsh", "fish"] {
        let o = nashflow(&["completions", shell], dir.path());
        assert_eq!(o.status.code(), Some(0), "{shell}: {}", stderr(&o));
        let script = String::from_utf8_lossy(&o.stdout);
        for verb in verbs {
            assert!(script.contains(verb), "{shell} lacks {verb}");
        }
        assert!(script.contains("--set"), "{shell} lacks --set");
    }
    let o = nashflow(&["man"], dir.path());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // roff writes a hyphen as `\-`
    let page = String::from_utf8_lossy(&o.stdout).replace("\\-", "-");
    assert!(page.contains(".TH nashflow 1"), "{page:.200}");
    for verb in verbs {
        assert!(page.contains(verb), "man page lacks {verb}");
    }
    let o = nashflow(&["completions", "tcsh"], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn check_run_confronts_assumption_2_with_the_trajectory() {
    let ex1 = repo().join("scenarios/paper-example1-state.toml");
    let verdict = |extra: &[&str]| {
        let mut args = vec!["check", ex1.to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        let o = nashflow(&args, &repo());
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let item = v["verdicts"]
            .as_array()
            .unwrap()
            .iter()
            .find(|i| i["item"].as_str().unwrap().starts_with("Assumption 2"))
            .unwrap()
            .clone();
        (v, item)
    };
    // without a run: holds, saying the region it assumes
    let (v, item) = verdict(&[]);
    assert_eq!(item["verdict"], "holds");
    assert!(
        item["reason"].as_str().unwrap().contains("stays within 10"),
        "{item}"
    );
    assert!(v["run_extent"].is_null());
    // the vehicles reach 48 m/s, outside the default region of 10: unknown, with the speed
    let (v, item) = verdict(&["--run"]);
    assert_eq!(item["verdict"], "unknown", "{item}");
    let reason = item["reason"].as_str().unwrap();
    assert!(
        reason.contains("|x^(1)| = 47.9") && reason.contains("--region 48"),
        "{reason}"
    );
    let extent = v["run_extent"].as_array().unwrap();
    assert_eq!(extent[0], 60.0, "the largest initial position");
    assert!((47.9..48.0).contains(&extent[1].as_f64().unwrap()));
    // a region that covers the run: holds again, and says so
    let (_, item) = verdict(&["--run", "--region", "48"]);
    assert_eq!(item["verdict"], "holds");
    assert!(
        item["reason"]
            .as_str()
            .unwrap()
            .contains("the run stays within"),
        "{item}"
    );
}

/// A `.npy` file's shape and values, read back with npyz.
fn npy(path: &Path) -> (Vec<u64>, Vec<f64>) {
    let bytes = std::fs::read(path).unwrap();
    let file = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(file.order(), npyz::Order::C, "{}", path.display());
    let shape = file.shape().to_vec();
    (shape, file.into_vec::<f64>().unwrap())
}

#[test]
fn npy_output_has_the_shapes_of_the_contract_and_the_csv_values() {
    let dir = tempfile::tempdir().unwrap();
    let ex1 = repo().join("scenarios/paper-example1-state.toml");
    let base = [
        "run",
        ex1.to_str().unwrap(),
        "--no-plots",
        "--set",
        "simulation.t_end=20",
    ];
    let run = |out: &str, extra: &[&str]| {
        let o = nashflow(&[&base[..], &["--out", out], extra].concat(), dir.path());
        assert!(o.status.success(), "{}", stderr(&o));
        dir.path().join(out)
    };
    let csv = run("csv", &["--set", "output.estimates=true"]);
    let np = run(
        "npy",
        &[
            "--set",
            "output.format=npy",
            "--set",
            "output.estimates=true",
        ],
    );
    let mut files = names_in(&np);
    files.retain(|f| f.ends_with(".npy"));
    assert_eq!(
        files,
        [
            "distance.npy",
            "estimate_error.npy",
            "estimates.npy",
            "t.npy",
            "x.npy"
        ]
    );
    assert!(!np.join("trajectory.csv").exists());
    let (shape, t) = npy(&np.join("t.npy"));
    assert_eq!(shape, [3001], "samples = 3001 in the scenario");
    let samples = t.len() as u64;
    let (shape, x) = npy(&np.join("x.npy"));
    assert_eq!(shape, [samples, 10, 2]);
    let (shape, est) = npy(&np.join("estimates.npy"));
    assert_eq!(shape, [samples, 10, 10, 2]);
    let (_, err) = npy(&np.join("estimate_error.npy"));
    // the same numbers as the CSV folder, to the digits CSV keeps (shortest round trip: all)
    let mut r = csv::Reader::from_path(csv.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> = r
        .records()
        .map(|rec| rec.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len() as u64, samples);
    for (s, row) in rows.iter().enumerate() {
        assert_eq!(row[0], t[s]);
        assert_eq!(&row[1..21], &x[s * 20..(s + 1) * 20]);
        assert_eq!(row[22], err[s]);
    }
    // estimates: x̂ of holder i about j; their error is the recorded estimate error
    let mut r = csv::Reader::from_path(csv.join("estimates.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    assert_eq!(
        (&header[1], &header[3], &header[200]),
        ("xhat_1_1_1", "xhat_1_2_1", "xhat_10_10_2")
    );
    let last: Vec<f64> = r
        .records()
        .last()
        .unwrap()
        .unwrap()
        .iter()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect();
    let s = samples as usize - 1;
    assert_eq!(last, est[s * 200..(s + 1) * 200]);
    let e2: f64 = (0..10)
        .flat_map(|i| (0..20).map(move |jk| (i, jk)))
        .map(|(i, jk)| (est[s * 200 + i * 20 + jk] - x[s * 20 + jk]).powi(2))
        .sum();
    assert!(
        (e2.sqrt() - err[s]).abs() <= 1e-12 * err[s].max(1.0),
        "{} vs {}",
        e2.sqrt(),
        err[s]
    );
}

/// Example 2 with dopri5 to t = 2500: a run of a few seconds, long enough for the bar.
const SLOW_RUN: &str =
    "run s.toml --out out --no-plots --set simulation.solver=dopri5 --set simulation.t_end=2500";

/// `command` (nashflow's arguments) run in a pseudo-terminal by util-linux `script`; what the
/// terminal showed (stdout and stderr together).
fn in_terminal(command: &str, cwd: &Path) -> String {
    let line = format!("{} {command}", env!("CARGO_BIN_EXE_nashflow"));
    let o = Command::new("script")
        .args(["-qec", &line, "/dev/null"])
        .current_dir(cwd)
        .output()
        .expect("util-linux script runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn a_long_run_shows_progress_on_a_terminal_only() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), example2()).unwrap();
    let shown = in_terminal(SLOW_RUN, dir.path());
    assert!(
        shown.contains("paper-example2-state [")
            && shown.contains("steps (")
            && shown.contains("ETA"),
        "{shown}"
    );
    assert!(
        shown.contains("t = ") && shown.contains("/ 2500"),
        "{shown}"
    );
    let quiet = in_terminal(&format!("{SLOW_RUN} --quiet"), dir.path());
    assert!(
        !quiet.contains("ETA") && quiet.contains("Output: out"),
        "{quiet}"
    );
    // not a terminal: nothing drawn
    let args: Vec<&str> = SLOW_RUN.split(' ').collect();
    let o = nashflow(&args, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("ETA") && !stderr(&o).contains('\r'),
        "{}",
        stderr(&o)
    );
    // a short run on a terminal stays silent
    let short = in_terminal("run s.toml --out out --no-plots", dir.path());
    assert!(!short.contains("ETA"), "{short}");
}

#[test]
fn the_agent_verbs_without_the_agent_binary_beside_exit_2_saying_how_to_build_it() {
    // a `nashflow` alone in a folder: `launch`, `agent` and `plant` are handed to
    // `nashflow-agent` beside it, which is missing here
    let dir = tempfile::tempdir().unwrap();
    let alone = dir.path().join("nashflow");
    std::fs::copy(env!("CARGO_BIN_EXE_nashflow"), &alone).unwrap();
    for verb in ["launch", "agent", "plant"] {
        let o = Command::new(&alone)
            .args([verb, "scenarios/paper-example2-state.toml"])
            .current_dir(repo())
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{verb}: {err}");
        assert!(
            err.contains("nashflow-agent") && err.contains("cargo build --release"),
            "{verb}: {err}"
        );
    }
    // beside it, the same verb reaches the agent binary, which reads its own flags
    let o = nashflow(&["launch", "--help"], &repo());
    assert!(o.status.success(), "{}", stderr(&o));
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(
        help.contains("Usage: nashflow launch") && help.contains("--clock"),
        "{help}"
    );
}

/// `check` answers a question to the theory whatever the run would cost, and applies the run
/// budget only with `--run`, which would run it (issue 49, class 21); `run` refuses it too.
#[test]
fn check_applies_the_run_budget_only_to_what_it_runs() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let sets = [
        "--set",
        "controller.period=3e-10",
        "--set",
        "controller.method=\"exact\"",
    ];
    let mut args = vec!["check", scenario.to_str().unwrap()];
    args.extend(sets);
    let theory = nashflow(&args, dir.path());
    assert_eq!(theory.status.code(), Some(0), "{}", stderr(&theory));
    let said = String::from_utf8_lossy(&theory.stdout);
    assert!(said.contains("Sampled loop, linearised"), "{said}");
    args.push("--run");
    for args in [
        args,
        [&["run", scenario.to_str().unwrap()][..], &sets].concat(),
    ] {
        let o = nashflow(&args, dir.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains("`controller.period`: the run would have 6.667e13 events"),
            "{err}"
        );
    }
}
