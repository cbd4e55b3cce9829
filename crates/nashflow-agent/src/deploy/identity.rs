//! A peer's identity in a run on separate machines: what it reads of the folder `nashflow
//! certs` wrote, checked before any session opens. The CA, its certificate and key and the
//! secret must be readable, and its certificate must carry its name and be valid now, so
//! that an expired certificate is refused at the start with its dates, not by a handshake
//! that fails later.

use super::DeployError;
use super::certs::{COLLECTOR_NAME, player_name};
use super::plan::Plan;
use crate::net::Tls;
use std::path::{Path, PathBuf};

/// The largest certificate or key file read.
const MAX_PEM_BYTES: u64 = 1 << 20;

/// A peer's credentials and the run's secret.
#[derive(Clone, Debug)]
pub struct Identity {
    /// Its credentials for mutual TLS, accepting the plan's players and its collector.
    pub tls: Tls,
    /// The run's secret.
    pub secret: PathBuf,
}

impl Identity {
    /// The identity `name` (`player-I` or `collector`) of `plan` in the folder `dir`.
    ///
    /// # Errors
    /// A file that is missing or cannot be read (named), a certificate that does not parse,
    /// carries another name, or is not valid now (its dates).
    pub fn load(dir: &Path, name: &str, plan: &Plan) -> Result<Identity, DeployError> {
        let file = |f: String| dir.join(f);
        let tls = Tls {
            ca: file("ca.pem".into()),
            certificate: file(format!("{name}.pem")),
            key: file(format!("{name}.key")),
            peers: (1..=plan.players.len())
                .map(player_name)
                .chain(std::iter::once(COLLECTOR_NAME.to_owned()))
                .collect(),
        };
        let secret = file("secret".into());
        let pem = |path: &Path| {
            let text = super::read_bounded(path, MAX_PEM_BYTES, "--certs")?;
            certificate(path, &text, |cert| {
                Ok(cert.public_key().subject_public_key.data.to_vec())
            })
        };
        pem(&tls.ca)?;
        let own = pem(&tls.certificate)?;
        check_key(&tls.key, &own, &tls.certificate)?;
        crate::net::password(&secret)
            .map_err(|e| DeployError::new(&secret, "--certs", e.to_string()))?;
        check_certificate(&tls.certificate, name)?;
        Ok(Identity { tls, secret })
    }
}

/// `look` at the X.509 certificate in the PEM `text` of `path` (a key, or a truncated file,
/// is not one).
fn certificate<T>(
    path: &Path,
    text: &str,
    look: impl FnOnce(&x509_parser::certificate::X509Certificate<'_>) -> Result<T, String>,
) -> Result<T, DeployError> {
    let fail = |why: String| DeployError::new(path, "--certs", why);
    let (_, pem) = x509_parser::pem::parse_x509_pem(text.as_bytes())
        .map_err(|e| fail(format!("not a PEM certificate: {e}")))?;
    if pem.label != "CERTIFICATE" {
        return Err(fail(format!("holds a {}, not a CERTIFICATE", pem.label)));
    }
    let cert = pem
        .parse_x509()
        .map_err(|e| fail(format!("not an X.509 certificate: {e}")))?;
    look(&cert).map_err(fail)
}

/// Refuses a private key at `path` that does not parse (a certificate, a truncated file) or
/// is not the key of the certificate at `certificate`, whose public key is `public`.
fn check_key(path: &Path, public: &[u8], certificate: &Path) -> Result<(), DeployError> {
    use rcgen::PublicKeyData;
    let fail = |why: String| DeployError::new(path, "--certs", why);
    let text = super::read_private(path, MAX_PEM_BYTES, "--certs")?;
    let key =
        rcgen::KeyPair::from_pem(&text).map_err(|e| fail(format!("not a PEM private key: {e}")))?;
    if key.der_bytes() != public {
        return Err(fail(format!(
            "not the key of {}: their public keys differ",
            certificate.display()
        )));
    }
    Ok(())
}

/// Refuses a certificate that does not parse, is not `name`'s, or is not valid now.
fn check_certificate(path: &Path, name: &str) -> Result<(), DeployError> {
    let text = super::read_bounded(path, MAX_PEM_BYTES, "--certs")?;
    certificate(path, &text, |cert| {
        let common_name = cert
            .subject()
            .iter_common_name()
            .next()
            .and_then(|cn| cn.as_str().ok());
        if common_name != Some(name) {
            return Err(format!(
                "the certificate is {}'s, not {name}'s",
                common_name.unwrap_or("nobody")
            ));
        }
        let validity = cert.validity();
        if !validity.is_valid() {
            let date = |t: x509_parser::time::ASN1Time| t.to_rfc2822().unwrap_or_else(|e| e);
            return Err(format!(
                "the certificate is valid from {} to {}, not now: issue the run's certificates again (`nashflow certs`)",
                date(validity.not_before),
                date(validity.not_after)
            ));
        }
        Ok(())
    })
}
