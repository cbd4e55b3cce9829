//! One run of a [`Problem`]: its reference equilibrium, then its simulation.

use crate::game::{Equilibrium, NewtonOptions, solve_equilibrium};
use crate::scenario::{Problem, ScenarioError};
use crate::sim::{Observe, SimResult, simulate_with};
use crate::solve::SolveError;
use std::sync::atomic::AtomicBool;

/// A run: the reference equilibrium and the simulated trajectory.
#[derive(Debug)]
pub struct Ran {
    /// The reference NE x*, solved centrally (metrics only; the controllers never see it).
    pub equilibrium: Equilibrium,
    /// The simulation. A run that stopped early (diverged, interrupted, …) is still `Ok`:
    /// its [`SimResult::stop`] says why, and what it computed is kept.
    pub result: SimResult,
}

/// Why a run could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// No reference equilibrium: a fault of the scenario's game (key `game`).
    #[error(transparent)]
    Equilibrium(ScenarioError),
    /// The integrator could not be set up.
    #[error(transparent)]
    Solve(#[from] SolveError),
}

/// The reference Nash equilibrium of `problem`'s game, F(x*) = 0, by damped Newton.
///
/// # Errors
/// Newton found none: an error of the scenario at key `game`.
pub fn equilibrium(problem: &Problem) -> Result<Equilibrium, ScenarioError> {
    solve_equilibrium(problem.closed_loop().game(), &NewtonOptions::default()).map_err(|e| {
        ScenarioError::Invalid {
            file: problem.file().to_owned(),
            key: "game".into(),
            message: e.to_string(),
            cause: Some(Box::new(e.into())),
        }
    })
}

/// Solves `problem`'s reference equilibrium and simulates it, stopping at its next step once
/// `stop` is set, reporting every sample to `observer`.
///
/// # Errors
/// [`RunError::Equilibrium`] (bad input: the game has no equilibrium Newton can find) or
/// [`RunError::Solve`].
pub fn run(
    problem: &Problem,
    stop: &AtomicBool,
    observer: &mut dyn Observe,
) -> Result<Ran, RunError> {
    let equilibrium = equilibrium(problem).map_err(RunError::Equilibrium)?;
    let result = simulate_with(
        problem.closed_loop(),
        problem.initial(),
        &equilibrium.x,
        problem.sim(),
        stop,
        observer,
    )?;
    Ok(Ran {
        equilibrium,
        result,
    })
}
