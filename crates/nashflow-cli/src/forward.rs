//! `nashflow launch`, `agent`, `plant`, `plan`, `certs` and `collect`: handed on to the `nashflow-agent`
//! binary.
//!
//! These verbs speak zenoh (whose dependency tree is about half of everything the workspace
//! compiles) or deploy agents that do. They live in their own binary (crate `nashflow-agent-bin`, built by
//! `cargo build --release` and installed beside `nashflow`), so that building `nashflow` for
//! `run`, `check`, `sweep` and the rest does not compile zenoh. The verbs, their flags and
//! their exit codes are unchanged: `nashflow launch ARGS` runs `nashflow-agent launch ARGS` in
//! its place (on Unix the process is replaced, so signals and the exit code are the agent
//! binary's own).

use nashflow_cli::exit::{Exit, Failure};
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::Command;

/// The agent binary's file name.
const AGENT_BINARY: &str = "nashflow-agent";

/// Runs `nashflow-agent VERB ARGS` in place of this process; returns only on failure.
pub fn to_agent_binary(verb: &str, args: &[OsString]) -> Result<(), Failure> {
    let binary = agent_binary()?;
    let mut command = Command::new(&binary);
    command.arg(verb).args(args);
    run(command, &binary)
}

/// `nashflow-agent` beside this executable (with this executable's suffix, `.exe` on Windows).
fn agent_binary() -> Result<PathBuf, Failure> {
    let exe = std::env::current_exe()
        .map_err(|e| Failure::run(anyhow::anyhow!("finding the nashflow binary's folder: {e}")))?;
    let name = format!("{AGENT_BINARY}{}", std::env::consts::EXE_SUFFIX);
    let binary = exe.with_file_name(name);
    if binary.is_file() {
        return Ok(binary);
    }
    Err(Failure {
        exit: Exit::BadInput,
        error: anyhow::anyhow!(
            "this verb is run by the binary {AGENT_BINARY}, which is not beside {exe} (looked for {binary}): \
             build it with `cargo build --release` (the whole workspace) or \
             `cargo build --release -p nashflow-agent-bin`, or install it with \
             `cargo install --path crates/nashflow-agent-bin`",
            exe = exe.display(),
            binary = binary.display(),
        ),
    })
}

/// Replaces this process by `command` (Unix).
#[cfg(unix)]
fn run(mut command: Command, binary: &std::path::Path) -> Result<(), Failure> {
    use std::os::unix::process::CommandExt;
    let e = command.exec(); // returns only if the exec failed
    Err(Failure::run(anyhow::anyhow!(
        "starting {}: {e}",
        binary.display()
    )))
}

/// Runs `command` and ends with its exit code (elsewhere than Unix).
#[cfg(not(unix))]
fn run(mut command: Command, binary: &std::path::Path) -> Result<(), Failure> {
    let status = command
        .status()
        .map_err(|e| Failure::run(anyhow::anyhow!("starting {}: {e}", binary.display())))?;
    std::process::exit(status.code().unwrap_or(1))
}
