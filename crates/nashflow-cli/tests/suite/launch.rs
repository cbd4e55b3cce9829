//! `nashflow launch`: every player its own `nashflow agent` process over zenoh. In lockstep
//! the run equals `nashflow run` with the same sections; the agents open sockets on
//! 127.0.0.1 only; scenarios agents cannot run are refused with exit 2.

use std::collections::HashSet;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{json, nashflow, ran, repo, set, trajectory};

/// The sections of issue 15's first acceptance case, to t = `t_end`.
fn sections(t_end: f64) -> Vec<String> {
    let end = format!("simulation.t_end={t_end}");
    set(&[
        "controller.period=0.01",
        "controller.method=\"exact\"",
        "network.period=0.05",
        &end,
    ])
}

/// `nashflow launch` of Example 2 with [`sections`] to `t_end` and `extra` settings, into
/// `dir`/`out`, without plots, running in the background (stderr piped, stdout to `stdout`).
fn spawn_launch(
    dir: &std::path::Path,
    t_end: f64,
    extra: &[&str],
    out: &str,
    stdout: Stdio,
) -> Child {
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let mut args = vec!["launch".to_owned(), scenario.to_str().unwrap().to_owned()];
    args.extend(sections(t_end));
    args.extend(set(extra));
    args.extend(["--no-plots", "--out", out].map(String::from));
    Command::new(env!("CARGO_BIN_EXE_nashflow"))
        .args(&args)
        .current_dir(dir)
        .stdout(stdout)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn lockstep_agents_equal_the_in_process_run() {
    let dir = tempfile::tempdir().unwrap();
    let sets = sections(100.0);
    let scenario = "scenarios/paper-example2-state.toml";
    ran("launch", scenario, &sets, dir.path(), "agents");
    ran("run", scenario, &sets, dir.path(), "run");
    let bytes = |out: &str| std::fs::read(dir.path().join(out).join("trajectory.csv")).unwrap();
    let (a, r) = (bytes("agents"), bytes("run"));
    assert_eq!(a.len(), r.len());
    // every sample of every column, to 1e-9 (in fact the same bytes: the same arithmetic)
    let (ra, rr) = (
        trajectory(dir.path(), "agents"),
        trajectory(dir.path(), "run"),
    );
    assert_eq!(ra.len(), 2001);
    for (x, y) in ra.iter().zip(&rr) {
        for (u, v) in x.iter().zip(y) {
            assert!((u - v).abs() <= 1e-9, "{u} vs {v}");
        }
    }
    assert_eq!(a, r, "the same bytes");
    let (ja, jr) = (json(dir.path(), "agents"), json(dir.path(), "run"));
    assert_eq!(ja["final"], jr["final"]);
    let net = &ja["network"];
    assert_eq!(net["messages_sent"], jr["network"]["messages_sent"]);
    assert_eq!(net["delivered"], jr["network"]["delivered"]);
    assert_eq!(ja["controller"], jr["controller"]);
    let agents = ja["agents"].as_array().expect("per-agent counters");
    assert_eq!(agents.len(), 6);
    assert!(agents.iter().all(|a| a["rounds"] == 2001), "{agents:?}");
}

#[test]
fn the_output_law_through_agents_equals_the_in_process_run() {
    let dir = tempfile::tempdir().unwrap();
    let sets = set(&[
        "controller.period=0.005",
        "controller.method=\"euler\"",
        "simulation.t_end=2",
    ]);
    let scenario = "scenarios/paper-example1-output.toml";
    ran("launch", scenario, &sets, dir.path(), "agents");
    ran("run", scenario, &sets, dir.path(), "run");
    let bytes = |out: &str| std::fs::read(dir.path().join(out).join("trajectory.csv")).unwrap();
    assert_eq!(bytes("agents"), bytes("run"));
}

#[test]
fn baseline_laws_through_agents_equal_the_in_process_run() {
    // both baselines as cascades: their messages carry the virtual decision r_i, and the
    // augmented one reads its neighbours' held estimates of itself
    for law in ["consensus-gradient", "augmented-gradient"] {
        let dir = tempfile::tempdir().unwrap();
        let text = std::fs::read_to_string(repo().join("scenarios/paper-example2-state.toml"))
            .unwrap()
            .replace(
                "kind = \"state\"",
                &format!("kind = \"{law}\"\napply = \"cascade\""),
            )
            .replace("alpha2 = 400.0\n", "");
        let scenario = dir.path().join("baseline.toml");
        std::fs::write(&scenario, text).unwrap();
        let scenario = scenario.to_str().unwrap();
        let sets = sections(10.0);
        ran("launch", scenario, &sets, dir.path(), "agents");
        ran("run", scenario, &sets, dir.path(), "run");
        let bytes = |out: &str| std::fs::read(dir.path().join(out).join("trajectory.csv")).unwrap();
        assert_eq!(bytes("agents"), bytes("run"), "{law}: the same bytes");
        assert_eq!(json(dir.path(), "agents")["algorithm"], law);
    }
}

#[test]
fn scenarios_agents_cannot_run_are_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let s = scenario.to_str().unwrap();
    // a digital controller with messages at 0.05, then what each case adds
    let case = |sets: &[&str], flags: &[&str]| {
        let base = [
            "controller.period=0.01",
            "controller.method=\"exact\"",
            "network.period=0.05",
        ];
        let mut args = set(&base);
        args.extend(set(sets));
        args.extend(flags.iter().map(|f| (*f).to_owned()));
        args
    };
    let gilbert =
        "network.loss={ gilbert = { p_bad = 0.1, p_good = 0.5, loss_bad = 0.5 }, seed = 1 }";
    let cases = [
        (Vec::new(), "controller"),
        (case(&["network.delay=0.01"], &[]), "network.delay"),
        (case(&[gilbert], &["--clock", "wall"]), "network.loss"),
        (case(&[], &["--clock", "wall", "--speed", "0"]), "--speed"),
        // an external plant: lockstep only, grid points at samples only, players that exist
        (
            case(&[], &["--clock", "wall", "--external-plant", "1"]),
            "--plant",
        ),
        (
            case(&["simulation.samples=3001"], &["--external-plant", "2"]),
            "simulation.samples",
        ),
        (case(&[], &["--external-plant", "7"]), "players 1 to 6"),
        // within a run's recording limit, above it once every agent keeps its own state
        (
            case(&["simulation.samples=2000001"], &[]),
            "values in the agents' traces",
        ),
        // times and rates that cannot take effect, or not fit the clock
        (case(&[], &["--speed", "2"]), "only with --clock wall"),
        (
            case(&[], &["--clock", "wall", "--speed", "1e-300"]),
            "s of real time",
        ),
        (
            case(&[], &["--plant-program", "/bin/true"]),
            "needs --external-plant",
        ),
        (
            case(&[], &["--clock", "wall", "--kill", "3@2+1e20"]),
            "T + D = 100000000000000000000 must lie before",
        ),
        (
            case(&[], &["--clock", "wall", "--kill", "3@2+1e6"]),
            "T + D = 1000002 must lie before the agent's last sample at t = 999.99",
        ),
        (
            case(
                &["simulation.t_end=10"],
                &["--clock", "wall", "--kill", "3@9.999"],
            ),
            "T = 9.999 must lie before the agent's last sample at t = 9.99",
        ),
        (
            case(
                &[],
                &["--clock", "wall", "--kill", "3@2+5", "--kill", "3@3+1"],
            ),
            "--kill 3@3+1: agent 3 is down from T = 2 to 7",
        ),
        (
            case(
                &[],
                &["--clock", "wall", "--kill", "3@2", "--kill", "3@30+1"],
            ),
            "down for good from T = 2",
        ),
        (
            case(&[], &["--patience", "0"]),
            "'--patience <S>': 0: expected 1 to 86400 seconds",
        ),
        (
            case(&[], &["--patience", "86401"]),
            "86401: expected 1 to 86400 seconds",
        ),
        (
            case(&[], &["--patience", "1.5"]),
            "'--patience <S>': 1.5: invalid digit",
        ),
    ];
    for (extra, fragment) in cases {
        let mut args = vec!["launch", s];
        args.extend(extra.iter().map(String::as_str));
        let o = nashflow(&args, dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(fragment), "{extra:?}: {err}");
    }
}

/// The pids of `parent`'s children.
fn children(parent: u32) -> Vec<u32> {
    let tasks = std::fs::read_dir(format!("/proc/{parent}/task"))
        .into_iter()
        .flatten();
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("children")).ok())
        .flat_map(|s| {
            s.split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect::<Vec<u32>>()
        })
        .collect()
}

/// The socket inodes `pid` has open.
fn socket_inodes(pid: u32) -> HashSet<u64> {
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .into_iter()
        .flatten();
    fds.flatten()
        .filter_map(|fd| std::fs::read_link(fd.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            l.strip_prefix("socket:[")?.strip_suffix(']')?.parse().ok()
        })
        .collect()
}

/// (local address, remote address) in hex of every TCP socket of `pid`'s network namespace
/// whose inode is in `inodes`, IPv4 and IPv6.
fn tcp_sockets(pid: u32, inodes: &HashSet<u64>) -> Vec<(String, String)> {
    let mut found = Vec::new();
    for table in ["tcp", "tcp6", "udp", "udp6"] {
        let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")) else {
            continue;
        };
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() > 9 && f[9].parse().is_ok_and(|i: u64| inodes.contains(&i)) {
                let addr = |s: &str| s.split(':').next().unwrap_or("").to_owned();
                found.push((format!("{table} {}", addr(f[1])), addr(f[2])));
            }
        }
    }
    found
}

/// IPv4 127.0.0.1 as /proc/net/tcp writes it, and the same mapped into IPv6.
fn is_loopback(hex: &str) -> bool {
    let hex = hex.rsplit(' ').next().unwrap_or(hex);
    hex == "0100007F" || hex == "0000000000000000FFFF00000100007F"
}

#[test]
fn agents_open_sockets_on_127_0_0_1_only() {
    let dir = tempfile::tempdir().unwrap();
    let mut launch = spawn_launch(dir.path(), 100.0, &[], "agents", Stdio::null());
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seen = Vec::new();
    let mut agents_seen = HashSet::new();
    while launch.try_wait().unwrap().is_none() && Instant::now() < deadline {
        for pid in children(launch.id()) {
            let inodes = socket_inodes(pid);
            let sockets = tcp_sockets(pid, &inodes);
            if !sockets.is_empty() {
                agents_seen.insert(pid);
            }
            seen.extend(sockets);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = launch.wait().unwrap();
    assert!(status.success());
    assert!(agents_seen.len() >= 2, "sockets of several agents read");
    assert!(!seen.is_empty());
    for (local, remote) in &seen {
        assert!(
            is_loopback(local),
            "a socket bound beyond loopback: {local}"
        );
        assert!(
            is_loopback(remote) || remote.trim_start_matches('0').is_empty(),
            "a socket to beyond loopback: {remote}"
        );
    }
}

#[test]
fn wall_clock_agents_reach_the_star_through_injected_loss_and_delay() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = set(&[
        "controller.period=0.005",
        "controller.method=\"exact\"",
        "network.period=0.005",
        "network.loss={ p = 0.2, seed = 1 }",
        "network.delay=0.05",
        "simulation.t_end=80",
        "simulation.samples=801",
    ]);
    sets.extend(["--clock", "wall", "--speed", "10"].map(String::from));
    ran(
        "launch",
        "scenarios/paper-example1-output.toml",
        &sets,
        dir.path(),
        "wall",
    );
    let j = json(dir.path(), "wall");
    let distance = j["final"]["distance"].as_f64().unwrap();
    assert!(distance <= 1e-3, "the star to 1e-3 m: {distance}");
    let net = &j["network"];
    let count = |k: &str| net[k].as_u64().unwrap_or(0);
    assert_eq!(
        count("messages_sent"),
        count("delivered") + count("lost") + count("in_flight") + count("undelivered")
    );
    let agents = j["agents"].as_array().unwrap();
    let (lost, arrived) = agents.iter().fold((0, 0), |(l, a), x| {
        (
            l + x["lost"].as_u64().unwrap(),
            a + x["arrived"].as_u64().unwrap(),
        )
    });
    let rate = lost as f64 / arrived as f64;
    assert!(
        (rate - 0.2).abs() < 0.02,
        "injected loss measured at the receivers: {rate}"
    );
    // ages measured at the receivers: at least the injected 50 ms
    for a in agents {
        let age = a["mean_age"].as_f64().unwrap();
        assert!(age >= 0.05 && a["max_age"].as_f64().unwrap() >= age, "{a}");
    }
}

#[test]
fn a_killed_agent_resumes_from_its_checkpoint_and_its_silence_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut sets = set(&[
        "controller.period=0.005",
        "controller.method=\"exact\"",
        "network.period=0.005",
        "simulation.t_end=120",
        "simulation.samples=1201",
    ]);
    sets.extend(["--clock", "wall", "--speed", "10", "--kill", "3@20+5"].map(String::from));
    ran(
        "launch",
        "scenarios/paper-example1-output.toml",
        &sets,
        dir.path(),
        "killed",
    );
    let j = json(dir.path(), "killed");
    let distance = j["final"]["distance"].as_f64().unwrap();
    assert!(
        distance <= 1e-3,
        "the formation to 1e-3 m at the end: {distance}"
    );
    let agents = j["agents"].as_array().unwrap();
    let restarts = agents[2]["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{}", agents[2]);
    let back = restarts[0].as_f64().unwrap();
    assert!(
        (25.0..35.0).contains(&back),
        "restarted 5 s after the kill plus its start-up (x10 on this clock): {back}"
    );
    // every out-neighbour of player 3 names its silence, from the kill to its return
    let silences: Vec<&serde_json::Value> = agents
        .iter()
        .flat_map(|a| a["silences"].as_array().unwrap())
        .collect();
    assert!(!silences.is_empty(), "someone noticed");
    for s in silences {
        assert_eq!(s["player"], 3, "{s}");
        let from = s["from"].as_f64().unwrap();
        assert!((20.0..23.0).contains(&from), "noticed at the kill: {s}");
        let to = s["to"].as_f64().expect("back before the end");
        assert!(to >= back, "{s}");
    }
    // a lockstep run cannot lose an agent for good: its neighbours wait for its messages
    let scenario = repo().join("scenarios/paper-example1-output.toml");
    let o = nashflow(
        &[
            "launch",
            scenario.to_str().unwrap(),
            "--set",
            "controller.period=0.005",
            "--set",
            "controller.method=\"exact\"",
            "--kill",
            "3@20",
        ],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(
        said.contains("--kill 3@20: under lockstep a killed agent must come back (+D)"),
        "{said}"
    );
}

/// A launch whose loop diverges writes its partial results as `run` does, with the agent's own
/// typed reason, and stops the other agents at once instead of letting them wait for its
/// messages (issue 32, item 16).
#[test]
fn a_diverging_launch_writes_what_it_computed_and_why_it_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let mut args = vec!["launch".to_owned(), scenario.to_str().unwrap().to_owned()];
    args.extend(set(&[
        "controller.period=0.05",
        "controller.method=\"euler\"",
        "simulation.t_end=50",
        "simulation.samples=501",
    ]));
    args.extend(["--no-plots", "--out", "div"].map(String::from));
    let started = std::time::Instant::now();
    let o = nashflow(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("diverged at t = "), "{err}");
    // the agents' start-up wait is 60 s: the others were stopped, not left to time out
    assert!(started.elapsed().as_secs() < 50, "{:?}", started.elapsed());
    let j = json(dir.path(), "div");
    assert_eq!(j["stop_kind"], "diverged", "{}", j["stop_reason"]);
    let rows = trajectory(dir.path(), "div");
    assert!(
        rows.len() >= 2,
        "the grid times before the divergence are kept"
    );
    // the same loop in process diverges too, within a controller period of the agents (each
    // agent bounds its own state; the process, the whole state)
    let mut run = vec!["run", scenario.to_str().unwrap()];
    run.extend(args[2..10].iter().map(String::as_str));
    run.extend(["--no-plots", "--out", "div-run"]);
    let o = nashflow(&run, dir.path());
    assert_eq!(o.status.code(), Some(1));
    let r = json(dir.path(), "div-run");
    assert_eq!(r["stop_kind"], "diverged");
    let at = |v: &serde_json::Value| -> f64 {
        let s = v["stop_reason"].as_str().unwrap();
        s["diverged at t = ".len()..]
            .split(':')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(
        (at(&j) - at(&r)).abs() <= 0.05 + 1e-9,
        "{} vs {}",
        j["stop_reason"],
        r["stop_reason"]
    );
}

/// An agent killed for good ends the run as `agent_lost`, naming the player, with its partial
/// results, no solver hint, and the killed agent's samples up to its last checkpoint
/// (issue 32, item 14).
#[test]
fn an_agent_killed_for_good_is_reported_lost_not_as_a_solver_failure() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/paper-example1-output.toml");
    let mut args = vec!["launch".to_owned(), scenario.to_str().unwrap().to_owned()];
    args.extend(set(&[
        "controller.period=0.005",
        "controller.method=\"exact\"",
        "network.period=0.005",
        "simulation.t_end=20",
        "simulation.samples=201",
    ]));
    args.extend(["--clock", "wall", "--speed", "10", "--kill", "3@5"].map(String::from));
    args.extend(["--no-plots", "--out", "lost"].map(String::from));
    let o = nashflow(
        &args.iter().map(String::as_str).collect::<Vec<_>>(),
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("lost the agent of player 3"), "{err}");
    let j = json(dir.path(), "lost");
    assert_eq!(j["stop_kind"], "agent_lost", "{}", j["stop_reason"]);
    let hint = j["hint"].as_str().unwrap();
    assert!(
        hint.contains("restart delay") && !hint.contains("stiff"),
        "{hint}"
    );
    // killed at t = 5 of a 0.005 s controller: its samples up to its last checkpoint, never
    // 0, and the rows end there (earlier than 5 when a loaded machine let it fall behind the
    // wall clock)
    let samples = j["agents"][2]["samples"].as_u64().unwrap() as f64;
    let t = j["final"]["t"].as_f64().unwrap();
    assert!((0.5..=5.5).contains(&t), "rows end at the kill: {t}");
    assert!(
        (samples - t / 0.005).abs() <= 0.1 * t / 0.005 + 20.0,
        "{} samples against rows to t = {t}",
        j["agents"][2]
    );
}

#[test]
fn an_interrupted_launch_keeps_what_its_agents_recorded_and_exits_130() {
    let dir = tempfile::tempdir().unwrap();
    // lockstep to t = 100 000: minutes of rounds, cut after 3 s (agents start in about 1 s)
    let samples = ["simulation.samples=100001"];
    let child = spawn_launch(dir.path(), 100_000.0, &samples, "cut", Stdio::piped());
    std::thread::sleep(Duration::from_secs(3));
    let o = crate::common::interrupt(child);
    let err = String::from_utf8_lossy(&o.stderr);
    let j = json(dir.path(), "cut");
    let t = j["final"]["t"].as_f64().unwrap();
    assert!(t > 0.0 && t < 100_000.0, "cut midway: t = {t}; {err}");
    let rows = trajectory(dir.path(), "cut");
    assert!(rows.len() > 1, "the rows every agent reached");
    assert_eq!(rows.last().unwrap()[0], t);
    assert_eq!(j["stop_kind"], "interrupted", "{err}");
    assert_eq!(j["agents"].as_array().unwrap().len(), 6);
}

/// The run folder an agent of a launch reads its scenario from, by its command line.
fn run_folder_of(agent: u32) -> Option<std::path::PathBuf> {
    let cmdline = std::fs::read(format!("/proc/{agent}/cmdline")).ok()?;
    let args: Vec<String> = cmdline
        .split(|&b| b == 0)
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    let scenario = args.iter().find(|a| a.ends_with("scenario.toml"))?;
    Some(std::path::Path::new(scenario).parent()?.to_path_buf())
}

#[test]
fn the_run_folder_is_its_owners_alone_and_a_hangup_removes_it_with_the_agents() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let samples = ["simulation.samples=100001"];
    let child = spawn_launch(dir.path(), 100_000.0, &samples, "hup", Stdio::piped());
    let started = Instant::now();
    let agents = loop {
        let agents = children(child.id());
        if agents.len() == 6 || started.elapsed() > Duration::from_secs(20) {
            break agents;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    std::thread::sleep(Duration::from_secs(2));
    let folder = agents
        .iter()
        .find_map(|&a| run_folder_of(a))
        .expect("an agent's folder");
    let mode = std::fs::metadata(&folder).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o700, "{}", folder.display());
    let hup = Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status();
    assert!(hup.unwrap().success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(!folder.exists(), "{} left behind", folder.display());
    for a in agents {
        assert!(
            !std::path::Path::new(&format!("/proc/{a}")).exists()
                || std::fs::read_to_string(format!("/proc/{a}/stat"))
                    .is_ok_and(|s| s.contains(") Z ")),
            "agent {a} outlived its launcher"
        );
    }
    assert_eq!(json(dir.path(), "hup")["stop_kind"], "interrupted", "{err}");
}

/// A wall clock the agents cannot keep is said on stderr, not reported as a plain finish: at
/// --speed 10000 a controller period of 0.01 s is 1 µs of real time.
#[test]
fn a_wall_clock_the_agents_cannot_keep_is_said() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/paper-example2-state.toml");
    let mut args = vec!["launch".to_string(), scenario.to_str().unwrap().into()];
    args.extend(sections(20.0));
    args.extend(set(&["simulation.samples=201"]));
    args.extend(["--clock", "wall", "--speed", "10000", "--no-plots"].map(String::from));
    args.extend(["--out".into(), "fast".into()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = nashflow(&args, dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("could not keep the wall clock at --speed 10000"),
        "{:?}: {err}",
        o.status
    );
    let j = json(dir.path(), "fast");
    let overruns: u64 = (j["agents"].as_array().unwrap().iter())
        .map(|a| a["overruns"].as_u64().unwrap())
        .sum();
    assert!(overruns > 0, "{j}");
    let net = &j["network"];
    let count = |k: &str| net[k].as_u64().unwrap_or(0);
    assert_eq!(
        count("messages_sent"),
        count("delivered") + count("lost") + count("in_flight") + count("undelivered")
    );
}
