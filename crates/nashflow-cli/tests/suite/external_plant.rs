//! `nashflow launch --external-plant`: an agent whose plant is another process, which sees
//! only the actuations and sends only the measurement (x_i alone under the output law).
//! Driven by a plant of nashflow's own (`nashflow plant`) or by one written apart from
//! nashflow's simulator (the example `integrator_plant`, which flows its chain of
//! integrators in closed form), the run equals the one with simulated plants to the
//! integrators' tolerance.

use std::path::{Path, PathBuf};

use crate::common::{nashflow, ran, repo, set, trajectory};

/// The example plant program, built beside the binary by `cargo test`.
fn integrator_plant() -> PathBuf {
    let exe = Path::new(env!("CARGO_BIN_EXE_nashflow"));
    let path = exe.parent().unwrap().join("examples/integrator_plant");
    assert!(
        path.exists(),
        "{} is built by `cargo test` (or `cargo build --release --examples -p nashflow-agent-bin`)",
        path.display()
    );
    path
}

/// The largest difference between two runs' trajectories, entry by entry.
fn largest_difference(dir: &Path, a: &str, b: &str) -> f64 {
    let (ra, rb) = (trajectory(dir, a), trajectory(dir, b));
    assert_eq!(ra.len(), rb.len());
    ra.iter()
        .zip(&rb)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn a_plant_program_of_its_own_drives_agent_1_of_example_2() {
    let dir = tempfile::tempdir().unwrap();
    let sets = set(&[
        "controller.period=0.01",
        "controller.method=\"exact\"",
        "network.period=0.05",
        "simulation.t_end=20",
        "simulation.samples=401",
    ]);
    let scenario = "scenarios/paper-example2-state.toml";
    let program = integrator_plant();
    let mut external = sets.clone();
    external.extend([
        "--external-plant".into(),
        "1".into(),
        "--plant-program".into(),
    ]);
    external.push(program.to_str().unwrap().to_owned());
    ran("launch", scenario, &external, dir.path(), "external");
    ran("run", scenario, &sets, dir.path(), "run");
    // powers of 90 to 230 MW: the closed-form plant against dopri5 at rtol 1e-8
    let d = largest_difference(dir.path(), "external", "run");
    assert!(d <= 1e-6, "largest difference {d}");
    assert!(
        d > 0.0,
        "a plant integrated apart is not the same arithmetic"
    );
}

#[test]
fn example_1_through_plants_that_publish_only_positions_equals_the_simulated_plants() {
    let dir = tempfile::tempdir().unwrap();
    let sets = set(&[
        "controller.period=0.005",
        "controller.method=\"exact\"",
        "simulation.t_end=4",
        "simulation.samples=801",
    ]);
    let scenario = "scenarios/paper-example1-output.toml";
    let mut external = sets.clone();
    external.extend(["--external-plant".into(), "all".into()]);
    ran("launch", scenario, &external, dir.path(), "external");
    ran("run", scenario, &sets, dir.path(), "run");
    let d = largest_difference(dir.path(), "external", "run");
    assert!(d <= 1e-6, "largest difference {d}");
}

/// A `--plant-program` that cannot run, or a `--secret` that cannot be read, is refused (exit 2)
/// before any process starts; a plant that exits at once, or runs and never answers, is named
/// as the cause, not the agents left waiting for it (issue 32, item 15), within the agents'
/// `--patience`.
#[test]
fn a_plant_that_cannot_run_or_vanishes_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let launch_for = |program: &str, t_end: &str| {
        let mut args = vec!["launch".to_owned(), scenario.to_str().unwrap().to_owned()];
        args.extend(["--patience", "8"].map(String::from));
        args.extend(set(&[
            "controller.period=0.01",
            "controller.method=\"exact\"",
            "network.period=0.05",
            t_end,
            "simulation.samples=51",
        ]));
        args.extend(["--external-plant", "1", "--plant-program", program].map(String::from));
        args.extend(["--no-plots", "--out", "out"].map(String::from));
        let started = std::time::Instant::now();
        let o = nashflow(
            &args.iter().map(String::as_str).collect::<Vec<_>>(),
            dir.path(),
        );
        (o, started.elapsed())
    };
    let launch = |program: &str| launch_for(program, "simulation.t_end=5");
    let text = dir.path().join("plant.sh");
    std::fs::write(&text, "#!/bin/sh\n").unwrap();
    for (program, why) in [
        ("/nonexistent/plant", "No such file"),
        (text.to_str().unwrap(), "not executable"),
        ("/", "not a file"),
    ] {
        let (o, took) = launch(program);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{program}: {err}");
        assert!(
            err.contains(&format!("--plant-program {program}: {why}")),
            "{err}"
        );
        assert!(
            took.as_secs() < 10,
            "refused before anything started: {took:?}"
        );
    }
    // a plant that exits at once: its agent waits for it, its neighbours for the agent
    let (o, took) = launch("true");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("the plant of player 1 failed"), "{err}");
    assert!(
        took.as_secs() < 8,
        "named within the grace, not after the agents' patience of 8 s: {took:?}"
    );
    // a plant that answers for a while, then hangs (stopped, alive, silent) mid-run: its
    // agent gives up first (with --patience 8 it waits 8 s for its plant, its neighbours
    // 10 s for it), and the launch names it and its plant, not a neighbour left waiting on it
    let silent = dir.path().join("silent.sh");
    let script = format!(
        "#!/bin/sh\n{} \"$@\" &\npid=$!\ntrap 'kill -KILL $pid; exit 0' TERM INT HUP\n\
         sleep 1\nkill -STOP $pid\nwait $pid\n",
        integrator_plant().display()
    );
    std::fs::write(&silent, script).unwrap();
    std::fs::set_permissions(&silent, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let (o, took) = launch_for(silent.to_str().unwrap(), "simulation.t_end=100000");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("agent 1 failed"), "{err}");
    assert!(err.contains("from its plant within 8 s"), "{err}");
    assert!(
        took.as_secs() < 11,
        "before any neighbour gave up (1 s of the plant's answers, then their 10 s): {took:?}"
    );
    // an agent whose secret file is missing
    let o = nashflow(
        &[
            "agent",
            scenario.to_str().unwrap(),
            "--player",
            "1",
            "--run",
            "r",
            "--secret",
            "/nonexistent/secret",
            "--trace",
            "trace.cbor",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--secret /nonexistent/secret"), "{err}");
}
