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
use crate::progress::Progress;
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::scenario::Problem;
use nashflow::sim::simulate_with;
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

/// Solves the reference NE and simulates `scenario` (loaded from `path`), stopping at
/// SIGINT/SIGTERM, with a progress bar on a terminal unless `quiet`.
pub fn execute(scenario: Problem, path: &Path, quiet: bool) -> Result<Executed, Failure> {
    let eq = solve_equilibrium(scenario.closed_loop().game(), &NewtonOptions::default()).map_err(
        |e| bad_input(anyhow::Error::new(e).context(format!("{}: `game`", path.display()))),
    )?;
    let mut progress = Progress::new(scenario.name(), quiet);
    let result = simulate_with(
        scenario.closed_loop(),
        scenario.initial(),
        &eq.x,
        scenario.sim(),
        interrupt_flag(),
        &mut progress,
    )
    .map_err(Failure::run)?;
    drop(progress);
    Ok(Executed {
        scenario,
        eq,
        result,
    })
}
