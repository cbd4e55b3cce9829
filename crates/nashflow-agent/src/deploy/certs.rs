//! The run's certificates for mutual TLS (`nashflow certs`): a certificate authority made for
//! the one run, and for each player and for the collector a key pair and a certificate it
//! signed, named `player-I` or `collector` (the certificate's common name, which the agents
//! check) and valid for the address the plan gives it (its subject alternative name, which
//! TLS checks against the address it connects to). Keys are ECDSA P-256 (rcgen, on ring:
//! the crypto provider zenoh's TLS transport uses). The authority's private key is never
//! written: nobody can add a peer to a run after its certificates are issued.
//!
//! Written into one folder, whole or not at all, readable by its owner only:
//! `ca.pem`; `player-I.pem` and `player-I.key` for each player I; `collector.pem` and
//! `collector.key`; `secret`, the run's secret (the second factor: zenoh's user/password
//! authentication).

use super::plan::{Place, Plan};
use super::{DeployError, write_private, write_secret};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::path::Path;
use time::{Duration, OffsetDateTime};

/// The default validity of a run's certificates, in days.
pub const DEFAULT_DAYS: i64 = 30;

/// The longest validity `--days` may ask for (ten years).
pub const MAX_DAYS: i64 = 3650;

/// When a run's certificates are valid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Validity {
    /// Not before.
    pub not_before: OffsetDateTime,
    /// Not after.
    pub not_after: OffsetDateTime,
}

impl Validity {
    /// From an hour ago (clocks differ between hosts) for `days` days.
    pub fn days_from_now(days: i64) -> Validity {
        let now = OffsetDateTime::now_utc();
        Validity {
            not_before: now - Duration::hours(1),
            not_after: now + Duration::days(days),
        }
    }
}

/// The certificate name of player `player` (1-based).
pub fn player_name(player: usize) -> String {
    format!("player-{player}")
}

/// The certificate name of the collector.
pub const COLLECTOR_NAME: &str = "collector";

/// Issues the run's certificates for `plan` into the folder `dir` (created; an existing one
/// must be empty), whole or not at all.
///
/// # Errors
/// A folder that exists and is not empty, or that cannot be written; a certificate that
/// cannot be made (a failure of the crypto library).
pub fn issue(plan: &Plan, dir: &Path, validity: Validity) -> Result<(), DeployError> {
    let fail = |why: String| DeployError::new(dir, "--out", why);
    if let Ok(mut entries) = std::fs::read_dir(dir)
        && entries.next().is_some()
    {
        return Err(fail(
            "exists and is not empty: a run's certificates are never overwritten".into(),
        ));
    }
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    use std::os::unix::fs::PermissionsExt;
    let partial = tempfile::Builder::new()
        .prefix(".nashflow-certs-")
        .permissions(std::fs::Permissions::from_mode(0o700))
        .tempdir_in(parent)
        .map_err(|e| fail(format!("cannot create a folder beside it: {e}")))?;
    write_all(plan, partial.path(), validity).map_err(fail)?;
    // an empty folder is replaced, a missing one made: rename(2) either way
    std::fs::rename(partial.path(), dir).map_err(|e| fail(format!("cannot be written: {e}")))?;
    // renamed: nothing left to remove
    let _ = partial.keep();
    Ok(())
}

/// Every file of [`issue`] into `dir`.
fn write_all(plan: &Plan, dir: &Path, validity: Validity) -> Result<(), String> {
    let crypto = |e: rcgen::Error| format!("making a certificate: {e}");
    let write = |name: &str, bytes: &[u8], private: bool| {
        let path = dir.join(name);
        match private {
            true => write_private(&path, bytes),
            false => std::fs::write(&path, bytes),
        }
        .map_err(|e| format!("writing {name}: {e}"))
    };
    let ca_key = KeyPair::generate().map_err(crypto)?;
    let mut ca = CertificateParams::default();
    let short = &plan.scenario_sha256[..12];
    ca.distinguished_name
        .push(DnType::CommonName, format!("nashflow run {short} CA"));
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    (ca.not_before, ca.not_after) = (validity.not_before, validity.not_after);
    let ca_cert = ca.self_signed(&ca_key).map_err(crypto)?;
    write("ca.pem", ca_cert.pem().as_bytes(), false)?;
    let issuer = Issuer::new(ca, ca_key);
    let peers = (plan.players.iter().enumerate())
        .map(|(k, place)| (player_name(k + 1), place))
        .chain(std::iter::once((
            COLLECTOR_NAME.to_owned(),
            &plan.collector,
        )));
    for (name, place) in peers {
        let (cert, key) = leaf(&name, place, validity, &issuer).map_err(crypto)?;
        write(&format!("{name}.pem"), cert.as_bytes(), false)?;
        write(&format!("{name}.key"), key.as_bytes(), true)?;
    }
    write_secret(&dir.join("secret")).map_err(|e| format!("writing secret: {e}"))
}

/// A peer's certificate and key (PEM): common name `name`, valid for its address, for both
/// ends of a TLS connection (peers listen and connect).
fn leaf(
    name: &str,
    place: &Place,
    validity: Validity,
    issuer: &Issuer<'_, KeyPair>,
) -> Result<(String, String), rcgen::Error> {
    let key = KeyPair::generate()?;
    let mut params = CertificateParams::new(vec![place.host.to_string()])?;
    params.distinguished_name.push(DnType::CommonName, name);
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    params.use_authority_key_identifier_extension = true;
    (params.not_before, params.not_after) = (validity.not_before, validity.not_after);
    let cert = params.signed_by(&key, issuer)?;
    Ok((cert.pem(), key.serialize_pem()))
}
