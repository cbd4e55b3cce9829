//! A zenoh session without the run's secret cannot get a message to an agent's session: the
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
    path
}

/// Puts on `key` from a session connecting to `endpoint` with `secret_file` for `for_`,
/// and whether the listener's channel got one.
fn delivered(
    endpoint: &str,
    secret_file: &Path,
    rx: &mpsc::Receiver<Vec<u8>>,
    for_: Duration,
) -> bool {
    let config = net::config(&["tcp/127.0.0.1:0".into()], &[endpoint.into()], secret_file).unwrap();
    let session = net::open(config).unwrap();
    let key = net::message_key("auth-test", 1);
    let deadline = Instant::now() + for_;
    let mut got = false;
    while Instant::now() < deadline && !got {
        session.put(&key, b"hello".to_vec()).wait().unwrap();
        got = rx.recv_timeout(Duration::from_millis(100)).is_ok();
    }
    session.close().wait().unwrap();
    got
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
        !delivered(&endpoint, &wrong, &rx, Duration::from_secs(3)),
        "a session with another secret got a message through"
    );
    assert!(
        delivered(&endpoint, &right, &rx, Duration::from_secs(20)),
        "the run's own secret must get through"
    );
}

#[test]
fn a_malformed_secret_file_is_refused_with_its_path() {
    let dir = tempfile::tempdir().unwrap();
    for text in ["", "nashflow:", "someone:secret", "nashflow:a\"b"] {
        let path = dir.path().join("bad");
        std::fs::write(&path, text).unwrap();
        let err = net::config(&[], &[], &path).unwrap_err().to_string();
        assert!(
            err.contains("bad") && err.contains("nashflow:<secret>"),
            "{text:?}: {err}"
        );
    }
    let missing = net::config(&[], &[], &dir.path().join("missing")).unwrap_err();
    assert!(missing.to_string().contains("missing"));
}
