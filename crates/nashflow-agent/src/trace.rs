//! What an agent leaves behind for its launcher: its own states on the run's output grid and
//! its counters, in one CBOR file written whole (to a temporary name, then renamed).

use serde::{Deserialize, Serialize};
use std::path::Path;

/// One agent's record of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// The player (1-based).
    pub player: u32,
    /// Times of the output grid reached.
    pub times: Vec<f64>,
    /// The player's own state at each time (plant, y_i, x̂^i, observer as ζ), concatenated.
    pub rows: Vec<f64>,
    /// Controller samples taken.
    pub samples: u64,
    /// Integrator counters: steps, rejected, right-hand sides, Jacobians, JVPs.
    pub solver: [u64; 5],
    /// Messages published.
    pub sent: u64,
    /// Messages accepted from in-neighbours.
    pub received: u64,
    /// Messages accepted but older than the one held.
    pub stale: u64,
    /// Messages that arrived and passed the wire checks (wall clock).
    pub arrived: u64,
    /// Of those, dropped by the injected loss (wall clock).
    pub lost: u64,
    /// Samples that started more than a period late (wall clock: the agent fell behind).
    pub overruns: u64,
    /// Messages dropped by the wire checks, by reason (name, count).
    pub dropped: Vec<(String, u64)>,
    /// Σ over samples and active in-edges of the age of the held message, and the count.
    pub age_sum: f64,
    /// The number of terms of `age_sum`.
    pub age_count: u64,
    /// The largest age.
    pub max_age: f64,
    /// Why the agent stopped before the end, if it did.
    pub stopped: Option<String>,
    /// Wall-clock seconds of the loop.
    pub wall_seconds: f64,
    /// Lockstep rounds completed.
    pub rounds: u64,
    /// Resident memory at the end (kB, from /proc/self/status), 0 if unknown.
    pub rss_kb: u64,
}

impl Trace {
    /// Writes the trace to `path` whole: to `path.tmp`, then renamed over `path`.
    ///
    /// # Errors
    /// The file system's.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let tmp = path.with_extension("tmp");
        let mut bytes = Vec::new();
        ciborium::into_writer(self, &mut bytes).map_err(std::io::Error::other)?;
        std::fs::write(&tmp, bytes)?;
        std::fs::rename(&tmp, path)
    }

    /// Reads a trace written by [`Trace::write`].
    ///
    /// # Errors
    /// The file system's, or a file that is not a trace.
    pub fn read(path: &Path) -> std::io::Result<Trace> {
        let bytes = std::fs::read(path)?;
        ciborium::from_reader(bytes.as_slice()).map_err(std::io::Error::other)
    }
}

/// This process's resident memory in kB (Linux), 0 where unknown.
pub fn resident_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        })
        .unwrap_or(0)
}
