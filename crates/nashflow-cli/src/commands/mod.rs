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
use nashflow::scenario::Problem;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// Loads a scenario; bad input on failure.
pub fn load(path: &Path, overrides: &[String]) -> Result<Problem, Failure> {
    Problem::load(path, overrides).map_err(bad_input)
}

/// The lower-case hex SHA-256 of the resolved scenario (`scenario.resolved.toml`: every
/// default filled in, the overrides applied): what a sweep's manifest and a deployment plan
/// pin a scenario by.
pub fn resolved_sha256(problem: &Problem) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(problem.to_toml().as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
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

/// Set by SIGINT, SIGTERM or SIGHUP (a closed terminal): the run stops at its next step and
/// keeps what it computed (and a launch removes its run folder).
pub fn interrupt_flag() -> &'static Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            // registration only fails for forbidden signals; these three are allowed
            let _ = signal_hook::flag::register(sig, Arc::clone(&flag));
        }
        flag
    })
}

/// Why a run could not start, as the command line exits: no equilibrium is bad input (2).
pub fn run_failure(e: nashflow::report::RunError) -> Failure {
    match e {
        nashflow::report::RunError::Equilibrium(e) => bad_input(e),
        e => Failure::run(e),
    }
}

/// Solves the reference NE and simulates `scenario`, stopping at
/// SIGINT/SIGTERM, with a progress bar on a terminal unless `quiet`.
pub fn execute(scenario: Problem, quiet: bool) -> Result<Executed, Failure> {
    let mut progress = Progress::new(scenario.name(), quiet);
    let ran = nashflow::report::run(&scenario, interrupt_flag(), &mut progress);
    drop(progress);
    let ran = ran.map_err(run_failure)?;
    Ok(Executed {
        scenario,
        eq: ran.equilibrium,
        result: ran.result,
    })
}
