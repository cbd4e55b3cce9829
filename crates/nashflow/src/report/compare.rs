//! `nashflow compare --laws` and the Python `nashflow.compare`: one scenario under several
//! laws, one [`LawRow`] each, built here so that both say the same.

use super::Summary;
use crate::check::Report;
use crate::scenario::Problem;
use crate::sim::StopKind;
use serde::Serialize;

/// What one law did on the scenario: its run and `check`'s local picture of it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LawRow {
    /// The law, `KIND` or `KIND:APPLY`.
    pub law: String,
    /// `converged` (settled at the Nash equilibrium), `wrong point` (came to rest, or settled
    /// near, where `check` puts the closed loop's own equilibrium, away from x* by more than
    /// round-off, however little), `diverged`, `not settled`, or the
    /// kind of an early stop.
    pub outcome: String,
    /// Why the run stopped.
    pub stop_kind: StopKind,
    /// ‖x − x*‖/‖x(0) − x*‖ at the last sample.
    pub final_relative_distance: f64,
    /// When the relative distance fell below the settling tolerance for good.
    pub settling_time: Option<f64>,
    /// The fitted exponential rate (1/s).
    pub convergence_rate: Option<f64>,
    /// max Re λ of the closed loop's Jacobian at its equilibrium, from `check`.
    pub spectral_abscissa: Option<f64>,
    /// How far from x* that equilibrium is, for a law other than the paper's.
    pub rest_distance: Option<f64>,
    /// False for the full-information reference (`gradient-play`), marked in the table.
    pub distributed: bool,
}

impl LawRow {
    /// The row as JSON (one object of `laws.json`).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a row serialises")
    }
}

/// A rest point farther than this from x*, relative to the initial distance, is not x*.
const OFF_EQUILIBRIUM: f64 = 1e-9;

/// Tolerance, relative to the distance itself, within which a run that did not settle is
/// taken to have come to rest at `check`'s equilibrium.
const AT_REST: f64 = 1e-3;

/// The row of `problem`'s run (`summary`) and of its `check` report.
pub fn law_row(problem: &Problem, summary: &Summary, report: &Report) -> LawRow {
    let d = summary.last.distance;
    // a rest point off x* by more than round-off, which the run reached or is settling near:
    // however close, the law does not seek the Nash equilibrium
    let elsewhere = report.rest_distance.is_some_and(|r| {
        let off = r > OFF_EQUILIBRIUM * summary.initial_distance;
        off && (summary.converged || (d - r).abs() <= AT_REST * r)
    });
    let outcome = match summary.stop_kind {
        StopKind::Diverged => "diverged".to_owned(),
        StopKind::Finished if elsewhere => "wrong point".to_owned(),
        StopKind::Finished if summary.converged => "converged".to_owned(),
        StopKind::Finished => "not settled".to_owned(),
        other => other.to_string(),
    };
    LawRow {
        law: problem.law_label(),
        outcome,
        stop_kind: summary.stop_kind,
        final_relative_distance: summary.last.relative_distance,
        settling_time: summary.settling_time,
        convergence_rate: summary.convergence_rate,
        spectral_abscissa: report.spectral_abscissa,
        rest_distance: report.rest_distance,
        distributed: super::distributed(problem),
    }
}

/// The rows as the text table `compare --laws` prints and writes.
pub fn law_table(rows: &[LawRow]) -> String {
    let mut t = format!(
        "{:<30} {:<12} {:>12} {:>10} {:>11} {:>13} {:>12}\n",
        "law", "outcome", "rel. dist.", "settling", "rate (1/s)", "abscissa", "rest offset"
    );
    let opt =
        |v: Option<f64>, precision: usize| v.map_or("-".to_owned(), |v| format!("{v:.precision$}"));
    for r in rows {
        let sci = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.4e}"));
        let law = if r.distributed {
            r.law.clone()
        } else {
            format!("{} *", r.law)
        };
        t.push_str(&format!(
            "{:<30} {:<12} {:>12.3e} {:>10} {:>11} {:>13} {:>12}\n",
            law,
            r.outcome,
            r.final_relative_distance,
            opt(r.settling_time, 3),
            opt(r.convergence_rate, 4),
            sci(r.spectral_abscissa),
            sci(r.rest_distance),
        ));
    }
    if rows.iter().any(|r| !r.distributed) {
        t.push_str("* not distributed: reads every player's true decision (the reference)\n");
    }
    t
}
