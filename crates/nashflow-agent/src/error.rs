//! What stops an agent, and how long it waits before it says so.

use crate::net::NetError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How long an agent waits for a peer to appear, or for its plant, before it gives up (and a
/// plant for its agent).
pub const PATIENCE: Duration = Duration::from_secs(60);

/// How long an agent waits for a neighbour's message before it gives up: longer than
/// [`PATIENCE`], so that an agent whose plant never answers gives up first and the launch
/// names that plant, not the neighbours left waiting on its agent.
pub const PEER_PATIENCE: Duration = Duration::from_secs(75);

/// The largest `--patience`, in seconds (a day).
pub const MAX_PATIENCE_SECS: u64 = 86_400;

/// An agent's patience (`--patience S`; [`PATIENCE`] by default): how long it waits for a
/// peer to appear, for its plant's answer and for the collector ([`Patience::own`]), and a
/// quarter longer for a neighbour's message ([`Patience::peer`]: with the defaults,
/// [`PEER_PATIENCE`]), so that the agent of a plant that never answers gives up first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Patience(Duration);

impl Patience {
    /// `secs` seconds, or why not: 1 to [`MAX_PATIENCE_SECS`].
    ///
    /// # Errors
    /// Outside that range.
    pub fn from_secs(secs: u64) -> Result<Patience, String> {
        match (1..=MAX_PATIENCE_SECS).contains(&secs) {
            true => Ok(Patience(Duration::from_secs(secs))),
            false => Err(format!("{secs}: expected 1 to {MAX_PATIENCE_SECS} seconds")),
        }
    }

    /// For a peer to appear, for the plant's answer, for the collector.
    pub fn own(self) -> Duration {
        self.0
    }

    /// For a neighbour's message: a quarter longer than [`Patience::own`].
    pub fn peer(self) -> Duration {
        self.0 * 5 / 4
    }
}

impl Default for Patience {
    fn default() -> Self {
        Patience(PATIENCE)
    }
}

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
    /// No word from a peer, or from the plant, in time.
    #[error("player {player}: {what} within {secs} s")]
    Silent {
        /// This agent's player.
        player: usize,
        /// What did not come.
        what: String,
        /// How long it was waited for, in seconds.
        secs: u64,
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

/// The next item on `rx`, waited for at most `patience`: `Ok(None)` when it does not come
/// in time, [`AgentError::Interrupted`] as soon as `stop` is set.
///
/// # Errors
/// [`AgentError::Interrupted`].
pub(crate) fn next_or_stop<T>(
    rx: &mpsc::Receiver<T>,
    patience: Duration,
    stop: &AtomicBool,
) -> Result<Option<T>, AgentError> {
    let deadline = Instant::now() + patience;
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
