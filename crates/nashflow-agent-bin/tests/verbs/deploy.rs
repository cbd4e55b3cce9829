//! `nashflow plan` and `nashflow certs`: the plan pins the resolved scenario (its sha256
//! against coreutils' `sha256sum` of the resolved TOML), deals players in turn, and refuses
//! what cannot run; the certificates verify against their CA by openssl, with the plan's
//! names and addresses, keys private, never overwritten.

use super::agent_binary;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Command;

pub(super) const EXAMPLE2: &str = "scenarios/paper-example2-state.toml";

/// `plan` on Example 2 with a digital controller over `hosts`, into `dir`/plan.toml, with
/// `extra` arguments.
pub(super) fn make_plan(dir: &Path, hosts: &str, extra: &[&str]) -> std::process::Output {
    let hosts_file = dir.join("hosts.txt");
    std::fs::write(&hosts_file, hosts).unwrap();
    let out = dir.join("plan.toml");
    let mut args = vec![
        "plan",
        EXAMPLE2,
        "--set",
        "controller.period=0.01",
        "--set",
        "controller.method=\"exact\"",
        "--hosts",
        hosts_file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    agent_binary(&args)
}

/// `plan --out` follows `run`'s rule (issue 49, class 7): it replaces a plan it wrote, but
/// not another file unless `--force`, never its own scenario or hosts file (they were once
/// replaced by the plan), and not a directory; a hosts file that is a device is refused at
/// once with a short message (it once printed 2 MB).
#[test]
fn a_plan_never_overwrites_what_it_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("s.toml");
    std::fs::copy(super::repo().join(EXAMPLE2), &scenario).unwrap();
    let hosts = dir.path().join("hosts.txt");
    std::fs::write(&hosts, "127.0.0.1\n").unwrap();
    let notes = dir.path().join("notes.txt");
    std::fs::write(&notes, "mine\n").unwrap();
    let plan = |hosts: &Path, out: &Path, force: bool| {
        let mut args = vec!["plan", scenario.to_str().unwrap(), "--hosts"];
        args.extend([hosts.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        args.extend([
            "--set",
            "controller.period=0.01",
            "--set",
            "controller.method=\"exact\"",
        ]);
        args.extend(force.then_some("--force"));
        agent_binary(&args)
    };
    let before = std::fs::read(&scenario).unwrap();
    for (hosts, out, force, expected) in [
        (&hosts, &scenario, true, "an input of this command"),
        (&hosts, &hosts, true, "an input of this command"),
        (
            &hosts,
            &notes,
            false,
            "not a plan nashflow wrote: give --force",
        ),
        (&hosts, &dir.path().to_path_buf(), true, "is a directory"),
        (
            &"/dev/zero".into(),
            &dir.path().join("p.toml"),
            false,
            "not a regular file",
        ),
    ] {
        let o = plan(hosts, out, force);
        assert_eq!(o.status.code(), Some(2), "{out:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expected), "{out:?}: {}", stderr(&o));
        assert!(
            stderr(&o).len() < 1000,
            "a short message: {}",
            stderr(&o).len()
        );
    }
    assert_eq!(std::fs::read(&scenario).unwrap(), before);
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "mine\n");
    // with --force the note goes; a plan it wrote is replaced without
    for force in [true, false] {
        let o = plan(&hosts, &notes, force);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    assert!(
        std::fs::read_to_string(&notes)
            .unwrap()
            .contains("scenario_sha256")
    );
}

/// One socket has one spelling in a plan (issue 49, class 10): a collector at
/// `localhost:P`, or `::ffff:127.0.0.1:P`, where player 1 listens at 127.0.0.1:P is refused,
/// and so are hosts that are no one machine's address (a certificate was issued for 0.0.0.0).
#[test]
fn a_plan_compares_sockets_not_spellings_and_refuses_addresses_of_no_machine() {
    let dir = tempfile::tempdir().unwrap();
    for collector in ["localhost:7448", "[::ffff:127.0.0.1]:7448"] {
        let o = make_plan(dir.path(), "127.0.0.1\n", &["--collector", collector]);
        assert_eq!(o.status.code(), Some(2), "{collector}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("that is where player 1 listens"),
            "{}",
            stderr(&o)
        );
    }
    for (host, what) in [
        ("0.0.0.0", "the unspecified address"),
        ("::", "the unspecified address"),
        ("255.255.255.255", "the broadcast address"),
        ("224.0.0.1", "a multicast address"),
    ] {
        let o = make_plan(dir.path(), &format!("{host}\n"), &[]);
        assert_eq!(o.status.code(), Some(2), "{host}: {}", stderr(&o));
        assert!(stderr(&o).contains(what), "{host}: {}", stderr(&o));
    }
}

/// A plan (as [`make_plan`]) and its certificates in `dir`/certs: (plan file, certs folder).
fn plan_and_certs(
    dir: &Path,
    hosts: &str,
    extra: &[&str],
) -> (std::path::PathBuf, std::path::PathBuf) {
    let o = make_plan(dir, hosts, extra);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (plan_file, certs) = (dir.join("plan.toml"), dir.join("certs"));
    let o = agent_binary(&[
        "certs",
        plan_file.to_str().unwrap(),
        "--out",
        certs.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    (plan_file, certs)
}

/// Runs `cmd` and asserts that it exits 2 saying `expected`.
fn refused(mut cmd: Command, expected: &str) {
    let o = cmd.output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(expected), "{}", stderr(&o));
}

pub(super) fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_plan_deals_players_in_turn_and_pins_the_resolved_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let o = make_plan(dir.path(), "# rig\n10.77.0.1\nfd00::2\ngen-3\n", &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("plan.toml")).unwrap();
    let plan: toml::Table = toml::from_str(&text).unwrap();
    let players = plan["players"].as_array().unwrap();
    assert_eq!(players.len(), 6);
    let host = |k: usize| players[k]["host"].as_str().unwrap().to_owned();
    assert_eq!(
        [host(0), host(1), host(2), host(3)],
        ["10.77.0.1", "fd00::2", "gen-3", "10.77.0.1"]
    );
    assert_eq!(players[5]["port"].as_integer(), Some(7453));
    assert_eq!(plan["collector"]["port"].as_integer(), Some(7447));
    assert_eq!(plan["clock"].as_str(), Some("lockstep"));
    // the hash is the resolved scenario's, computed by another implementation
    let overrides = ["controller.period=0.01", "controller.method=\"exact\""].map(String::from);
    let problem =
        nashflow::scenario::Problem::load(&super::repo().join(EXAMPLE2), &overrides).unwrap();
    let resolved = dir.path().join("resolved.toml");
    std::fs::write(&resolved, problem.to_toml()).unwrap();
    let sum = Command::new("sha256sum").arg(&resolved).output().unwrap();
    let sum = String::from_utf8(sum.stdout).unwrap();
    assert_eq!(
        plan["scenario_sha256"].as_str(),
        sum.split_whitespace().next()
    );
    // another override, another hash
    let other = tempfile::tempdir().unwrap();
    let o = make_plan(
        other.path(),
        "10.77.0.1\n",
        &["--set", "simulation.t_end=20"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text2 = std::fs::read_to_string(other.path().join("plan.toml")).unwrap();
    let plan2: toml::Table = toml::from_str(&text2).unwrap();
    assert_ne!(plan2["scenario_sha256"], plan["scenario_sha256"]);
}

#[test]
fn a_plan_refuses_what_cannot_run_before_writing() {
    let cases: [(&str, &[&str], &str); 6] = [
        (
            "10.77.0.1\n",
            &["--speed", "2"],
            "--speed 2: only with --clock wall",
        ),
        (
            "10.77.0.1\n10.77.0.2:80\n",
            &[],
            "hosts.txt: line 2: `10.77.0.2:80`",
        ),
        (
            "10.77.0.1\n",
            &["--port-base", "65530"],
            "--port-base 65530",
        ),
        (
            "10.77.0.1\n",
            &["--collector", "10.77.0.1:7449"],
            "player 2",
        ),
        ("", &[], "hosts.txt: the hosts file: lists no host"),
        (
            "10.77.0.1\n",
            &[
                "--set",
                "network.period=0.05",
                "--set",
                "network.phase={ uniform = [0, 0.05], seed = 1 }",
            ],
            "network.phase",
        ),
    ];
    for (hosts, extra, expected) in cases {
        let dir = tempfile::tempdir().unwrap();
        let o = make_plan(dir.path(), hosts, extra);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expected), "{extra:?}: {}", stderr(&o));
        assert!(!dir.path().join("plan.toml").exists(), "{extra:?}");
    }
    // agents run a digital controller: a scenario without one is refused
    let dir = tempfile::tempdir().unwrap();
    let hosts = dir.path().join("hosts.txt");
    std::fs::write(&hosts, "10.77.0.1\n").unwrap();
    let out = dir.path().join("plan.toml");
    let o = agent_binary(&[
        "plan",
        EXAMPLE2,
        "--hosts",
        hosts.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("controller: agents run a digital controller"),
        "{}",
        stderr(&o)
    );
}

/// `openssl` on `args`: its status and its standard output (None where openssl is missing).
fn openssl(args: &[&str]) -> Option<(bool, String)> {
    let o = Command::new("openssl").args(args).output().ok()?;
    Some((
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned() + &stderr(&o),
    ))
}

#[test]
fn certificates_verify_against_the_runs_ca_with_the_plans_names_and_stay_private() {
    let dir = tempfile::tempdir().unwrap();
    let (plan_file, certs) = plan_and_certs(
        dir.path(),
        "10.77.0.1\nfd00::2\n",
        &["--collector", "10.77.0.9"],
    );
    let mode = |name: &str| {
        std::fs::metadata(certs.join(name))
            .unwrap()
            .permissions()
            .mode()
            & 0o777
    };
    assert_eq!(
        std::fs::metadata(&certs).unwrap().permissions().mode() & 0o777,
        0o700
    );
    let mut names: Vec<String> = std::fs::read_dir(&certs)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names.len(), 1 + 2 * 7 + 1, "{names:?}"); // ca.pem, 6 players and the collector, secret
    assert!(
        !names.iter().any(|n| n.starts_with("ca.") && n != "ca.pem"),
        "the CA's key is never written: {names:?}"
    );
    for name in ["secret", "player-1.key", "player-6.key", "collector.key"] {
        assert_eq!(mode(name), 0o600, "{name}");
    }
    let secret = std::fs::read_to_string(certs.join("secret")).unwrap();
    assert!(
        secret.starts_with("nashflow:") && secret.trim().len() == 9 + 64,
        "{secret}"
    );
    let ca = certs.join("ca.pem");
    let ca = ca.to_str().unwrap();
    let expected = [
        ("player-1", "10.77.0.1"),
        ("player-2", "FD00:0:0:0:0:0:0:2"),
        ("player-5", "10.77.0.1"),
        ("collector", "10.77.0.9"),
    ];
    for (name, address) in expected {
        let pem = certs.join(format!("{name}.pem"));
        let pem = pem.to_str().unwrap();
        let Some((ok, said)) = openssl(&["verify", "-CAfile", ca, pem]) else {
            eprintln!("openssl is not installed: the certificates are not verified");
            return;
        };
        assert!(ok, "{name}: {said}");
        let (_, said) = openssl(&[
            "x509",
            "-in",
            pem,
            "-noout",
            "-subject",
            "-ext",
            "subjectAltName",
        ])
        .unwrap();
        assert!(
            said.contains(&format!("CN = {name}")) || said.contains(&format!("CN={name}")),
            "{name}: {said}"
        );
        assert!(
            said.contains(&format!("IP Address:{address}")),
            "{name}: {said}"
        );
        // the key is the certificate's
        let key = certs.join(format!("{name}.key"));
        let (_, from_key) = openssl(&["pkey", "-in", key.to_str().unwrap(), "-pubout"]).unwrap();
        let (_, from_cert) = openssl(&["x509", "-in", pem, "-noout", "-pubkey"]).unwrap();
        assert_eq!(from_key, from_cert, "{name}");
    }
    // another run's CA does not vouch for this run's players
    let other = tempfile::tempdir().unwrap();
    let other_certs = other.path().join("certs");
    let o = agent_binary(&[
        "certs",
        plan_file.to_str().unwrap(),
        "--out",
        other_certs.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let foreign = other_certs.join("player-1.pem");
    let (ok, _) = openssl(&["verify", "-CAfile", ca, foreign.to_str().unwrap()]).unwrap();
    assert!(!ok, "a certificate of another run's CA verified");
}

#[test]
fn certificates_are_never_overwritten_and_a_bad_plan_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let o = make_plan(dir.path(), "10.77.0.1\n", &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let plan_file = dir.path().join("plan.toml");
    let certs = dir.path().join("certs");
    let args = |days: &str| {
        agent_binary(&[
            "certs",
            plan_file.to_str().unwrap(),
            "--out",
            certs.to_str().unwrap(),
            "--days",
            days,
        ])
    };
    assert_eq!(args("0").status.code(), Some(2));
    assert!(!certs.exists());
    assert_eq!(args("1").status.code(), Some(0));
    let before = std::fs::read(certs.join("player-1.key")).unwrap();
    let o = args("1");
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("exists and is not empty"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(certs.join("player-1.key")).unwrap(), before);
    // a hand-edited plan: the entry is named
    let text = std::fs::read_to_string(&plan_file).unwrap();
    std::fs::write(&plan_file, text.replacen("port = 7449", "port = 7448", 1)).unwrap();
    let fresh = dir.path().join("fresh");
    let o = agent_binary(&[
        "certs",
        plan_file.to_str().unwrap(),
        "--out",
        fresh.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("plan.toml: players[1]: 10.77.0.1:7448 is also player 1's"),
        "{}",
        stderr(&o)
    );
    assert!(!fresh.exists());
}

/// A free port on loopback whose next `n` ports were free a moment ago (a plan's port base).
fn port_base(n: u16) -> u16 {
    for _ in 0..50 {
        let probe = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let base = probe.local_addr().unwrap().port();
        if base > u16::MAX - n - 1 {
            continue;
        }
        let free = (1..=n).all(|k| std::net::TcpListener::bind(("127.0.0.1", base + k)).is_ok());
        if free {
            return base;
        }
    }
    panic!("no {n} free ports in a row on loopback");
}

/// `agent --plan --certs` for player `k` of the plan in `dir`, with `extra` arguments.
fn planned_agent(dir: &Path, k: usize, extra: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_nashflow-agent"));
    let trace = dir.join(format!("trace-{k}.cbor"));
    cmd.current_dir(super::repo())
        .args([
            "agent",
            EXAMPLE2,
            "--set",
            "controller.period=0.01",
            "--set",
            "controller.method=\"exact\"",
        ])
        .args(extra)
        .args(["--player", &k.to_string()])
        .arg("--plan")
        .arg(dir.join("plan.toml"))
        .arg("--certs")
        .arg(dir.join("certs"))
        .arg("--trace")
        .arg(trace);
    cmd
}

/// `collect` for the plan in `dir`, into `dir`/out, with `extra` arguments.
fn collector(dir: &Path, extra: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_nashflow-agent"));
    cmd.current_dir(super::repo())
        .args([
            "collect",
            EXAMPLE2,
            "--set",
            "controller.period=0.01",
            "--set",
            "controller.method=\"exact\"",
        ])
        .args(extra)
        .arg("--plan")
        .arg(dir.join("plan.toml"))
        .arg("--certs")
        .arg(dir.join("certs"))
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--no-plots");
    cmd
}

/// `nashflow run` of Example 2 with the plan's sections and `extra` overrides, in process,
/// into `out`: the reference a run of agents in lockstep equals byte for byte.
pub(super) fn reference_run(out: &Path, extra: &[&str]) {
    let mut overrides = vec!["controller.period=0.01", "controller.method=\"exact\""];
    overrides.extend_from_slice(extra);
    let overrides: Vec<String> = overrides.into_iter().map(String::from).collect();
    let scenario = super::repo().join(EXAMPLE2);
    let out = Some(out.to_path_buf());
    let ran = nashflow_cli::commands::run::run(&scenario, out, &overrides, false, false, true);
    assert!(ran.is_ok(), "{:?}", ran.err().map(|f| f.error));
}

/// Six agents of Example 2 on loopback, each started from the plan and its certificates
/// alone (no --run, --listen, --connect or --secret), run to the end over mutual TLS in
/// lockstep and hand their traces to the collector, whose folder's `trajectory.csv` is
/// `run`'s byte for byte, each agent's clock offsets measured; an agent for another
/// scenario, or with an expired certificate or a missing key, is refused with exit 2 before
/// it opens a session.
#[test]
fn agents_run_from_a_plan_over_mutual_tls_and_refuse_what_does_not_match() {
    let dir = tempfile::tempdir().unwrap();
    let base = port_base(7);
    let extra = [
        "--port-base",
        &base.to_string(),
        "--set",
        "simulation.t_end=2",
    ];
    let (plan_file, certs) = plan_and_certs(dir.path(), "127.0.0.1\n", &extra);
    let t_end = ["--set", "simulation.t_end=2"];
    let mut agents: Vec<_> = (1..=6)
        .map(|k| {
            planned_agent(dir.path(), k, &t_end)
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let o = collector(dir.path(), &t_end).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "collector: {}", stderr(&o));
    for (k, agent) in agents.drain(..).enumerate() {
        let o = agent.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "agent {}: {}", k + 1, stderr(&o));
        assert!(dir.path().join(format!("trace-{}.cbor", k + 1)).is_file());
    }
    reference_run(&dir.path().join("ref"), &["simulation.t_end=2"]);
    let csv = |f: &str| std::fs::read(dir.path().join(f).join("trajectory.csv")).unwrap();
    assert!(
        csv("out") == csv("ref"),
        "the collector's trajectory.csv is not run's"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out/summary.json")).unwrap())
            .unwrap();
    for agent in summary["agents"].as_array().unwrap() {
        let offsets = agent["offsets"].as_array().unwrap();
        // its out-neighbours' and the collector's, one machine: well within a millisecond
        assert!(offsets.iter().any(|o| o["peer"] == "collector"), "{agent}");
        for o in offsets {
            assert!(o["offset"].as_f64().unwrap().abs() < 1e-3, "{o}");
        }
    }
    // another scenario than the plan's
    refused(
        planned_agent(dir.path(), 1, &["--set", "simulation.t_end=3"]),
        "scenario_sha256: the plan is for",
    );
    // a flag the plan gives
    refused(
        planned_agent(
            dir.path(),
            1,
            &["--set", "simulation.t_end=2", "--run", "r1"],
        ),
        "--run: not with --plan",
    );
    // a plant of its own, which a plan has no place for
    let external = [&["--plant", "external"][..], &t_end].concat();
    refused(
        planned_agent(dir.path(), 1, &external),
        "--plant external: not with --plan",
    );
    // a missing key
    std::fs::remove_file(certs.join("player-2.key")).unwrap();
    refused(
        planned_agent(dir.path(), 2, &t_end),
        "player-2.key: --certs: cannot be read",
    );
    // an expired certificate
    let plan = nashflow_agent::deploy::plan::Plan::read(&plan_file).unwrap();
    let expired = dir.path().join("expired");
    let day = time::Duration::days(1);
    let now = time::OffsetDateTime::now_utc();
    let validity = nashflow_agent::deploy::certs::Validity {
        not_before: now - day * 2,
        not_after: now - day,
    };
    nashflow_agent::deploy::certs::issue(&plan, &expired, validity).unwrap();
    std::fs::remove_dir_all(&certs).unwrap();
    std::fs::rename(&expired, &certs).unwrap();
    refused(
        planned_agent(dir.path(), 3, &t_end),
        "player-3.pem: --certs: the certificate is valid from",
    );
    // files that are not regular files, refused at once (a device aborted the agent on an
    // allocation of 4 GiB, a FIFO blocked it in open()), and a key others may read
    let ca = certs.join("ca.pem");
    let ca_bytes = std::fs::read(&ca).unwrap();
    std::fs::remove_file(&ca).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &ca).unwrap();
    let key = certs.join("player-4.key");
    std::fs::remove_file(&key).unwrap();
    assert!(Command::new("mkfifo").arg(&key).status().unwrap().success());
    refused(
        planned_agent(dir.path(), 4, &t_end),
        "ca.pem: --certs: not a regular file",
    );
    std::fs::remove_file(&ca).unwrap();
    std::fs::write(&ca, ca_bytes).unwrap();
    refused(
        planned_agent(dir.path(), 4, &t_end),
        "player-4.key: --certs: not a regular file",
    );
    let key = certs.join("player-5.key");
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    refused(
        planned_agent(dir.path(), 5, &t_end),
        "player-5.key: --certs: its mode is 0644",
    );
}

/// A collector of a wall-clock run whose player 6 never comes up gives up after its
/// patience, names player 6 (and why the others have no trace), writes no folder, and
/// exits 1; an out-of-range patience is refused first.
#[test]
fn a_collector_names_the_agents_it_did_not_hear_from() {
    let dir = tempfile::tempdir().unwrap();
    let base = port_base(7);
    let extra = ["--port-base", &base.to_string(), "--clock", "wall"];
    plan_and_certs(dir.path(), "127.0.0.1\n", &extra);
    let o = collector(dir.path(), &["--patience", "0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--patience 0: expected 1 to"),
        "{}",
        stderr(&o)
    );
    let mut agents: Vec<_> = (1..=5)
        .map(|k| {
            planned_agent(dir.path(), k, &[])
                .stderr(std::process::Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let o = collector(dir.path(), &["--patience", "2"])
        .output()
        .unwrap();
    for agent in &mut agents {
        let _ = agent.kill();
        let _ = agent.wait();
    }
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("player 6: it did not come up within 2 s, so the wall clock never started"),
        "{err}"
    );
    assert!(
        err.contains("player 1: it was up, waiting for a start"),
        "{err}"
    );
    assert!(!dir.path().join("out").exists());
}

/// Credentials that do not fit are named, exit 2, before any session opens (issue 49, class
/// 12; they exited 1 with zenoh's internals): another player's key, a key file holding a
/// certificate, a CA file holding a key, a truncated CA, an empty secret.
#[test]
fn credentials_that_do_not_fit_are_named_before_anything_opens() {
    let dir = tempfile::tempdir().unwrap();
    let (_, certs) = plan_and_certs(dir.path(), "127.0.0.1\n", &[]);
    let file = |name: &str| certs.join(name);
    let read = |name: &str| std::fs::read(file(name)).unwrap();
    let ca = read("ca.pem");
    let key = read("player-1.key");
    let cases: [(&str, Vec<u8>, &str); 5] = [
        (
            "player-1.key",
            read("player-2.key"),
            "player-1.key: --certs: not the key of",
        ),
        (
            "player-1.key",
            read("player-1.pem"),
            "player-1.key: --certs: not a PEM private key",
        ),
        (
            "ca.pem",
            key.clone(),
            "ca.pem: --certs: holds a PRIVATE KEY, not a CERTIFICATE",
        ),
        (
            "ca.pem",
            ca[..ca.len() / 2].to_vec(),
            "ca.pem: --certs: not a",
        ),
        ("secret", Vec::new(), "secret: --certs: the secret file"),
    ];
    for (name, bytes, expected) in cases {
        let original = read(name);
        std::fs::write(file(name), &bytes).unwrap();
        let o = planned_agent(dir.path(), 1, &[]).output().unwrap();
        std::fs::write(file(name), &original).unwrap();
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains(expected), "{name}: {}", stderr(&o));
        assert!(!stderr(&o).contains(".cargo/registry"), "{}", stderr(&o));
    }
}
