//! A port that another process binds between the launcher's release and its agent's own bind
//! (the race `nashflow_agent::ports` leaves open, met when many launches share a machine):
//! the launch starts again on fresh ports and gives the run it would have given.

use nashflow::scenario::Problem;
use nashflow_agent::launch::{self, Options, PortTaken};
use std::net::TcpListener;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// A stand-in for the agent binary: at agent 1's first start it writes the port it was given
/// to `port`, waits until `held` says the test has bound it, then runs the real agent, which
/// finds its port taken. Every start of agent 1 adds a line to `starts`.
fn wrapper(dir: &Path) -> std::path::PathBuf {
    let script = format!(
        r#"#!/bin/sh
d='{dir}'
player=; listen=; prev=
for a; do
  [ "$prev" = --player ] && player=$a
  [ "$prev" = --listen ] && listen=$a
  prev=$a
done
if [ "$player" = 1 ]; then
  echo start >> "$d/starts"
  if [ ! -e "$d/port" ]; then
    echo "${{listen##*:}}" > "$d/port.part" && mv "$d/port.part" "$d/port"
    while [ ! -e "$d/held" ]; do sleep 0.01; done
  fi
fi
exec '{real}' "$@"
"#,
        dir = dir.display(),
        real = env!("CARGO_BIN_EXE_nashflow-agent"),
    );
    let path = dir.join("agent.sh");
    std::fs::write(&path, script).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    path
}

/// Binds the port the wrapper reports, as another process would, and keeps it bound.
fn steal(dir: &Path) -> TcpListener {
    let deadline = Instant::now() + Duration::from_secs(60);
    let port = loop {
        if let Ok(text) = std::fs::read_to_string(dir.join("port")) {
            break text.trim().parse::<u16>().unwrap();
        }
        assert!(Instant::now() < deadline, "agent 1 never started");
        std::thread::sleep(Duration::from_millis(5));
    };
    let thief = TcpListener::bind(("127.0.0.1", port)).unwrap();
    std::fs::write(dir.join("held"), "").unwrap();
    thief
}

#[test]
fn a_port_taken_before_its_agent_listens_starts_the_launch_again_on_fresh_ports() {
    let dir = tempfile::tempdir().unwrap();
    let sets = [
        "controller.period=0.01",
        "controller.method=\"exact\"",
        "network.period=0.05",
        "simulation.t_end=2",
        "simulation.samples=41",
    ]
    .map(String::from);
    let scenario = super::repo().join("scenarios/paper-example2-state.toml");
    let problem = Problem::load(&scenario, &sets).unwrap();
    let x_star = nashflow::report::equilibrium(&problem).unwrap().x;
    let stop = AtomicBool::new(false);
    let options = Options::default();
    let exe = wrapper(dir.path());
    let launched = std::thread::scope(|s| {
        let thief = s.spawn(|| steal(dir.path()));
        let launched = launch::launch(&problem, &x_star, &exe, &options, &stop).unwrap();
        drop(thief.join().unwrap());
        launched
    });
    let port: u16 = std::fs::read_to_string(dir.path().join("port"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(launched.taken, [PortTaken { player: 1, port }]);
    let starts = std::fs::read_to_string(dir.path().join("starts")).unwrap();
    assert_eq!(starts.lines().count(), 2, "agent 1 started twice");
    // the same run as a launch that met no thief (lockstep: to the last bit)
    let real = Path::new(env!("CARGO_BIN_EXE_nashflow-agent"));
    let plain = launch::launch(&problem, &x_star, real, &options, &stop).unwrap();
    assert!(plain.taken.is_empty());
    assert_eq!(launched.result.times.len(), 41);
    assert_eq!(launched.result.times, plain.result.times);
    assert_eq!(launched.result.decisions, plain.result.decisions);
    assert_eq!(launched.result.final_state, plain.result.final_state);
}
