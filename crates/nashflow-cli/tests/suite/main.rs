//! The `nashflow` binary's integration tests, one crate of modules (each `tests/*.rs` would be
//! a crate and a link of its own, and `cargo test` runs test binaries one after another: in one,
//! the long tests of each module overlap).

mod cli;
mod common;
mod external_plant;
mod golden;
mod launch;
mod network;
mod sweep;
