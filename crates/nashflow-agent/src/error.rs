//! What stops an agent, and how long it waits before it says so.

use crate::net::NetError;
use std::time::Duration;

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
    /// The trace could not be written.
    #[error("writing the trace {path}: {why}")]
    Trace {
        /// The file.
        path: String,
        /// Why.
        why: String,
    },
}
