//! Runs on separate hosts, stood in for by network namespaces ([`super::netns`]): six agents
//! of Example 2, one a host, and the collector on a seventh, all over mutual TLS, equal
//! `nashflow run` byte for byte in lockstep, each agent listening only where the plan says;
//! on the wall clock over QUIC, a link taken down for 5 s is named by its neighbours and
//! survived (over TLS, zenoh 1.10.2's link may not survive it: an ignored test shows it).
//! Skipped (with the reason) where namespaces cannot be made.

use super::agent_binary;
use super::deploy::{EXAMPLE2, reference_run, stderr};
use super::netns::{Hosts, bound_udp, listening};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The hosts, or `None` after saying why the test skips.
fn hosts(n: usize) -> Option<Hosts> {
    match Hosts::new(n) {
        Ok(h) => Some(h),
        Err(why) => {
            eprintln!("skipped: network namespaces cannot be made here ({why})");
            None
        }
    }
}

/// The hosts file of `players` hosts, 10.77.0.1 to 10.77.0.N.
fn hosts_file(players: usize) -> String {
    (1..=players).map(|k| Hosts::address(k) + "\n").collect()
}

/// A scenario with its overrides, as every process of one run is given it.
struct Run {
    scenario: &'static str,
    sets: Vec<String>,
}

impl Run {
    fn new(scenario: &'static str, sets: &[&str]) -> Run {
        let sets = sets.iter().flat_map(|s| ["--set", s]).map(String::from);
        Run {
            scenario,
            sets: sets.collect(),
        }
    }

    /// `plan` over hosts 1 to `players` (`extra`: the collector, the clock) and `certs`,
    /// into `dir`.
    fn plan_and_certs(&self, dir: &Path, players: usize, extra: &[&str]) {
        let hosts = dir.join("hosts.txt");
        std::fs::write(&hosts, hosts_file(players)).unwrap();
        let (plan, certs) = (dir.join("plan.toml"), dir.join("certs"));
        let mut args = vec!["plan", self.scenario];
        args.extend(self.sets.iter().map(String::as_str));
        args.extend(["--hosts", hosts.to_str().unwrap()]);
        args.extend(["--out", plan.to_str().unwrap()]);
        args.extend_from_slice(extra);
        let o = agent_binary(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let o = agent_binary(&[
            "certs",
            plan.to_str().unwrap(),
            "--out",
            certs.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }

    /// The agent binary's `verb` on `host`, with the run's scenario and the plan and
    /// certificates of `dir`.
    fn command(&self, hosts: &Hosts, host: usize, verb: &str, dir: &Path) -> Command {
        let mut cmd = hosts.command(host, Path::new(env!("CARGO_BIN_EXE_nashflow-agent")));
        cmd.args([verb, self.scenario])
            .args(&self.sets)
            .arg("--plan")
            .arg(dir.join("plan.toml"))
            .arg("--certs")
            .arg(dir.join("certs"))
            .stderr(Stdio::piped());
        cmd
    }

    /// Starts an agent on each of hosts 1 to `players`, tracing into `dir`: their indices.
    fn agents(&self, hosts: &mut Hosts, players: usize, dir: &Path) -> Vec<usize> {
        (1..=players)
            .map(|k| {
                let mut cmd = self.command(hosts, k, "agent", dir);
                let trace = dir.join(format!("trace-{k}.cbor"));
                cmd.args(["--player", &k.to_string()])
                    .arg("--trace")
                    .arg(trace);
                hosts.spawn(cmd)
            })
            .collect()
    }

    /// Starts the collector on `host`, writing `dir`/out: its index.
    fn collector(&self, hosts: &mut Hosts, host: usize, dir: &Path) -> usize {
        let mut cmd = self.command(hosts, host, "collect", dir);
        cmd.arg("--out").arg(dir.join("out")).arg("--no-plots");
        hosts.spawn(cmd)
    }
}

/// Waits for the processes `started` of `hosts`, each of which must succeed.
fn succeed(hosts: &mut Hosts, started: &[usize]) {
    for &i in started {
        let status = hosts.child(i).wait().unwrap();
        let mut log = String::new();
        if let Some(mut err) = hosts.child(i).stderr.take() {
            std::io::Read::read_to_string(&mut err, &mut log).unwrap();
        }
        assert!(status.success(), "process {i}: {status}: {log}");
    }
}

/// The collector's `summary.json` in `dir`/out.
fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("out/summary.json")).unwrap()).unwrap()
}

/// What a process listens on (`udp`: its bound UDP sockets; else its listening TCP ones).
fn sockets_of(udp: bool) -> fn(u32) -> Vec<String> {
    if udp { bound_udp } else { listening }
}

/// Waits until process `pid` is in its host's namespace (`ip netns exec` has entered it)
/// and has a listening socket (`udp`: a bound UDP socket), for at most 20 s: what it
/// listens on.
fn listens(pid: u32, udp: bool) -> Vec<String> {
    let deadline = Instant::now() + Duration::from_secs(20);
    let ns = |p: &str| std::fs::read_link(format!("/proc/{p}/ns/net")).ok();
    let sockets = sockets_of(udp);
    loop {
        let moved = ns(&pid.to_string()) != ns("self");
        let found = if moved { sockets(pid) } else { Vec::new() };
        if !found.is_empty() || Instant::now() > deadline {
            return found;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Six hosts with an agent each and a collector on a seventh, lockstep Example 2 over mutual
/// TLS: every process listens only on its plan address (read from /proc), and the
/// collector's `trajectory.csv` is `nashflow run`'s byte for byte.
#[test]
fn six_hosts_and_a_collector_over_mutual_tls_equal_run() {
    let Some(mut hosts) = hosts(7) else { return };
    let dir = tempfile::tempdir().unwrap();
    let sets = [
        "controller.period=0.01",
        "controller.method=\"exact\"",
        "simulation.t_end=2",
    ];
    let run = Run::new(EXAMPLE2, &sets);
    let collector = Hosts::address(7);
    run.plan_and_certs(dir.path(), 6, &["--collector", &collector]);
    let base = nashflow_agent::deploy::plan::DEFAULT_PORT_BASE;
    let agents = run.agents(&mut hosts, 6, dir.path());
    // each agent waits for the collector: it is up and listening now
    for (k, &i) in agents.iter().enumerate() {
        let pid = hosts.child(i).id();
        let place = format!("{}:{}", Hosts::address(k + 1), base + k as u16 + 1);
        assert_eq!(listens(pid, false), vec![place], "agent {}", k + 1);
    }
    let c = run.collector(&mut hosts, 7, dir.path());
    let pid = hosts.child(c).id();
    assert_eq!(
        listens(pid, false),
        vec![format!("{collector}:{base}")],
        "the collector"
    );
    succeed(&mut hosts, &[agents, vec![c]].concat());
    reference_run(&dir.path().join("ref"), &["simulation.t_end=2"]);
    let csv = |f: &str| std::fs::read(dir.path().join(f).join("trajectory.csv")).unwrap();
    assert!(
        csv("out") == csv("ref"),
        "the collector's trajectory.csv is not run's"
    );
}

/// Example 1 on the wall clock (x5), ten hosts and a collector, over QUIC: host 3's link
/// goes down at about t = 20 for 5 s of real time (25 logical s). Player 4, its
/// out-neighbour, names player 3's silence (from when the link's lease ran out to when it
/// came back), no other link stalls for long, every trace reaches the collector, and the
/// formation settles after the link is back. Every UDP socket of an agent is on its own
/// plan address.
#[test]
fn a_link_down_for_five_seconds_is_named_and_survived_over_quic() {
    a_link_down_for_five_seconds_is_named_and_survived("quic");
}

/// The same over TLS.
#[test]
#[ignore = "zenoh 1.10.2's TLS link is unsound on a failing link (eclipse-zenoh/zenoh#2557): over TLS the cut host's data often does not resume and an agent may abort; run with --ignored (issue 31)"]
fn a_link_down_for_five_seconds_is_named_and_survived_over_tls() {
    a_link_down_for_five_seconds_is_named_and_survived("tls");
}

fn a_link_down_for_five_seconds_is_named_and_survived(transport: &str) {
    let Some(mut hosts) = hosts(11) else { return };
    let dir = tempfile::tempdir().unwrap();
    let sets = [
        "controller.period=0.01",
        "controller.method=\"exact\"",
        "network.period=0.01",
        "simulation.t_end=150",
        "simulation.samples=301",
    ];
    let run = Run::new("scenarios/paper-example1-output.toml", &sets);
    let collector = Hosts::address(11);
    let wall = ["--collector", &collector, "--clock", "wall", "--speed", "5"];
    let plan = [&wall[..], &["--transport", transport]].concat();
    run.plan_and_certs(dir.path(), 10, &plan);
    let agents = run.agents(&mut hosts, 10, dir.path());
    let udp = transport == "quic";
    for &i in &agents {
        listens(hosts.child(i).id(), udp);
    }
    let c = run.collector(&mut hosts, 11, dir.path());
    // every agent is up: the start is 1.5 s + 40 ms per player from now, t = 20 4 s later
    std::thread::sleep(Duration::from_millis(1500 + 400 + 4000));
    // every link is up: over QUIC each agent receives on its listener and on one socket at
    // least for those it connects to (the collector among them), all on its own address
    for (k, &i) in agents.iter().enumerate() {
        let pid = hosts.child(i).id();
        let found = sockets_of(udp)(pid);
        let own = format!("{}:", Hosts::address(k + 1));
        assert!(
            found.len() > usize::from(udp) && found.iter().all(|s| s.starts_with(&own)),
            "agent {}: {found:?}",
            k + 1
        );
    }
    hosts.link(3, false);
    std::thread::sleep(Duration::from_secs(5));
    hosts.link(3, true);
    succeed(&mut hosts, &[agents, vec![c]].concat());
    let j = summary(dir.path());
    let distance = j["final"]["distance"].as_f64().unwrap();
    let agents = &j["agents"];
    assert!(
        distance <= 1e-3,
        "the formation to 1e-3 m at the end: {distance}: {agents}"
    );
    let agents = agents.as_array().unwrap();
    let silences = |k: usize| agents[k - 1]["silences"].as_array().unwrap().clone();
    let of_3 = silences(4);
    // the cut first; a link opened twice on its return may blink once more, briefly
    assert!(!of_3.is_empty(), "player 4 names a silence: {}", agents[3]);
    for s in &of_3[1..] {
        let (from, to) = (s["from"].as_f64().unwrap(), s["to"].as_f64());
        assert!(to.is_some_and(|to| to - from < 2.0), "player 4: {s}");
    }
    let (from, to) = (&of_3[0]["from"], &of_3[0]["to"]);
    assert_eq!(of_3[0]["player"], 3);
    // the link's lease (3 s, 15 logical s) runs out after it went down (at about t = 20,
    // later as the start is: the collector gives it once every agent is up); the silence
    // lasts until the link is back, 2 s of real time (10 logical) after the lease ran out
    let from = from.as_f64().unwrap();
    assert!(
        (15.0..50.0).contains(&from),
        "noticed after the cut: {}",
        of_3[0]
    );
    let to = to.as_f64().expect("back before the end");
    assert!(
        to - from > 7.5 && to < 100.0,
        "back after the link: {}",
        of_3[0]
    );
    // player 3 hears from 2 and 8 alone; what it names of them is theirs
    for s in silences(3) {
        assert!([2, 8].contains(&s["player"].as_u64().unwrap()), "{s}");
    }
    // the others name no one for long: the cut link stalled no other
    for k in (1..=10).filter(|&k| k != 3 && k != 4) {
        for s in silences(k) {
            let (from, to) = (s["from"].as_f64().unwrap(), s["to"].as_f64());
            assert!(to.is_some_and(|to| to - from < 15.0), "player {k}: {s}");
        }
    }
}
