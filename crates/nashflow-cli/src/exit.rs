//! Exit codes, every one a promise to scripts, and the failure that carries one.

use std::process::ExitCode;

/// How `nashflow` ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    /// 0: done.
    Success,
    /// 1: a run that failed midway (its partial results kept), or output that could not be
    /// written.
    RunFailed,
    /// 2: bad input (scenario, flags, output folder), refused before computing.
    BadInput,
    /// 130: interrupted by SIGINT, SIGTERM or SIGHUP (what was computed is kept).
    Interrupted,
}

impl Exit {
    /// The process exit code.
    pub fn code(self) -> u8 {
        match self {
            Exit::Success => 0,
            Exit::RunFailed => 1,
            Exit::BadInput => 2,
            Exit::Interrupted => 130,
        }
    }
}

impl From<Exit> for ExitCode {
    fn from(exit: Exit) -> Self {
        ExitCode::from(exit.code())
    }
}

/// An error with the way it ends the program.
pub struct Failure {
    /// The exit code.
    pub exit: Exit,
    /// What went wrong.
    pub error: anyhow::Error,
}

impl Failure {
    /// A run that failed midway, or output that could not be written.
    pub fn run(error: impl Into<anyhow::Error>) -> Self {
        Failure {
            exit: Exit::RunFailed,
            error: error.into(),
        }
    }
}

/// Bad input: exit 2.
pub fn bad_input(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        exit: Exit::BadInput,
        error: error.into(),
    }
}
