//! Across hosts ([`super::netns`]), each its own test: a peer listening as player 1 of a
//! plan, as an agent does, gets nothing from a peer on another host that has a certificate of
//! another CA, one of the run's CA under a name outside the plan, plain TCP, or the wrong
//! secret; in each test the same put from player 2 with the run's credentials gets through,
//! so the test can tell the two apart. The peers are the example `mesh_probe`, which opens
//! its session as an agent does.

use super::netns::Hosts;
use nashflow_agent::deploy::certs::{self, Validity};
use nashflow_agent::deploy::plan::{Place, Plan};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

/// The example probe, built beside the binary by `cargo test`.
fn probe() -> PathBuf {
    let exe = Path::new(env!("CARGO_BIN_EXE_nashflow-agent"));
    let path = exe.parent().unwrap().join("examples/mesh_probe");
    assert!(
        path.exists(),
        "{} is built by `cargo test` (or `cargo build --release --examples -p nashflow-agent-bin`)",
        path.display()
    );
    path
}

/// Two hosts, a plan of Example 2 whose player 1 is on host 1 and player 2 on host 2, its
/// certificates in `dir`/certs; `None` where namespaces cannot be made.
fn setup(dir: &Path) -> Option<(Hosts, Plan)> {
    let hosts = match Hosts::new(2) {
        Ok(h) => h,
        Err(why) => {
            eprintln!("skipped: network namespaces cannot be made here ({why})");
            return None;
        }
    };
    let o = super::deploy::make_plan(
        dir,
        &format!("{}\n{}\n", Hosts::address(1), Hosts::address(2)),
        &[],
    );
    assert!(o.status.success(), "{}", super::deploy::stderr(&o));
    let plan_file = dir.join("plan.toml");
    let plan = Plan::read(&plan_file).unwrap();
    certs::issue(&plan, &dir.join("certs"), Validity::days_from_now(1)).unwrap();
    Some((hosts, plan))
}

/// The probe's arguments for identity `name` of the plan `plan` with the certificates in
/// `certs`, and `extra`.
fn identity(plan: &Path, certs: &Path, name: &str, extra: &[&str]) -> Vec<String> {
    let (plan, certs) = (plan.to_str().unwrap(), certs.to_str().unwrap());
    let args = ["--plan", plan, "--certs", certs, "--name", name];
    args.iter().chain(extra).map(|a| a.to_string()).collect()
}

/// Player 1 listening on host 1 for 8 s while `intruder` (probe arguments before `put`) and
/// then player 2 with the run's credentials put from host 2: what player 1 printed.
fn heard(hosts: &mut Hosts, dir: &Path, intruder: &[String]) -> String {
    let run = |hosts: &Hosts, host: usize, args: &[String]| {
        let mut cmd = hosts.command(host, &probe());
        cmd.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
        cmd
    };
    let (plan, certs) = (dir.join("plan.toml"), dir.join("certs"));
    let own = |name| identity(&plan, &certs, name, &[]);
    let listen = [own("player-1"), strings(&["listen", "--for", "8"])].concat();
    let listener = hosts.spawn(run(hosts, 1, &listen));
    std::thread::sleep(Duration::from_millis(500));
    let port = nashflow_agent::deploy::plan::DEFAULT_PORT_BASE + 1;
    let to = format!("{}:{port}", Hosts::address(1));
    let put = strings(&["--to", &to, "put", "--for", "3"]);
    let intruding = [intruder, &put, &strings(&["--tag", "intruder"])].concat();
    let o = run(hosts, 2, &intruding).output().unwrap();
    eprintln!("intruder: {}", String::from_utf8_lossy(&o.stderr));
    let legit = [own("player-2"), put, strings(&["--tag", "legit"])].concat();
    let o = run(hosts, 2, &legit).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let child = hosts.child(listener);
    let status = child.wait().unwrap();
    let mut out = String::new();
    std::io::Read::read_to_string(child.stdout.as_mut().unwrap(), &mut out).unwrap();
    assert!(status.success(), "the listener: {status}");
    out
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

/// What got through, checked: the run's own put did, the intruder's did not.
fn refused(out: &str) {
    assert!(
        out.contains("legit"),
        "player 2's own put did not get through: {out}"
    );
    assert!(!out.contains("intruder"), "the intruder got through: {out}");
}

#[test]
fn a_certificate_of_another_ca_is_refused_across_hosts() {
    let dir = tempfile::tempdir().unwrap();
    let Some((mut hosts, plan)) = setup(dir.path()) else {
        return;
    };
    let other = dir.path().join("other");
    certs::issue(&plan, &other, Validity::days_from_now(1)).unwrap();
    // another CA's player-2, and the run's own secret
    std::fs::copy(dir.path().join("certs/secret"), other.join("secret")).unwrap();
    let intruder = identity(&dir.path().join("plan.toml"), &other, "player-2", &[]);
    refused(&heard(&mut hosts, dir.path(), &intruder));
}

#[test]
fn a_name_outside_the_plan_is_refused_across_hosts() {
    let dir = tempfile::tempdir().unwrap();
    let Some((mut hosts, plan)) = setup(dir.path()) else {
        return;
    };
    // the run's CA signs a seventh player the plan does not have: certificates of a plan
    // with one more place, all of one CA; the listener's plan is the six-player one
    let mut wider = plan.clone();
    let extra = Place::parse(&format!("{}:9999", Hosts::address(2)), 0).unwrap();
    wider.players.push(extra);
    let wide = dir.path().join("wide");
    certs::issue(&wider, &wide, Validity::days_from_now(1)).unwrap();
    std::fs::write(dir.path().join("wide.toml"), wider.to_toml()).unwrap();
    for f in [
        "ca.pem",
        "secret",
        "player-1.pem",
        "player-1.key",
        "player-2.pem",
        "player-2.key",
    ] {
        std::fs::copy(wide.join(f), dir.path().join("certs").join(f)).unwrap();
    }
    let intruder = identity(&dir.path().join("wide.toml"), &wide, "player-7", &[]);
    refused(&heard(&mut hosts, dir.path(), &intruder));
}

#[test]
fn a_plain_tcp_session_is_refused_across_hosts() {
    let dir = tempfile::tempdir().unwrap();
    let Some((mut hosts, _)) = setup(dir.path()) else {
        return;
    };
    let (plan, certs) = (dir.path().join("plan.toml"), dir.path().join("certs"));
    let intruder = identity(&plan, &certs, "player-2", &["--plain"]);
    refused(&heard(&mut hosts, dir.path(), &intruder));
}

#[test]
fn a_session_without_the_secret_is_refused_across_hosts() {
    let dir = tempfile::tempdir().unwrap();
    let Some((mut hosts, _)) = setup(dir.path()) else {
        return;
    };
    let wrong = dir.path().join("wrong-secret");
    std::fs::write(
        &wrong,
        "nashflow:0000000000000000000000000000000000000000000000000000000000000000\n",
    )
    .unwrap();
    let (plan, certs) = (dir.path().join("plan.toml"), dir.path().join("certs"));
    let intruder = identity(
        &plan,
        &certs,
        "player-2",
        &["--secret", wrong.to_str().unwrap()],
    );
    refused(&heard(&mut hosts, dir.path(), &intruder));
}
