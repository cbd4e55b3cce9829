//! A zenoh session without the run's secret (or, over TLS, without the run's certificates)
//! cannot get a message to an agent's session: the
//! transport refuses it before any subscriber sees it. With the secret, the same put arrives
//! (so the test can tell the two apart).

use nashflow_agent::net;
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

fn secret(dir: &Path, name: &str, secret: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, format!("{}:{secret}\n", net::USER)).unwrap();
    let private = std::os::unix::fs::PermissionsExt::from_mode(0o600);
    std::fs::set_permissions(&path, private).unwrap();
    path
}

/// A session connecting to `endpoint` with `secret_file` (and `tls`, if any).
fn session((endpoint, tls): (&str, Option<&net::Tls>), secret_file: &Path) -> zenoh::Session {
    let listen: Vec<String> = match tls {
        None => vec!["tcp/127.0.0.1:0".into()],
        Some(_) => vec![],
    };
    let mut config = net::config(&listen, &[endpoint.into()], secret_file).unwrap();
    if let Some(tls) = tls {
        config = net::with_tls(config, tls).unwrap();
    }
    net::open(config).unwrap()
}

/// Puts `payload` on the key of player `k` every 100 ms for `for_` from a [`session`], and
/// whether the listener's channel got it meanwhile (when `rx` is given: the put stops then).
fn put_for(
    peer: (&str, Option<&net::Tls>),
    (run, k): (&str, usize),
    secret_file: &Path,
    (payload, rx): (&str, Option<&mpsc::Receiver<Vec<u8>>>),
    for_: Duration,
) -> bool {
    let session = session(peer, secret_file);
    let key = net::message_key(run, k);
    let deadline = Instant::now() + for_;
    let mut got = false;
    while Instant::now() < deadline && !got {
        session
            .put(&key, payload.as_bytes().to_vec())
            .wait()
            .unwrap();
        let tick = Duration::from_millis(100);
        match rx {
            Some(rx) => got = rx.recv_timeout(tick).is_ok_and(|p| p == payload.as_bytes()),
            None => std::thread::sleep(tick),
        }
    }
    session.close().wait().unwrap();
    got
}

/// Whether a put from `peer` with `secret_file` reaches the listener's channel `rx` within
/// `for_`.
fn delivered(
    peer: (&str, Option<&net::Tls>),
    to: (&str, usize),
    secret_file: &Path,
    rx: &mpsc::Receiver<Vec<u8>>,
    for_: Duration,
) -> bool {
    put_for(peer, to, secret_file, ("hello", Some(rx)), for_)
}

#[test]
fn a_session_without_the_secret_gets_nothing_through() {
    let dir = tempfile::tempdir().unwrap();
    let right = secret(dir.path(), "right", "0123456789abcdef");
    let wrong = secret(dir.path(), "wrong", "fedcba9876543210");
    let ports = nashflow_agent::ports::Ports::reserve(1).unwrap();
    let endpoint = ports.endpoint(0);
    ports.release(0);
    let listener =
        net::open(net::config(std::slice::from_ref(&endpoint), &[], &right).unwrap()).unwrap();
    let (tx, rx) = mpsc::channel();
    let _sub = listener
        .declare_subscriber(net::message_key("auth-test", 1))
        .callback(move |s| {
            let _ = tx.send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .unwrap();
    assert!(
        !delivered(
            (&endpoint, None),
            ("auth-test", 1),
            &wrong,
            &rx,
            Duration::from_secs(3)
        ),
        "a session with another secret got a message through"
    );
    assert!(
        delivered(
            (&endpoint, None),
            ("auth-test", 1),
            &right,
            &rx,
            Duration::from_secs(20)
        ),
        "the run's own secret must get through"
    );
}

#[test]
fn a_malformed_secret_file_is_refused_with_its_path() {
    let dir = tempfile::tempdir().unwrap();
    for text in ["", "nashflow:", "someone:secret", "nashflow:a\"b"] {
        let path = dir.path().join("bad");
        std::fs::write(&path, text).unwrap();
        let private = std::os::unix::fs::PermissionsExt::from_mode(0o600);
        std::fs::set_permissions(&path, private).unwrap();
        let err = net::config(&[], &[], &path).unwrap_err().to_string();
        assert!(
            err.contains("bad") && err.contains("nashflow:<secret>"),
            "{text:?}: {err}"
        );
    }
    // a good secret others may read, or a device
    let open = secret(dir.path(), "open", "0123");
    let others = std::os::unix::fs::PermissionsExt::from_mode(0o644);
    std::fs::set_permissions(&open, others).unwrap();
    let err = net::config(&[], &[], &open).unwrap_err().to_string();
    assert!(
        err.contains("open") && err.contains("mode is 0644"),
        "{err}"
    );
    let err = net::config(&[], &[], Path::new("/dev/zero"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("/dev/zero: not a regular file"), "{err}");
    let missing = net::config(&[], &[], &dir.path().join("missing")).unwrap_err();
    assert!(missing.to_string().contains("missing"));
}

/// Mutual TLS with the run's certificates (`nashflow certs`), over TCP and over QUIC: a
/// listener with player 1's credentials, accepting players 1 and 2 and the collector, gets
/// a put from player 2 of its run, and nothing from a certificate of another run's CA, from a certificate of its
/// own CA whose name it does not accept (player 3), from a plain TCP session, or from the
/// right certificate without the run's secret.
mod tls {
    use super::*;
    use nashflow_agent::deploy::certs::{self, COLLECTOR_NAME, Validity, player_name};
    use nashflow_agent::deploy::hosts::Host;
    use nashflow_agent::deploy::plan::{Place, Plan, PlanClock, Transport};

    /// A plan of three players and a collector on loopback, at ports from `port`.
    fn plan(port: u16) -> Plan {
        let at = |p: u16| Place {
            host: Host::parse("127.0.0.1").unwrap(),
            port: p,
        };
        Plan {
            scenario: "test.toml".into(),
            scenario_sha256: "0f".repeat(32),
            overrides: vec![],
            clock: PlanClock::Lockstep,
            transport: Transport::Tls,
            collector: at(port),
            players: (1..=3).map(|k| at(port + k)).collect(),
        }
    }

    /// Player `k`'s credentials in `dir`, accepting players 1 and 2 and the collector.
    fn creds(dir: &Path, k: usize) -> net::Tls {
        net::Tls {
            ca: dir.join("ca.pem"),
            certificate: dir.join(format!("{}.pem", player_name(k))),
            key: dir.join(format!("{}.key", player_name(k))),
            peers: vec![player_name(1), player_name(2), COLLECTOR_NAME.into()],
        }
    }

    #[test]
    fn only_the_runs_own_named_peers_with_the_secret_get_through_over_tls() {
        only_the_runs_own_named_peers_with_the_secret_get_through(Transport::Tls);
    }

    #[test]
    fn only_the_runs_own_named_peers_with_the_secret_get_through_over_quic() {
        only_the_runs_own_named_peers_with_the_secret_get_through(Transport::Quic);
    }

    /// The listener on `transport`; the plain session is TCP to the same port either way.
    fn only_the_runs_own_named_peers_with_the_secret_get_through(transport: Transport) {
        let dir = tempfile::tempdir().unwrap();
        let ports = nashflow_agent::ports::Ports::reserve(1).unwrap();
        let tcp = ports.endpoint(0);
        ports.release(0);
        let port: u16 = tcp.rsplit(':').next().unwrap().parse().unwrap();
        let endpoint = format!("{}/127.0.0.1:{port}", transport.name());
        let validity = Validity::days_from_now(1);
        let (run, other) = (dir.path().join("run"), dir.path().join("other"));
        certs::issue(&plan(port - 1), &run, validity).unwrap();
        certs::issue(&plan(port - 1), &other, validity).unwrap();
        let secret_file = run.join("secret");
        let wrong = secret(dir.path(), "wrong", "fedcba9876543210");
        let config = net::config(std::slice::from_ref(&endpoint), &[], &secret_file).unwrap();
        let listener = net::open(net::with_tls(config, &creds(&run, 1)).unwrap()).unwrap();
        let (tx, rx) = mpsc::channel();
        let _sub = listener
            .declare_subscriber(net::message_key("tls-test", 2))
            .callback(move |s| {
                let _ = tx.send(s.payload().to_bytes().into_owned());
            })
            .wait()
            .unwrap();
        // the refused sessions at once, each putting its own name for 3 s; then the
        // listener's channel must hold none of them
        let plain = format!("tcp/127.0.0.1:{port}");
        let cases = [
            (
                "another run's CA",
                &endpoint,
                Some(creds(&other, 2)),
                &secret_file,
            ),
            (
                "a name outside the plan",
                &endpoint,
                Some(creds(&run, 3)),
                &secret_file,
            ),
            (
                "without the secret",
                &endpoint,
                Some(creds(&run, 2)),
                &wrong,
            ),
            ("a plain TCP session", &plain, None, &secret_file),
        ];
        std::thread::scope(|s| {
            for (what, endpoint, tls, secret) in &cases {
                let to = ("tls-test", 2);
                let peer = (endpoint.as_str(), tls.as_ref());
                s.spawn(move || put_for(peer, to, secret, (what, None), Duration::from_secs(3)));
            }
        });
        let through: Vec<String> = rx
            .try_iter()
            .map(|p| String::from_utf8_lossy(&p).into_owned())
            .collect();
        assert!(through.is_empty(), "messages got through from: {through:?}");
        assert!(
            delivered(
                (&endpoint, Some(&creds(&run, 2))),
                ("tls-test", 2),
                &secret_file,
                &rx,
                Duration::from_secs(20)
            ),
            "player 2 of the run, with its secret, must get through"
        );
    }
}
