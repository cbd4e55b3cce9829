//! One error type for everything the library can refuse, each variant wrapping its layer's
//! own typed error (kept whole, with its numbers, as the `#[source]`).

use crate::closed_loop::ClosedLoopError;
use crate::control::{GainsError, HurwitzError};
use crate::dynamics::DynamicsError;
use crate::game::{EquilibriumError, GameError};
use crate::graph::GraphError;
use crate::graph::generate::GenerateError;
use crate::sampled::ScheduleError;
use crate::scenario::ScenarioError;
use crate::solve::SolveError;

/// Any error of nashflow, so that `?` works across layers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A graph that cannot be built.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// A graph generator that cannot run.
    #[error(transparent)]
    Generate(#[from] GenerateError),
    /// Bad parameters of built-in dynamics.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// Bad parameters of a built-in game.
    #[error(transparent)]
    Game(#[from] GameError),
    /// No Nash equilibrium found.
    #[error(transparent)]
    Equilibrium(#[from] EquilibriumError),
    /// A gain that is not finite and positive.
    #[error(transparent)]
    Gains(#[from] GainsError),
    /// A polynomial that is not Hurwitz.
    #[error(transparent)]
    Hurwitz(#[from] HurwitzError),
    /// Pieces of a closed loop that do not fit.
    #[error(transparent)]
    ClosedLoop(#[from] ClosedLoopError),
    /// An integrator that cannot be set up.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// A switching topology that cannot be built.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// A scenario that cannot be used.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A value outside its range, named.
    #[error("{what}: {message}")]
    Invalid {
        /// What was given.
        what: String,
        /// What is wrong.
        message: String,
    },
}
