//! `nashflow sweep` and `sweep-merge` end to end: a 4×4 grid on paper Example 1 in parallel,
//! interruption and `--resume`, shards merged to the same table.

use std::path::Path;
use std::process::{Command, Output, Stdio};

use crate::common::repo;

fn scenario() -> String {
    repo()
        .join("scenarios/paper-example1-state.toml")
        .display()
        .to_string()
}

const GRID: [&str; 4] = [
    "--grid",
    "algorithm.eps=2,3,4,5",
    "--grid",
    "algorithm.alpha3=5,10,20,40",
];

fn sweep(extra: &[&str], out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .arg("sweep")
        .arg(scenario())
        .args(GRID)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// The table without the timing column: what must not depend on how the sweep was run.
fn table(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(dir.join("sweep.csv")).unwrap();
    let headers = r.headers().unwrap().clone();
    let wall = headers.iter().position(|h| h == "wall_seconds").unwrap();
    r.records()
        .map(|rec| {
            rec.unwrap()
                .iter()
                .enumerate()
                .filter(|(k, _)| *k != wall)
                .map(|(_, v)| v.to_owned())
                .collect()
        })
        .collect()
}

fn spans(dir: &Path) -> Vec<[f64; 2]> {
    std::fs::read_dir(dir.join("points"))
        .unwrap()
        .map(|e| {
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap();
            [
                v["span"][0].as_f64().unwrap(),
                v["span"][1].as_f64().unwrap(),
            ]
        })
        .collect()
}

#[test]
fn a_4x4_grid_runs_in_parallel_and_shards_merge_to_the_same_table() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full");
    let o = sweep(&["--jobs", "2"], &full);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = table(&full);
    assert_eq!(rows.len(), 16);
    // point numbers 1..16 in grid order, the last axis fastest
    assert_eq!(rows[0][..3], ["1", "2", "5"]);
    assert_eq!(rows[5][..3], ["6", "3", "10"]);
    assert!(
        rows.iter().all(|r| r[3] == "finished" && r[4] == "true"),
        "{rows:?}"
    );
    for f in ["heatmap.png", "heatmap.svg", "sweep.json"] {
        assert!(full.join(f).is_file(), "{f}");
    }
    // two jobs: some two points ran at the same time
    let s = spans(&full);
    let overlap = s
        .iter()
        .enumerate()
        .any(|(i, a)| s.iter().skip(i + 1).any(|b| a[0] < b[1] && b[0] < a[1]));
    assert!(overlap, "no two points overlapped: {s:?}");

    let one = dir.path().join("one");
    let two = dir.path().join("two");
    assert!(
        sweep(&["--shard", "1/2", "--jobs", "1"], &one)
            .status
            .success()
    );
    assert!(
        sweep(&["--shard", "2/2", "--jobs", "1"], &two)
            .status
            .success()
    );
    assert_eq!(table(&one).len(), 8);
    let merged = dir.path().join("merged");
    let o = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .arg("sweep-merge")
        .args([&one, &two])
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(table(&merged), rows);
    assert!(merged.join("heatmap.png").is_file());

    // a missing shard is reported, exit 1
    let partial = dir.path().join("partial");
    let o = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .arg("sweep-merge")
        .arg(&one)
        .arg("--out")
        .arg(&partial)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("incomplete"));
}

#[test]
fn an_interrupted_sweep_keeps_its_points_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    // longer points (t_end = 3000 s) so the interruption lands mid-sweep
    let slow = [
        "--jobs",
        "1",
        "--set",
        "simulation.t_end=3000",
        "--no-plots",
    ];
    let child = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .arg("sweep")
        .arg(scenario())
        .args(GRID)
        .arg("--out")
        .arg(&out)
        .args(slow)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let count = || {
        std::fs::read_dir(out.join("points"))
            .map(|d| {
                d.filter(|e| {
                    e.as_ref()
                        .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "json"))
                })
                .count()
            })
            .unwrap_or(0)
    };
    let started = std::time::Instant::now();
    while count() < 2 && started.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let o = crate::common::interrupt(child);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--resume"), "{err}");
    let kept = table(&out).len();
    assert!((2..16).contains(&kept), "{kept} points kept");
    // resuming runs only the rest
    let o = sweep(&[slow.as_slice(), &["--resume"]].concat(), &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("{} points run", 16 - kept)),
        "{stdout}"
    );
    let resumed = table(&out);
    assert_eq!(resumed.len(), 16);
    // the same table as an uninterrupted sweep
    let fresh = dir.path().join("fresh");
    let o = sweep(
        &[
            "--jobs",
            "2",
            "--set",
            "simulation.t_end=3000",
            "--no-plots",
        ],
        &fresh,
    );
    assert!(o.status.success());
    assert_eq!(table(&fresh), resumed);
    // resuming with other arguments is refused
    let o = sweep(&["--resume", "--jobs", "1"], &out);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn bad_sweep_arguments_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    for (args, says) in [
        (vec!["--grid", "algorithm.eps"], "KEY=V1"),
        (vec!["--grid", "algorithm.epsilon=1,2"], "epsilon"),
        (
            vec!["--grid", "algorithm.eps=1,2", "--shard", "3/2"],
            "--shard",
        ),
        (vec!["--grid", "algorithm.eps=1,2", "--jobs", "0"], "--jobs"),
        // 100 000 jobs once hung, deaf to SIGINT; a repeated axis gave two identical columns
        (
            vec!["--grid", "algorithm.eps=1,2", "--jobs", "100000"],
            "at most",
        ),
        (
            vec!["--grid", "algorithm.eps=1,2", "--grid", "algorithm.eps=3"],
            "given twice",
        ),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_nashflow"))
            .arg("sweep")
            .arg(scenario())
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn resume_compares_what_the_scenario_resolves_to_not_its_path() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scenario()).unwrap();
    std::fs::write(dir.path().join("x.toml"), &text).unwrap();
    let run = |path: &str, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_nashflow"))
            .args(["sweep", path, "--grid", "algorithm.eps=2,3", "--out", "s"])
            .args(["--set", "simulation.t_end=5", "--no-plots", "--jobs", "1"])
            .args(extra)
            .current_dir(dir.path())
            .output()
            .unwrap()
    };
    let o = run("x.toml", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // point files carry the 1-based number of the tables
    let mut files: Vec<String> = std::fs::read_dir(dir.path().join("s/points"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    files.sort();
    assert_eq!(files, ["1.json", "2.json"]);
    let p2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("s/points/2.json")).unwrap())
            .unwrap();
    assert_eq!(
        (p2["point"].as_u64(), p2["index"].as_u64()),
        (Some(2), Some(1))
    );
    // the same file by another spelling resumes (nothing left to run)
    let o = run("./x.toml", &["--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 points run"));
    // an edited scenario is another sweep
    std::fs::write(
        dir.path().join("x.toml"),
        text.replace("rtol = 1e-8", "rtol = 1e-7"),
    )
    .unwrap();
    let o = run("x.toml", &["--resume"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("resolves differently"), "{err}");
}

/// `--seeds K` on Example 2 with drawn delays: K runs per point, each with every seed offset
/// by its repetition (repetition 0 is the scenario as given: the same as `nashflow run`);
/// `seeds.csv` holds the median and 5–95 % of each point's runs (recomputed here from
/// `sweep.csv`), `bands.csv` their relative distance at every sample; shards merge to the
/// same tables; a scenario without any seed is refused.
#[test]
fn seeds_repeat_every_point_and_summarise_its_spread() {
    let dir = tempfile::tempdir().unwrap();
    let example2 = repo().join("scenarios/paper-example2-state.toml");
    let sets = [
        "--set",
        "network.delay={ uniform = [0.0, 0.2], seed = 5 }",
        "--set",
        "simulation.t_end=10",
        "--set",
        "simulation.samples=11",
    ];
    let run_sweep = |out: &str, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_nashflow"))
            .arg("sweep")
            .arg(&example2)
            .args(sets)
            .args([
                "--grid",
                "network.period=0.1,0.4",
                "--seeds",
                "5",
                "--no-plots",
            ])
            .arg("--out")
            .arg(dir.path().join(out))
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run_sweep("all", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let all = dir.path().join("all");
    let rows = table(&all);
    assert_eq!(rows.len(), 10, "2 points × 5 seeds");
    // columns: point, seed_offset, network.period, stop_kind, converged, settling_time,
    // convergence_rate, final_relative_distance, …
    let finals = |point: &str| -> Vec<f64> {
        rows.iter()
            .filter(|r| r[0] == point)
            .map(|r| r[7].parse().unwrap())
            .collect()
    };
    for point in ["1", "2"] {
        let mut f = finals(point);
        assert_eq!(f.len(), 5);
        f.sort_by(f64::total_cmp);
        assert!(f[0] < f[4], "the seeds draw different delays: {f:?}");
        let mut r = csv::Reader::from_path(all.join("seeds.csv")).unwrap();
        let row = r
            .records()
            .map(|r| r.unwrap())
            .find(|r| &r[0] == point)
            .unwrap();
        let (median, p05, p95): (f64, f64, f64) = (
            row[7].parse().unwrap(),
            row[8].parse().unwrap(),
            row[9].parse().unwrap(),
        );
        // five runs: the median is the third, 5 % and 95 % interpolate at 0.2 and 3.8
        assert_eq!(median, f[2]);
        assert!((p05 - (f[0] + 0.2 * (f[1] - f[0]))).abs() <= 1e-12 * f[0]);
        assert!((p95 - (f[3] + 0.8 * (f[4] - f[3]))).abs() <= 1e-12 * f[4]);
        assert_eq!(&row[2], "5");
    }
    let bands = std::fs::read_to_string(all.join("bands.csv")).unwrap();
    assert_eq!(bands.lines().count(), 1 + 2 * 11);
    // repetition 0 is the scenario itself
    let o = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .arg("run")
        .arg(&example2)
        .args(sets)
        .args(["--set", "network.period=0.1", "--no-plots", "--out"])
        .arg(dir.path().join("plain"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("plain/summary.json")).unwrap(),
    )
    .unwrap();
    let first = rows.iter().find(|r| r[0] == "1" && r[1] == "0").unwrap();
    assert_eq!(
        first[7].parse::<f64>().unwrap(),
        summary["final"]["relative_distance"].as_f64().unwrap()
    );
    // two shards of the runs merge into the same tables
    for k in ["1/2", "2/2"] {
        let o = run_sweep(&format!("shard{}", &k[..1]), &["--shard", k]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let merged = dir.path().join("merged");
    let o = Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .arg("sweep-merge")
        .args([dir.path().join("shard1"), dir.path().join("shard2")])
        .arg("--out")
        .arg(&merged)
        .arg("--no-plots")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(table(&merged), rows);
    assert_eq!(
        std::fs::read(merged.join("seeds.csv")).unwrap(),
        std::fs::read(all.join("seeds.csv")).unwrap()
    );
    // no seed to offset, or no repetition: bad input
    for (scenario, k) in [
        (repo().join("scenarios/paper-example1-state.toml"), "3"),
        (example2, "0"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_nashflow"))
            .arg("sweep")
            .arg(&scenario)
            .args(["--grid", "algorithm.eps=2,3", "--seeds", k, "--out"])
            .arg(dir.path().join("refused"))
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(String::from_utf8_lossy(&o.stderr).contains("--seeds"));
    }
}
