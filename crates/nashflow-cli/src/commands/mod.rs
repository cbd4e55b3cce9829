//! One module per verb, and what the verbs share: loading a scenario, running it, the output
//! folder check and the interrupt flag.

pub mod check;
pub mod compare;
pub mod equilibrium;
pub mod examples;
pub mod run;
pub mod shell;
pub mod sweep;
pub mod tune;

use crate::exit::{Failure, bad_input};
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::scenario::Problem;
use nashflow::sim::simulate_until;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// Loads a scenario; bad input on failure.
pub fn load(path: &Path, overrides: &[String]) -> Result<Problem, Failure> {
    Problem::load(path, overrides).map_err(bad_input)
}

/// A scenario, its reference equilibrium and its simulated run.
pub struct Executed {
    /// The scenario.
    pub scenario: Problem,
    /// The reference NE.
    pub eq: nashflow::game::Equilibrium,
    /// The run.
    pub result: nashflow::sim::SimResult,
}

/// Set by SIGINT/SIGTERM: the run stops at its next step and keeps what it computed.
pub fn interrupt_flag() -> &'static Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // registration only fails for forbidden signals; these two are allowed
            let _ = signal_hook::flag::register(sig, Arc::clone(&flag));
        }
        flag
    })
}

/// Refuses to write into an existing, non-empty folder unless `force`, and a folder that
/// cannot be written at all (a file in the way, no permission, a name too long), before
/// anything is computed.
pub fn check_out_dir(out: &Path, force: bool) -> Result<(), Failure> {
    let non_empty = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !force {
        return Err(bad_input(anyhow::anyhow!(
            "output folder {} already exists and is not empty: pass --force to overwrite it, or --out DIR",
            out.display()
        )));
    }
    probe_writable(out).map_err(|e| {
        bad_input(anyhow::anyhow!(
            "output folder {} cannot be written: {e}",
            out.display()
        ))
    })
}

/// Creates `dir` (and its missing parents), writes and removes a file in it, then removes
/// what it created: the folder is written for real only once there is something to write.
fn probe_writable(dir: &Path) -> std::io::Result<()> {
    let missing: Vec<&Path> = dir
        .ancestors()
        .take_while(|a| !a.as_os_str().is_empty() && std::fs::symlink_metadata(a).is_err())
        .collect();
    std::fs::create_dir_all(dir)?;
    let probe = dir.join(".nashflow-probe");
    let written = std::fs::write(&probe, b"").and_then(|()| std::fs::remove_file(&probe));
    for created in missing {
        let _ = std::fs::remove_dir(created); // deepest first; only the empty ones we made
    }
    written
}

pub fn execute(scenario: Problem, path: &Path) -> Result<Executed, Failure> {
    let eq = solve_equilibrium(scenario.closed_loop().game(), &NewtonOptions::default()).map_err(
        |e| bad_input(anyhow::Error::new(e).context(format!("{}: `game`", path.display()))),
    )?;
    let result = simulate_until(
        scenario.closed_loop(),
        scenario.initial(),
        &eq.x,
        scenario.sim(),
        interrupt_flag(),
    )
    .map_err(Failure::run)?;
    Ok(Executed {
        scenario,
        eq,
        result,
    })
}
