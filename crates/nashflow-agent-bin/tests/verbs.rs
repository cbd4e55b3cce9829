//! The `nashflow-agent` binary on its own: its verbs refuse bad input before any session
//! opens (exit 2, naming what is wrong), and the deployment verbs (module `deploy`). The runs themselves are tested through `nashflow
//! launch` in the CLI's tests, which hand on to this binary.

use std::path::PathBuf;
use std::process::{Command, Output};

#[path = "verbs/deploy.rs"]
mod deploy;
#[path = "verbs/hosts.rs"]
mod hosts;
#[path = "verbs/intruders.rs"]
mod intruders;
#[path = "verbs/netns.rs"]
mod netns;
#[path = "verbs/ports.rs"]
mod ports;
#[path = "verbs/restart.rs"]
mod restart;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn agent_binary(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nashflow-agent"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("binary runs")
}

/// The arguments of `nashflow-agent agent` for player `player` of Example 2 with a digital
/// controller, in run `run`, its secret and trace in `dir` (the trace's path second).
fn agent_args(dir: &std::path::Path, player: &str, run: &str) -> (Vec<String>, PathBuf) {
    let secret = dir.join("secret");
    std::fs::write(&secret, "nashflow:0123456789abcdef\n").unwrap();
    let private = std::os::unix::fs::PermissionsExt::from_mode(0o600);
    std::fs::set_permissions(&secret, private).unwrap();
    let trace = dir.join("trace.cbor");
    let args = [
        "agent",
        "scenarios/paper-example2-state.toml",
        "--set",
        "controller.period=0.01",
        "--set",
        "controller.method=\"exact\"",
        "--player",
        player,
        "--run",
        run,
        "--secret",
        secret.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
    ];
    (args.map(String::from).to_vec(), trace)
}

#[test]
fn an_agent_for_a_player_the_scenario_lacks_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let (args, trace) = agent_args(dir.path(), "7", "r");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = agent_binary(&args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--player 7"), "{stderr}");
    assert!(!trace.exists());
}

#[test]
fn launch_names_a_missing_scenario_file_and_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = agent_binary(&["launch", "no-such.toml", "--out", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("no-such.toml"), "{stderr}");
    assert!(!out.exists());
}

/// Without a plan, plain TCP beyond loopback is refused (it would carry the messages in the
/// clear) unless --insecure is said, and TLS without the run's certificates too; the plant
/// verb alike.
#[test]
fn plain_tcp_beyond_loopback_and_tls_without_certificates_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (args, trace) = agent_args(dir.path(), "1", "r");
    for (endpoint, expected) in [
        ("tcp/10.77.0.1:7447", "beyond loopback without TLS"),
        ("tcp/[fd00::1]:7447", "beyond loopback without TLS"),
        ("tls/127.0.0.1:7447", "give --plan and --certs"),
    ] {
        let mut all: Vec<&str> = args.iter().map(String::as_str).collect();
        all.extend_from_slice(&["--listen", endpoint]);
        let o = agent_binary(&all);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{endpoint}: {stderr}");
        assert!(stderr.contains(expected), "{endpoint}: {stderr}");
        assert!(!trace.exists());
    }
    let secret = dir.path().join("secret");
    let o = agent_binary(&[
        "plant",
        "scenarios/paper-example2-state.toml",
        "--player",
        "1",
        "--run",
        "r",
        "--secret",
        secret.to_str().unwrap(),
        "--listen",
        "tcp/10.77.0.1:7447",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--insecure"), "{stderr}");
}

/// Flags that cannot work together, or endpoints that cannot be, are refused with exit 2
/// and a reason before anything opens (issue 49, class 14): an endpoint that is no address
/// (even with --insecure, which once passed it on to zenoh), `--resume` with no checkpoint,
/// `--insecure` beside `--plan` (`--plant external` beside it: the deploy tests).
#[test]
fn flags_that_cannot_work_together_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (args, trace) = agent_args(dir.path(), "1", "r");
    let base: Vec<&str> = args.iter().map(String::as_str).collect();
    let cases: [(&[&str], &str); 5] = [
        (
            &["--connect", "tcp/256.1.1.1:99999", "--insecure"],
            "is neither an IP address",
        ),
        (
            &["--connect", "tcp/127.0.0.1:99999"],
            "port `99999`: expected 1 to 65535",
        ),
        (&["--connect", "tcp/127.0.0.1:0"], "port `0`"),
        (&["--listen", "127.0.0.1:7447"], "expected tcp/HOST:PORT"),
        (
            &["--resume"],
            "trace.ckpt: No such file or directory (os error 2): nothing to resume from",
        ),
    ];
    for (extra, expected) in cases {
        let all = [&base[..], extra].concat();
        let o = agent_binary(&all);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(expected), "{extra:?}: {stderr}");
        assert!(!trace.exists());
    }
    let o = agent_binary(&[
        "agent",
        "scenarios/paper-example2-state.toml",
        "--player",
        "1",
        "--plan",
        "p.toml",
        "--certs",
        "c",
        "--insecure",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("'--plan <FILE>' cannot be used with '--insecure'"),
        "{stderr}"
    );
}

/// Times an agent cannot keep are refused before it opens a session: a start beyond a day
/// ahead (it would wait without end; u64::MAX once overflowed the clock) or so long ago the
/// run would be over (a start of 1 ms ran every sample at once), a speed beyond the
/// range, a run or a controller period longer than the wall-clock budget.
#[test]
fn an_agent_refuses_a_wall_clock_it_cannot_keep() {
    let dir = tempfile::tempdir().unwrap();
    let (mut args, trace) = agent_args(dir.path(), "1", "r");
    args.extend(["--clock", "wall"].map(String::from));
    let far = (u64::MAX).to_string();
    let cases: [(&[&str], &str); 6] = [
        (&["--start-at-ms", &far], "--start-at-ms"),
        (&["--start-at-ms", "0"], "--start-at-ms 0: the epoch itself"),
        // 1970: the run would be over, every sample at once (issue 49, class 3)
        (&["--start-at-ms", "1000"], "longer ago than the run lasts"),
        (&["--speed", "1e-300"], "of real time"),
        (&["--speed", "1e5"], "at most 10000"),
        // found by the fuzz target agent_times: a run of 5e-297 s at that speed is 1 s of
        // real time, but its controller period of 0.01 s would be 2e294 s
        (
            &["--set", "simulation.t_end=5e-297", "--speed", "5e-297"],
            "controller.period) / --speed",
        ),
    ];
    for (extra, expected) in cases {
        let mut all: Vec<&str> = args.iter().map(String::as_str).collect();
        all.extend_from_slice(extra);
        let o = agent_binary(&all);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(expected), "{extra:?}: {stderr}");
        assert!(!trace.exists());
    }
}

#[test]
fn a_run_id_the_wire_cannot_carry_is_refused() {
    let long = "r".repeat(129);
    for (run, fragment) in [
        (long.as_str(), "129 bytes"),
        ("a/b", "'/'"),
        ("", "0 bytes"),
    ] {
        let o = agent_binary(&[
            "agent",
            "scenarios/paper-example2-state.toml",
            "--player",
            "1",
            "--run",
            run,
            "--secret",
            "no-such-secret",
            "--trace",
            "no-such-trace",
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{run:.20}: {stderr}");
        assert!(
            stderr.contains("--run") && stderr.contains(fragment),
            "{stderr}"
        );
    }
}

#[test]
fn an_agent_waiting_for_its_peers_stops_at_once_when_told_to() {
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    // its out-neighbours never come: it would wait 60 s for them
    let (args, _) = agent_args(dir.path(), "1", "alone");
    let child = Command::new(env!("CARGO_BIN_EXE_nashflow-agent"))
        .args(args)
        .current_dir(repo())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let asked = Instant::now();
    let sent = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    assert!(sent.unwrap().success());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{stderr}");
    assert!(
        asked.elapsed() < Duration::from_secs(5),
        "{:?}",
        asked.elapsed()
    );
}
