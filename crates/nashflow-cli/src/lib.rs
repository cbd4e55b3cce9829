//! The `nashflow` command line as a library: one module per verb under `commands/`, the exit
//! codes, the output folders and figures. Two binaries share it: `nashflow` (every verb), and
//! `nashflow-agent` (crate `nashflow-agent-bin`: `launch`, `agent` and `plant`, the verbs that
//! need zenoh, which `nashflow` hands on to it so that building `nashflow` does not compile
//! zenoh).
//!
//! Exit codes ([`exit::Exit`]): 0 success, 1 a run that failed midway (partial results kept),
//! 2 bad input (checked before computing), 130 interrupted.

pub mod commands;
pub mod exit;
pub mod folder;
pub mod output;
mod plots;
mod progress;
mod render;
pub mod say;

use exit::{Exit, Failure};
use std::io::Write;
use std::process::ExitCode;

/// A binary's `main`: parses the arguments as `C`, runs `dispatch`, and turns the outcome
/// into the exit code, with the error rendered on stderr.
pub fn main_with<C: clap::Parser>(dispatch: impl FnOnce(C) -> Result<(), Failure>) -> ExitCode {
    let cli = match C::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            let exit = if e.use_stderr() {
                Exit::BadInput
            } else {
                Exit::Success
            };
            return exit.into();
        }
    };
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure { exit, error }) => {
            // a closed or full stderr cannot be reported anywhere: the exit code still is
            let _ = writeln!(std::io::stderr(), "{}", render::render_error(&error));
            exit.into()
        }
    }
}
