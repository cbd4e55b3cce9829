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
//!   and counts anything malformed, foreign, non-finite, mis-sized or stale.

pub mod wire;
