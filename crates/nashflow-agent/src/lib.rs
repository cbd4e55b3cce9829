//! nashflow's players as separate processes.
//!
//! The distributed controller of Deng & Luo, *Distributed Nash equilibrium seeking for
//! noncooperative games of high-order nonlinear multi-agent systems over weight-unbalanced
//! digraphs*, has player k broadcast (x_k, x̂^k), its decision (its measured output for the
//! output-based law (o.al)) and its whole estimate vector, which its out-neighbours read in
//! the estimator (s.algc); the message model of the repository's `docs/maths.md` says when
//! they are sent, delivered, lost and held. This crate holds what separate processes need
//! to exchange them:
//! - [`wire`]: the binary message format (CBOR) and the receiver's validation, which drops
//!   and counts anything malformed, foreign, non-finite, mis-sized or stale;
//! - [`net`]: the zenoh session (peer mode on explicit loopback endpoints, no scouting,
//!   user/password authentication with a per-run secret) and the run's keys;
//! - [`agent`]: one player's process, the digital controller of the library, in lockstep or on the wall clock;
//! - [`plant`]: a plant in another process: the keys and messages it exchanges with its agent,
//!   and `nashflow plant`, a simulated one;
//! - [`ports`]: the loopback ports of a run's processes, held until each binds its own;
//! - [`trace`]: what an agent leaves for its launcher;
//! - [`launch`]: the N agents as child processes, and the run assembled from their traces;
//! - [`deploy`]: agents on separate machines: the deployment plan and the run's
//!   certificates for mutual TLS;
//! - [`collect`]: the collector of a run on separate machines, which gives the wall clock's
//!   start and gathers the agents' traces;
//! - [`offset`]: the offset of a peer's clock, by a ping exchange.

/// The zenoh this crate speaks, for programs that open sessions as its agents do.
pub use zenoh;

pub mod agent;
pub mod collect;
pub mod deploy;
mod error;
pub mod files;
pub mod launch;
mod mailbox;
pub mod net;
pub mod offset;
pub mod plant;
pub mod ports;
pub mod trace;
pub mod wire;
