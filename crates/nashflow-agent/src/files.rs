//! The files an agent, a plant, the collector and the deployment verbs read (plans, hosts,
//! certificates, keys, secrets): one bounded reader for all of them, the library's
//! ([`nashflow::scenario::read_text`]: regular files only, checked before the file is opened,
//! so a FIFO cannot block and a device cannot stream forever; at most the bound read), and
//! private files (keys, secrets) refused when anyone but their owner may read or write them,
//! as ssh refuses an unprotected private key.

use std::path::Path;

/// The text of the regular file at `path`, at most `max` bytes.
///
/// # Errors
/// Why not: not a regular file, too large, unreadable or not UTF-8.
pub fn read(path: &Path, max: u64) -> Result<String, String> {
    std::fs::metadata(path).map_err(|e| format!("cannot be read: {e}"))?;
    nashflow::scenario::read_text(path, max)
}

/// [`read`] of a private file (a key, a secret): refused when its mode lets anyone but its
/// owner read or write it.
///
/// # Errors
/// As [`read`], or the mode, named, with the fix.
pub fn read_private(path: &Path, max: u64) -> Result<String, String> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let meta = std::fs::metadata(path).map_err(|e| format!("cannot be read: {e}"))?;
        let mode = meta.permissions().mode();
        if meta.is_file() && mode & 0o077 != 0 {
            return Err(format!(
                "its mode is {:04o}: others may read it; it must be private to its owner \
                 (chmod 600)",
                mode & 0o7777
            ));
        }
    }
    read(path, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_fifos_and_open_private_files_are_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("ca.pem");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        assert_eq!(read(&link, 1 << 20).unwrap_err(), "not a regular file");
        let fifo = dir.path().join("key");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        assert_eq!(
            read_private(&fifo, 1 << 20).unwrap_err(),
            "not a regular file"
        );
        let big = dir.path().join("big");
        std::fs::write(&big, vec![b'a'; 2049]).unwrap();
        assert!(
            read(&big, 2048)
                .unwrap_err()
                .contains("above the limit of 2048")
        );
        let secret = dir.path().join("secret");
        std::fs::write(&secret, "nashflow:x\n").unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&secret, std::fs::Permissions::from_mode(0o644)).unwrap();
        let open = read_private(&secret, 64).unwrap_err();
        assert!(
            open.contains("mode is 0644") && open.contains("chmod 600"),
            "{open}"
        );
        std::fs::set_permissions(&secret, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(read_private(&secret, 64).unwrap(), "nashflow:x\n");
    }
}
