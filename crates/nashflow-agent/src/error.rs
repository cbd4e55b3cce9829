//! What stops an agent, and how long it waits before it says so.

use crate::net::NetError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How long an agent waits for a message or a peer before it gives up.
pub const PATIENCE: Duration = Duration::from_secs(60);

/// Messages from one sender queued ahead of their sample, at most.
pub const MAX_QUEUED: usize = 4096;

/// Why an agent could not run.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The scenario does not suit agents (named key, what is wrong).
    #[error("{key}: {why}")]
    Scenario {
        /// The key.
        key: &'static str,
        /// What is wrong.
        why: String,
    },
    /// `--player` out of range.
    #[error("--player {0}: the scenario has players 1 to {1}")]
    Player(usize, usize),
    /// The session.
    #[error(transparent)]
    Net(#[from] NetError),
    /// No word from a peer in time.
    #[error("player {player}: {what} within {secs} s", secs = PATIENCE.as_secs())]
    Silent {
        /// This agent's player.
        player: usize,
        /// What did not come.
        what: String,
    },
    /// The plant (external, or a plant process's own) failed.
    #[error("player {player}: {why}")]
    Plant {
        /// The player.
        player: usize,
        /// What went wrong.
        why: String,
    },
    /// Told to stop (SIGINT or SIGTERM) while waiting.
    #[error("interrupted")]
    Interrupted,
    /// The trace could not be written.
    #[error("writing the trace {path}: {why}")]
    Trace {
        /// The file.
        path: String,
        /// Why.
        why: String,
    },
}

/// How often a wait looks at its stop flag.
const STOP_POLL: Duration = Duration::from_millis(50);

/// The next item on `rx`, waited for at most [`PATIENCE`]: `Ok(None)` when it does not come
/// in time, [`AgentError::Interrupted`] as soon as `stop` is set.
///
/// # Errors
/// [`AgentError::Interrupted`].
pub(crate) fn next_or_stop<T>(
    rx: &mpsc::Receiver<T>,
    stop: &AtomicBool,
) -> Result<Option<T>, AgentError> {
    let deadline = Instant::now() + PATIENCE;
    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(AgentError::Interrupted);
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(None);
        }
        match rx.recv_timeout(left.min(STOP_POLL)) {
            Ok(item) => return Ok(Some(item)),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(None),
        }
    }
}
