//! A launch's run folder: a private temporary folder holding the resolved scenario, a fresh
//! secret (`nashflow:<64 hex digits>`, mode 0600), and each agent's trace and log and each
//! external plant's log. Removed when dropped.

use super::{LaunchError, io};
use nashflow::scenario::Problem;
use std::path::PathBuf;

/// The folder of one launch and what it holds.
pub(super) struct RunFolder {
    dir: tempfile::TempDir,
    /// The resolved scenario every process reads.
    pub(super) scenario: PathBuf,
    /// The run's secret.
    pub(super) secret: PathBuf,
    /// The run's id.
    pub(super) run: String,
}

impl RunFolder {
    /// A new folder for `problem`, with its scenario and secret written.
    pub(super) fn create(problem: &Problem) -> Result<RunFolder, LaunchError> {
        use std::os::unix::fs::PermissionsExt;
        // the owner's alone from its creation: it holds the secret and every trace
        let dir = tempfile::Builder::new()
            .prefix("nashflow-launch-")
            .permissions(std::fs::Permissions::from_mode(0o700))
            .tempdir()
            .map_err(io("creating the run's folder"))?;
        let scenario = dir.path().join("scenario.toml");
        std::fs::write(&scenario, problem.to_toml()).map_err(io("writing the scenario"))?;
        let secret = dir.path().join("secret");
        crate::deploy::write_secret(&secret).map_err(io("writing the run's secret"))?;
        Ok(RunFolder {
            dir,
            scenario,
            secret,
            run: format!("r{}", std::process::id()),
        })
    }

    /// Agent k's trace (0-based k).
    pub(super) fn trace(&self, k: usize) -> PathBuf {
        self.dir.path().join(format!("trace-{}.cbor", k + 1))
    }

    /// Agent k's log.
    pub(super) fn agent_log(&self, k: usize) -> PathBuf {
        self.dir.path().join(format!("agent-{}.log", k + 1))
    }

    /// The log of player k's external plant.
    pub(super) fn plant_log(&self, k: usize) -> PathBuf {
        self.dir.path().join(format!("plant-{}.log", k + 1))
    }
}
