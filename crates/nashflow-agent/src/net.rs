//! The zenoh side of an agent: its session (peer mode, explicit endpoints, no scouting,
//! user/password authentication with the run's secret; across machines also mutual TLS
//! with the run's certificates, [`with_tls`]) and the key expressions of a run.
//!
//! Keys, for run `R` and player k (1-based):
//! - `nashflow/R/msg/k`: k's messages ([`crate::wire`]), one put per send;
//! - `nashflow/R/ready/k`: a liveliness token k declares once its subscribers are in place,
//!   and holds while it runs (its disappearance is k falling silent);
//! - `nashflow/R/plant/k/…`: k's plant when it is another process's ([`crate::plant`]);
//! - across machines, with a collector ([`crate::collect`]): `nashflow/R/trace/k`, k's trace
//!   when it is done, answered on `nashflow/R/receipt/k`; `nashflow/R/collector`, the
//!   collector's liveliness token; `nashflow/R/start`, the wall clock's start it answers
//!   with; and `nashflow/R/clock/NAME`, each peer's clock ([`crate::offset`]).

use std::path::{Path, PathBuf};

/// The key k publishes its messages on.
pub fn message_key(run: &str, k: usize) -> String {
    format!("nashflow/{run}/msg/{k}")
}

/// The key on which player k's agent answers for its last messages (lockstep): a query with
/// the parameter `from=S` gets each one kept with a sequence number from S on.
pub fn recent_key(run: &str, k: usize) -> String {
    format!("nashflow/{run}/recent/{k}")
}

/// The liveliness token of player k.
pub fn ready_key(run: &str, k: usize) -> String {
    format!("nashflow/{run}/ready/{k}")
}

/// Every player's liveliness token.
pub fn ready_keys(run: &str) -> String {
    format!("nashflow/{run}/ready/*")
}

/// The key k's trace goes to the collector on.
pub fn trace_key(run: &str, k: usize) -> String {
    format!("nashflow/{run}/trace/{k}")
}

/// Every player's trace.
pub fn trace_keys(run: &str) -> String {
    format!("nashflow/{run}/trace/*")
}

/// The key the collector answers k's trace on: empty when it took it, otherwise why not.
pub fn receipt_key(run: &str, k: usize) -> String {
    format!("nashflow/{run}/receipt/{k}")
}

/// The collector's liveliness token.
pub fn collector_key(run: &str) -> String {
    format!("nashflow/{run}/collector")
}

/// The collector's answer to when the wall clock starts.
pub fn start_key(run: &str) -> String {
    format!("nashflow/{run}/start")
}

/// The clock of the peer `name` (`player-I`, `collector`).
pub fn clock_key(run: &str, name: &str) -> String {
    format!("nashflow/{run}/clock/{name}")
}

/// Per player (0-based), the lower-numbered neighbours it connects to (an edge in either
/// direction makes two players neighbours), so that each pair of neighbours shares one
/// session, opened by the higher-numbered one.
pub fn connections(graph: &nashflow::graph::Digraph) -> Vec<Vec<usize>> {
    let mut peers = vec![Vec::new(); graph.players()];
    for e in graph.edges() {
        let (a, b) = (e.from.index(), e.to.index());
        let (a, b) = (a.max(b), a.min(b));
        if !peers[a].contains(&b) {
            peers[a].push(b);
        }
    }
    peers
}

/// The largest secret file read.
const MAX_SECRET_BYTES: u64 = 4096;

/// The largest certificate or key file handed to zenoh.
const MAX_PEM_BYTES: u64 = 1 << 20;

/// The password of the secret file `secret_file`: its one line `nashflow:<secret>` (a
/// private file, read through the bounded reader).
///
/// # Errors
/// A secret file that is unreadable, not private, or malformed.
pub fn password(secret_file: &Path) -> Result<String, NetError> {
    let secret = |why: String| NetError::Secret {
        path: secret_file.display().to_string(),
        why,
    };
    let text = crate::files::read_private(secret_file, MAX_SECRET_BYTES).map_err(secret)?;
    text.trim_end()
        .strip_prefix(&format!("{USER}:"))
        .filter(|p| !p.is_empty() && !p.contains(['\n', '"', '\\']))
        .map(str::to_owned)
        .ok_or_else(|| secret(format!("expected one line `{USER}:<secret>`")))
}

/// The user name of a run's credentials (the secret is the password).
pub const USER: &str = "nashflow";

/// Why a session could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The secret file could not be read or is not `user:password`.
    #[error("the secret file {path}: {why}")]
    Secret {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// A certificate or key file could not be read.
    #[error("{path}: {why}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// zenoh refused the configuration or could not open the session.
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// The session configuration: peer mode, listening on `listen`, connecting to `connect`, no
/// multicast scouting and no gossip (so a session meets only the endpoints it is given), and
/// user/password authentication from `secret_file` (one line `nashflow:<secret>`, which is
/// also the dictionary every peer is checked against).
///
/// # Errors
/// A secret file that is unreadable or malformed, or a configuration zenoh refuses.
pub fn config(
    listen: &[String],
    connect: &[String],
    secret_file: &Path,
) -> Result<zenoh::Config, NetError> {
    let secret = |why: String| NetError::Secret {
        path: secret_file.display().to_string(),
        why,
    };
    let password = password(secret_file)?;
    let json = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| NetError::Zenoh(format!("{key}: {e}")))
    };
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "listen/endpoints", json(listen))?;
    set(&mut c, "connect/endpoints", json(connect))?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    set(&mut c, "transport/auth/usrpwd/user", format!("\"{USER}\""))?;
    set(
        &mut c,
        "transport/auth/usrpwd/password",
        format!("\"{password}\""),
    )?;
    let dictionary = serde_json::to_string(&secret_file.display().to_string())
        .map_err(|e| secret(e.to_string()))?;
    set(&mut c, "transport/auth/usrpwd/dictionary_file", dictionary)?;
    Ok(c)
}

/// A peer's credentials for mutual TLS, as `nashflow certs` writes them
/// ([`crate::deploy::certs`]), and the certificate names it talks to.
#[derive(Clone, Debug)]
pub struct Tls {
    /// The run's certificate authority (`ca.pem`).
    pub ca: PathBuf,
    /// This peer's certificate (`player-I.pem`, `collector.pem`).
    pub certificate: PathBuf,
    /// This peer's private key (`player-I.key`, `collector.key`).
    pub key: PathBuf,
    /// The certificate common names of the peers it exchanges anything with: the plan's
    /// players and its collector.
    pub peers: Vec<String>,
}

/// The message kinds of zenoh's access control: every one is allowed between the run's
/// peers on the run's keys, none otherwise.
const ACL_MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// How long a link across machines may carry nothing before it is closed, on the wall
/// clock (zenoh's lease, 10 s by default; four keep-alives are sent within it).
pub const LINK_LEASE_MS: u64 = 3000;

/// `config` with links that close after carrying nothing, not even a keep-alive, for
/// `lease_ms`: a cut cable then shows as its peers falling silent that long after, and the
/// connecting side opens the link again when the network is back. For the wall clock only:
/// in lockstep a link closed under load loses the messages on it, and every agent waits for
/// them; zenoh's longer default is kept there.
///
/// # Errors
/// A configuration zenoh refuses.
pub fn with_lease(mut c: zenoh::Config, lease_ms: u64) -> Result<zenoh::Config, NetError> {
    for (key, value) in [
        ("transport/link/tx/lease", lease_ms.to_string()),
        ("transport/link/tx/keep_alive", "4".to_owned()),
    ] {
        c.insert_json5(key, &value)
            .map_err(|e| NetError::Zenoh(format!("{key}: {e}")))?;
    }
    Ok(c)
}

/// `config` over mutual TLS with `tls`: every link is TLS, the peer's certificate must be
/// signed by the run's CA (both ways: `enable_mtls`) and, on connecting, name the address
/// connected to; a link closes when a certificate expires; and zenoh's access control,
/// denying by default, lets messages (`nashflow/**`) in and out only for peers whose
/// certificate's common name is one of `tls.peers`. The endpoints must be `tls/…`.
///
/// # Errors
/// A configuration zenoh refuses.
pub fn with_tls(mut c: zenoh::Config, tls: &Tls) -> Result<zenoh::Config, NetError> {
    // zenoh is handed the bytes, read once through the bounded reader, not the paths (it
    // would read them again, with no bound)
    let pem = |p: &Path, private: bool| {
        let read = match private {
            true => crate::files::read_private(p, MAX_PEM_BYTES),
            false => crate::files::read(p, MAX_PEM_BYTES),
        };
        let text = read.map_err(|why| NetError::File {
            path: p.display().to_string(),
            why,
        })?;
        use base64::Engine;
        let encoded = base64::engine::general_purpose::STANDARD.encode(text);
        Ok::<_, NetError>(serde_json::Value::String(encoded).to_string())
    };
    let (ca, key, certificate) = (
        pem(&tls.ca, false)?,
        pem(&tls.key, true)?,
        pem(&tls.certificate, false)?,
    );
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| NetError::Zenoh(format!("{key}: {e}")))
    };
    let link = "transport/link/tls";
    set(&format!("{link}/root_ca_certificate_base64"), ca)?;
    for side in ["listen", "connect"] {
        set(&format!("{link}/{side}_private_key_base64"), key.clone())?;
        set(
            &format!("{link}/{side}_certificate_base64"),
            certificate.clone(),
        )?;
    }
    set(&format!("{link}/enable_mtls"), "true".into())?;
    set(&format!("{link}/verify_name_on_connect"), "true".into())?;
    set(&format!("{link}/close_link_on_expiration"), "true".into())?;
    let acl = serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [{
            "id": "run",
            "messages": ACL_MESSAGES,
            "flows": ["egress", "ingress"],
            "permission": "allow",
            "key_exprs": ["nashflow/**"],
        }],
        "subjects": [{ "id": "peers", "cert_common_names": tls.peers }],
        "policies": [{ "rules": ["run"], "subjects": ["peers"] }],
    });
    set("access_control", acl.to_string())?;
    Ok(c)
}

/// Opens a session with `config`.
///
/// # Errors
/// zenoh's, as text.
pub fn open(config: zenoh::Config) -> Result<zenoh::Session, NetError> {
    use zenoh::Wait;
    zenoh::open(config)
        .wait()
        .map_err(|e| NetError::Zenoh(e.to_string()))
}

/// Why [`wait_for_tokens`] gave up.
#[derive(Debug, Clone, PartialEq)]
pub enum Unmet {
    /// The keys still missing at the end of its patience (a failed query counts as nothing
    /// found).
    Missing(Vec<String>),
    /// Told to stop (the stop flag was set).
    Stopped,
}

/// Waits until the liveliness tokens `keys` (all matched by `query`) are declared, for at
/// most `patience`, looking at `stop` at every query (half a second at most).
///
/// # Errors
/// What was not met.
pub fn wait_for_tokens(
    session: &zenoh::Session,
    (query, mut keys): (&str, Vec<String>),
    patience: std::time::Duration,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<(), Unmet> {
    use std::sync::atomic::Ordering;
    use std::time::{Duration, Instant};
    use zenoh::Wait;
    let deadline = Instant::now() + patience;
    while !keys.is_empty() {
        if stop.load(Ordering::Relaxed) {
            return Err(Unmet::Stopped);
        }
        let replies = session
            .liveliness()
            .get(query)
            .timeout(Duration::from_millis(500))
            .wait();
        if let Ok(replies) = replies {
            while let Ok(reply) = replies.recv() {
                if let Ok(sample) = reply.result() {
                    let key = sample.key_expr().as_str();
                    keys.retain(|k| k != key);
                }
            }
        }
        if keys.is_empty() {
            break;
        }
        if Instant::now() > deadline {
            return Err(Unmet::Missing(keys));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
