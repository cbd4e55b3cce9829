//! What the front ends (the `nashflow` tool and the Python bindings) report about a
//! [`Problem`], built once here so that both say exactly the same:
//! - [`run`]: the reference equilibrium F(x*) = 0 (eq. (F(x))) solved centrally, then the
//!   closed loop (csys) simulated from the scenario's initial state;
//! - [`Summary`]: `summary.json`, what a run came to (distance to x*, settling, the fitted
//!   rate, the gains, the solver, the network);
//! - [`check_problem`]: `check --json`, the assumption and gain report of [`crate::check`],
//!   optionally confronted with a run;
//! - [`LawRow`]: one row of `compare --laws`, a law's run beside its local picture.

mod check;
mod compare;
mod execute;
mod summary;

pub use check::{Checked, check_problem};
pub use compare::{LawRow, law_row, law_table};
pub use execute::{Ran, RunError, equilibrium, run};
pub use summary::{Final, GainsSummary, Solver, Summary};

use crate::scenario::Problem;

/// Relative distance ‖x − x*‖/‖x(0) − x*‖ below which, from some time on, a run counts as
/// converged (`summary.json`'s `converged` and `settling_time`).
pub const SETTLING_TOLERANCE: f64 = 1e-3;

/// The columns of a sweep's row after the point number and the grid keys (`sweep.csv` of
/// `nashflow sweep`, the rows of the Python `nashflow.sweep`).
pub const SWEEP_COLUMNS: [&str; 8] = [
    "stop_kind",
    "converged",
    "settling_time",
    "convergence_rate",
    "final_relative_distance",
    "steps",
    "wall_seconds",
    "message",
];

/// Splits a flat N·m vector into N rows of m values.
pub fn rows(flat: &[f64], m: usize) -> Vec<Vec<f64>> {
    flat.chunks(m.max(1)).map(<[f64]>::to_vec).collect()
}

/// How reports name the law `algorithm` ([`algorithm_name`]): "the state-based law" for
/// (s.al), "the output-based law" for (o.al), "the law consensus-gradient" for the others.
pub fn law_phrase(algorithm: &str, distributed: bool) -> String {
    match algorithm {
        "state" | "output" => format!("{algorithm}-based law"),
        law if distributed => format!("law {law}"),
        law => format!("law {law} (full information: not distributed)"),
    }
}

/// Whether the law `problem` runs is distributed: false for a law that reads every player's
/// true decision (gradient play, the reference), which every output says.
pub fn distributed(problem: &Problem) -> bool {
    !problem.closed_loop().layout().full_information()
}

/// `"state"` for (s.al), `"output"` for (o.al), else the law's own name (its
/// `algorithm.kind`): the law `problem` runs.
pub fn algorithm_name(problem: &Problem) -> &'static str {
    if problem.closed_loop().observer().is_some() {
        "output"
    } else {
        problem.closed_loop().law().name()
    }
}
