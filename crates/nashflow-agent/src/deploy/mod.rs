//! Agents on separate machines: the deployment plan (which player runs where, `nashflow
//! plan`), the run's certificates for mutual TLS (`nashflow certs`), and the private files
//! both write. See the repository's `docs/deploy.md`.
//!
//! A plan pins one resolved scenario by its sha256, so that every host runs the same game,
//! dynamics, graph and gains; the certificates are signed by a certificate authority made for
//! the one run, whose private key is never written: a run's peers are exactly those it
//! issued.

pub mod certs;
pub mod hosts;
pub mod identity;
pub mod plan;

use std::io::Read;
use std::path::{Path, PathBuf};

/// A file of a deployment that could not be read, written or accepted: the file, the entry
/// (a key, a line, a flag) and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{}: {entry}: {why}", file.display())]
pub struct DeployError {
    /// The file.
    pub file: PathBuf,
    /// The entry in it: a key, a line, a flag.
    pub entry: String,
    /// What is wrong.
    pub why: String,
}

impl DeployError {
    /// An error of `entry` in `file`.
    pub fn new(file: &Path, entry: impl Into<String>, why: impl Into<String>) -> Self {
        DeployError {
            file: file.to_owned(),
            entry: entry.into(),
            why: why.into(),
        }
    }
}

/// Reads the regular file `path` whole, refusing it beyond `max` bytes before reading it
/// ([`crate::files::read`]).
///
/// # Errors
/// A file that cannot be read, is not a regular file, or is larger than `max`.
pub fn read_bounded(path: &Path, max: u64, what: &str) -> Result<String, DeployError> {
    crate::files::read(path, max).map_err(|why| DeployError::new(path, what, why))
}

/// [`read_bounded`] of a private file (a key, a secret): refused when others may read it
/// ([`crate::files::read_private`]).
///
/// # Errors
/// As [`read_bounded`], or its mode.
pub fn read_private(path: &Path, max: u64, what: &str) -> Result<String, DeployError> {
    crate::files::read_private(path, max).map_err(|why| DeployError::new(path, what, why))
}

/// Writes `bytes` to a new file `path`, readable and writable by its owner only from its
/// creation (a key, a secret); an existing file is never overwritten.
///
/// # Errors
/// The file exists or cannot be written.
pub fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut file = options.open(path)?;
    file.write_all(bytes)?;
    file.sync_all()
}

/// Writes a fresh run secret, `nashflow:<64 hex digits from the OS's random source>`, to a
/// new file `path` readable by its owner only (the second factor beside the certificates:
/// zenoh's user/password authentication).
///
/// # Errors
/// The random source cannot be read, or the file cannot be written.
pub fn write_secret(path: &Path) -> std::io::Result<()> {
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    write_private(path, format!("{}:{hex}\n", crate::net::USER).as_bytes())
}
