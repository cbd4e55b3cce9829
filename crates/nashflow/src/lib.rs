//! # nashflow
//!
//! Distributed Nash-equilibrium seeking for noncooperative games of high-order nonlinear
//! multi-agent systems over weight-unbalanced digraphs, after Deng & Luo, *Distributed Nash
//! equilibrium seeking for noncooperative games of high-order nonlinear multi-agent systems
//! over weight-unbalanced digraphs* (equations are cited by the paper's LaTeX labels; the
//! repository's `docs/maths.md` states the equations implemented and our readings, and
//! `docs/notation.md` maps the symbols to the code).
//!
//! N players each pick a decision x_i ∈ R^m to minimise their own cost J_i (eq. (q)); each is a
//! physical system of order n, x_i^(n) = f_i(x_i, …, x_i^(n−1), w_i) + u_i (eq. (sys)), and each
//! sees only what its in-neighbours on a strongly connected digraph send it. The state-based
//! law (s.al) steers the players to the Nash equilibrium F(x*) = 0 of the pseudo-gradient
//! (eq. (F(x))).
//!
//! Layers, from maths to machinery:
//! - [`check`]: the assumptions, the gain certificates and the local picture;
//! - [`graph`]: the communication digraph, its Laplacian and strong connectivity;
//! - [`game`]: games, their pseudo-gradients and the reference equilibrium;
//! - [`dynamics`]: the players' physical dynamics;
//! - [`control`]: Hurwitz polynomials, the estimator (s.algc) and the law (s.al);
//! - [`closed_loop`]: the state layout and the assembled right-hand side (csys);
//! - [`smooth`]: costs and drifts written once, derivatives by dual numbers;
//! - [`solve`]: our integrator trait over diffsol;
//! - [`sim`]: the simulation loop, the recorder and the metrics;
//! - [`scenario`]: the TOML scenario format and the [`Problem`] it validates into (also built
//!   in code);
//! - [`report`]: what a run and a check report (`summary.json`, `check --json`), shared by
//!   the front ends;
//! - [`tune`]: gain suggestion by search over the local rate or the certificates.
//!
//! Indices are 0-based inside the library and 1-based (as in the paper) in files and messages;
//! [`graph::Player`] is the one place that converts.

//!
//! Start with the [`prelude`]; [`Error`] is the one error type `?` needs; a [`Problem`] is
//! what every command consumes.

pub mod check;
pub mod closed_loop;
pub mod control;
pub mod dynamics;
mod error;
pub mod expr;
pub mod game;
pub mod graph;
pub mod report;
pub mod sampled;
pub mod scenario;
pub mod sim;
pub mod smooth;
pub mod solve;
pub mod tune;

pub use error::Error;

/// `docs/extending.md`, whose example law is compiled and run as a test.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/extending.md")]
pub struct ExtendingGuide;
pub use scenario::Problem;

/// What a program that builds and runs closed loops needs, in one `use`.
pub mod prelude {
    pub use crate::Error;
    pub use crate::check::{CheckId, CheckOptions, Report, Verdict, check};
    pub use crate::closed_loop::{ClosedLoop, EstimatesStart, ObserverStart};
    pub use crate::control::{
        Derivatives, Gains, HurwitzPolynomial, Law, LawInput, Observer, StateLaw,
    };
    pub use crate::dynamics::{Integrator, PlayerDynamics, Vehicles};
    pub use crate::game::{
        FormationGame, Game, MarketCosts, MarketGame, MarketPrice, NewtonOptions, QuadraticGame,
        View, solve_equilibrium,
    };
    pub use crate::graph::{Digraph, Player};
    pub use crate::scenario::{Problem, ProblemBuilder};
    pub use crate::sim::{
        Flow, Sample, SimConfig, SimResult, StopReason, simulate, simulate_observed,
    };
    pub use crate::smooth::{PlantState, Profile, Scalar, Smooth, SmoothDynamics, SmoothGame};
    pub use crate::solve::Method;
}
