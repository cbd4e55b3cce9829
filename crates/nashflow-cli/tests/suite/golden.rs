//! Golden outputs: `trajectory.csv`, `summary.json` (wall-clock times removed) and
//! `check --json` of every shipped scenario, and of Example 2 (both laws) and the ring of 10
//! under messages, drawn phases, a drawn delay, loss, a switching schedule, a digital
//! controller (Euler and exact) and a lockstep launch, compared with the files committed in
//! `tests/golden/`. They pin today's behaviour so that a restructuring can show it changed
//! nothing.
//!
//! A file that is not byte-identical fails unless every number in it is within rounding of the
//! committed one (relative 1e-9 of the larger of the value and its column's or key's scale;
//! integers such as step counts exactly); the largest differences are printed either way.
//! `NASHFLOW_BLESS=1 cargo test --release -p nashflow-cli --test suite golden::` rewrites the
//! files after a change in behaviour that is meant.

use serde_json::Value;
use std::path::{Path, PathBuf};

use crate::common::{nashflow, repo};

/// Relative tolerance of a number that is not byte-identical.
const ROUNDING: f64 = 1e-9;

/// One golden case: `verb scenario --set …`.
struct Case {
    name: String,
    verb: &'static str,
    scenario: String,
    sets: Vec<String>,
}

/// The scenarios every setting is applied to, with their short names.
const VARIED: [(&str, &str); 3] = [
    ("ex2-state", "scenarios/paper-example2-state.toml"),
    ("ex2-output", "scenarios/paper-example2-output.toml"),
    ("ring10", "scenarios/ring-10-state.toml"),
];

/// The settings of issue 29's acceptance, by name: (verb, `--set`s).
fn settings(scenario: &str) -> Vec<(&'static str, &'static str, Vec<String>)> {
    let net = "network.period=0.05".to_owned();
    let own = |v: &[&str]| v.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
    // a graph switched to every half second and back: Example 2's second half (README,
    // "Switching topology"), the ring's plain ring without chords
    let schedule = if scenario.contains("ring") {
        "network.schedule=[{ at = 0.5, generator = { kind = \"ring\", chords = 0, seed = 1 } }]"
    } else {
        "network.schedule=[{ at = 0.5, edges = [\"2->3\", \"4->5\", \"6->1\", \"4->2\"] }]"
    };
    // the output law's digital loop diverges at 0.01 s (a launch that diverges writes
    // nothing yet) but is stable at 1e-4 s with Euler
    let launch = if scenario.contains("output") {
        own(&[
            "controller.period=1e-4",
            "controller.method=\"euler\"",
            "network.period=0.05",
            "simulation.t_end=0.5",
        ])
    } else {
        own(&[
            "controller.period=0.01",
            "controller.method=\"exact\"",
            "network.period=0.05",
            "simulation.t_end=10",
        ])
    };
    vec![
        ("run", "messages", vec![net.clone()]),
        (
            "run",
            "phases",
            vec![
                net.clone(),
                "network.phase={ uniform = [0, 0.05], seed = 1 }".into(),
            ],
        ),
        (
            "run",
            "delay",
            vec![
                net.clone(),
                "network.delay={ uniform = [0.01, 0.04], seed = 2 }".into(),
            ],
        ),
        (
            "run",
            "loss",
            vec![net.clone(), "network.loss={ p = 0.2, seed = 3 }".into()],
        ),
        (
            "run",
            "schedule",
            vec![
                net.clone(),
                schedule.into(),
                "network.schedule_period=1.0".into(),
            ],
        ),
        (
            "run",
            "euler",
            own(&["controller.period=0.01", "controller.method=\"euler\""]),
        ),
        (
            "run",
            "exact",
            own(&["controller.period=0.01", "controller.method=\"exact\""]),
        ),
        ("launch", "launch", launch),
    ]
}

/// The shipped scenarios as they are, on 201 output samples to keep the files small.
fn shipped() -> Vec<Case> {
    let dir = repo().join("scenarios");
    let mut shipped: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    shipped.sort();
    shipped
        .into_iter()
        .map(|file| Case {
            name: file.trim_end_matches(".toml").to_owned(),
            verb: "run",
            scenario: format!("scenarios/{file}"),
            sets: vec![FEW.to_owned()],
        })
        .collect()
}

/// Fewer output samples than the shipped scenarios have.
const FEW: &str = "simulation.samples=201";

/// Each setting on the varied scenario `short` (Example 2 to t = 100).
fn varied(short: &str) -> Vec<Case> {
    let (_, scenario) = VARIED.into_iter().find(|(s, _)| *s == short).unwrap();
    settings(scenario)
        .into_iter()
        .map(|(verb, setting, mut sets)| {
            sets.push(FEW.to_owned());
            if !scenario.contains("ring") && !sets.iter().any(|s| s.contains("t_end")) {
                sets.push("simulation.t_end=100".into());
            }
            Case {
                name: format!("{short}-{setting}"),
                verb,
                scenario: scenario.to_owned(),
                sets,
            }
        })
        .collect()
}

/// The folder of a case's committed files.
fn golden_dir(case: &Case) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(&case.name)
}

/// The files a case produces now, by name: `trajectory.csv`, `summary.json`, `check.json`
/// and `exit` (the run's exit code).
fn produce(case: &Case, work: &Path) -> Vec<(&'static str, String)> {
    let scenario = repo().join(&case.scenario);
    let mut args = vec![case.verb, scenario.to_str().unwrap()];
    let sets: Vec<String> = case
        .sets
        .iter()
        .flat_map(|s| ["--set".to_owned(), s.clone()])
        .collect();
    args.extend(sets.iter().map(String::as_str));
    args.extend(["--no-plots", "--out", "out"]);
    if case.verb == "run" {
        args.push("--quiet");
    }
    let run = nashflow(&args, work);
    let code = run.status.code().expect("exited");
    assert!(
        code == 0 || code == 1,
        "{}: exit {code}: {}",
        case.name,
        String::from_utf8_lossy(&run.stderr)
    );
    let out = work.join("out");
    let read = |f: &str| {
        std::fs::read_to_string(out.join(f)).unwrap_or_else(|e| {
            let stderr = String::from_utf8_lossy(&run.stderr);
            panic!("{}: {f}: {e} (exit {code}): {stderr}", case.name)
        })
    };
    let mut summary: Value = serde_json::from_str(&read("summary.json")).unwrap();
    strip_wall_times(&mut summary);
    let mut check_args = vec!["check", scenario.to_str().unwrap()];
    check_args.extend(sets.iter().map(String::as_str));
    check_args.push("--json");
    let check = nashflow(&check_args, work);
    assert!(
        check.status.code().is_some_and(|c| c <= 1),
        "{}: check: {}",
        case.name,
        String::from_utf8_lossy(&check.stderr)
    );
    let mut check_json: Value = serde_json::from_slice(&check.stdout).unwrap();
    strip_wall_times(&mut check_json);
    let pretty = |v: &Value| serde_json::to_string_pretty(v).unwrap() + "\n";
    vec![
        ("exit", format!("{code}\n")),
        ("trajectory.csv", read("trajectory.csv")),
        ("summary.json", pretty(&summary)),
        ("check.json", pretty(&check_json)),
    ]
}

/// Removes every key that holds a wall-clock time or depends on one.
fn strip_wall_times(v: &mut Value) {
    match v {
        Value::Object(map) => {
            map.retain(|k, _| !is_wall_key(k));
            map.values_mut().for_each(strip_wall_times);
        }
        Value::Array(items) => items.iter_mut().for_each(strip_wall_times),
        _ => {}
    }
}

/// Keys measured by the clock, not computed.
fn is_wall_key(key: &str) -> bool {
    key.contains("wall")
        || key.ends_with("_seconds")
        || key.ends_with("per_second")
        || key.starts_with("rss")
}

/// The largest difference found between two files, relative to the scale it was judged by,
/// or an error saying where they differ beyond rounding or in structure.
fn compare(name: &str, got: &str, want: &str) -> Result<f64, String> {
    if got == want {
        return Ok(0.0);
    }
    if name.ends_with(".json") {
        let (g, w): (Value, Value) = (
            serde_json::from_str(got).map_err(|e| e.to_string())?,
            serde_json::from_str(want).map_err(|e| e.to_string())?,
        );
        let mut worst = 0.0;
        compare_json("", &g, &w, &mut worst)?;
        Ok(worst)
    } else {
        compare_csv(got, want)
    }
}

/// [`compare`] for two JSON values, at `path`.
fn compare_json(path: &str, got: &Value, want: &Value, worst: &mut f64) -> Result<(), String> {
    match (got, want) {
        (Value::Number(g), Value::Number(w)) if w.is_f64() || g.is_f64() => {
            let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            close(g, w, w.abs(), worst).map_err(|e| format!("{path}: {e}"))
        }
        (Value::Object(g), Value::Object(w)) => {
            let keys = |m: &serde_json::Map<String, Value>| m.keys().cloned().collect::<Vec<_>>();
            if keys(g) != keys(w) {
                return Err(format!("{path}: keys {:?} against {:?}", keys(g), keys(w)));
            }
            for (k, wv) in w {
                compare_json(&format!("{path}.{k}"), &g[k], wv, worst)?;
            }
            Ok(())
        }
        (Value::Array(g), Value::Array(w)) => {
            if g.len() != w.len() {
                return Err(format!("{path}: {} items against {}", g.len(), w.len()));
            }
            // an array of numbers is judged on its largest entry's scale
            let scale = w
                .iter()
                .filter_map(Value::as_f64)
                .fold(0.0, |a: f64, b| a.max(b.abs()));
            for (k, (gv, wv)) in g.iter().zip(w).enumerate() {
                match (gv.as_f64(), wv.as_f64()) {
                    (Some(a), Some(b)) if gv.is_f64() || wv.is_f64() => {
                        close(a, b, scale, worst).map_err(|e| format!("{path}[{k}]: {e}"))?
                    }
                    _ => compare_json(&format!("{path}[{k}]"), gv, wv, worst)?,
                }
            }
            Ok(())
        }
        _ if got == want => Ok(()),
        _ => Err(format!("{path}: {got} against {want}")),
    }
}

/// [`compare`] for two CSV files: the same header, the same shape, each number within
/// rounding of its column's scale.
fn compare_csv(got: &str, want: &str) -> Result<f64, String> {
    let (mut g, mut w) = (got.lines(), want.lines());
    if g.next() != w.next() {
        return Err("the headers differ".into());
    }
    let rows = |lines: std::str::Lines<'_>| -> Vec<Vec<f64>> {
        lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let (g, w) = (rows(g), rows(w));
    if g.len() != w.len() || g.iter().zip(&w).any(|(a, b)| a.len() != b.len()) {
        return Err(format!("{} rows against {}", g.len(), w.len()));
    }
    let columns = w.first().map_or(0, Vec::len);
    let scale: Vec<f64> = (0..columns)
        .map(|c| w.iter().fold(0.0, |a: f64, r| a.max(r[c].abs())))
        .collect();
    let mut worst = 0.0;
    for (k, (a, b)) in g.iter().zip(&w).enumerate() {
        for (c, (x, y)) in a.iter().zip(b).enumerate() {
            close(*x, *y, scale[c], &mut worst).map_err(|e| format!("row {k}, column {c}: {e}"))?;
        }
    }
    Ok(worst)
}

/// Whether `got` is within rounding of `want` on `scale`, keeping the largest relative
/// difference seen in `worst`.
fn close(got: f64, want: f64, scale: f64, worst: &mut f64) -> Result<(), String> {
    if got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()) {
        return Ok(());
    }
    let scale = scale.max(want.abs()).max(f64::MIN_POSITIVE);
    let relative = (got - want).abs() / scale;
    *worst = f64::max(*worst, relative);
    if relative <= ROUNDING {
        Ok(())
    } else {
        Err(format!("{got:e} against {want:e} (relative {relative:e})"))
    }
}

/// Runs `cases` and compares (or, blessing, writes) their files.
fn matches_committed(cases: Vec<Case>) {
    let bless = std::env::var_os("NASHFLOW_BLESS").is_some();
    let mut failures = Vec::new();
    for case in cases {
        let work = tempfile::tempdir().unwrap();
        let dir = golden_dir(&case);
        for (file, text) in produce(&case, work.path()) {
            let path = dir.join(file);
            if bless {
                std::fs::create_dir_all(&dir).unwrap();
                std::fs::write(&path, &text).unwrap();
                continue;
            }
            let Ok(want) = std::fs::read_to_string(&path) else {
                failures.push(format!("{}: no committed file (bless?)", path.display()));
                continue;
            };
            match compare(file, &text, &want) {
                Ok(0.0) => {}
                Ok(worst) => println!("{}/{file}: within rounding, at most {worst:e}", case.name),
                Err(e) => failures.push(format!("{}/{file}: {e}", case.name)),
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_shipped_scenarios_are_unchanged() {
    matches_committed(shipped());
}

#[test]
fn example2_state_law_under_every_setting_is_unchanged() {
    matches_committed(varied("ex2-state"));
}

#[test]
fn example2_output_law_under_every_setting_is_unchanged() {
    matches_committed(varied("ex2-output"));
}

#[test]
fn the_ring_under_every_setting_is_unchanged() {
    matches_committed(varied("ring10"));
}

#[test]
fn the_comparison_tells_rounding_from_a_change() {
    let want = "t,x\n0,1.5\n1,100\n";
    assert_eq!(compare("a.csv", want, want), Ok(0.0));
    // 1e-12 of the column's scale (100) is rounding, 1e-6 is not
    let tiny = compare("a.csv", "t,x\n0,1.5000000001\n1,100\n", want).unwrap();
    assert!(tiny > 0.0 && tiny < 1e-9, "{tiny}");
    assert!(compare("a.csv", "t,x\n0,1.5001\n1,100\n", want).is_err());
    assert!(compare("a.csv", "t,y\n0,1.5\n1,100\n", want).is_err());
    assert!(compare("a.csv", "t,x\n0,1.5\n", want).is_err());
    let json = r#"{"steps": 10, "d": [1.0, 2.0], "k": "finished"}"#;
    assert_eq!(compare("a.json", json, json), Ok(0.0));
    let steps = r#"{"steps": 11, "d": [1.0, 2.0], "k": "finished"}"#;
    assert!(compare("a.json", steps, json).is_err(), "counters exactly");
    let kind = r#"{"steps": 10, "d": [1.0, 2.0], "k": "diverged"}"#;
    assert!(compare("a.json", kind, json).is_err());
    let near = r#"{"steps": 10, "d": [1.0, 2.0000000000001], "k": "finished"}"#;
    assert!(compare("a.json", near, json).is_ok());
}
