//! `check --json`: the report of [`crate::check`] on a [`Problem`], optionally confronted
//! with a run (the measured rate beside the predicted one, and the region the run reached).

use super::{algorithm_name, distributed};
use crate::check::{CheckOptions, Report, check};
use crate::graph::GraphError;
use crate::scenario::Problem;
use crate::sim::{Observe, Sample, simulate_with};
use crate::solve::SolveError;
use std::sync::atomic::AtomicBool;

/// A checked problem: the report, and why `--run` was skipped when it was.
#[derive(Debug)]
pub struct Checked {
    /// The report.
    pub report: Report,
    /// Why the confirming run was skipped (no equilibrium, graph not strongly connected).
    pub note: Option<String>,
}

impl Checked {
    /// The text of `check --json`: the report's keys plus `scenario`, `algorithm` and
    /// `distributed`.
    pub fn to_json(&self, problem: &Problem) -> String {
        let mut v = serde_json::to_value(&self.report).expect("a report serialises");
        v["scenario"] = serde_json::json!(problem.name());
        v["algorithm"] = serde_json::json!(algorithm_name(problem));
        v["distributed"] = serde_json::json!(distributed(problem));
        serde_json::to_string_pretty(&v).expect("json")
    }
}

/// Checks `problem` (built with `connectivity`, the graph's failure when it is not strongly
/// connected) with `options`; with `run`, simulates it from its initial state to measure the
/// rate and the extent of the plant's states, reporting each sample to `observer` and
/// stopping once `stop` is set.
///
/// # Errors
/// The confirming run's integrator could not be set up.
pub fn check_problem(
    problem: &Problem,
    connectivity: Option<&GraphError>,
    options: &CheckOptions,
    run: bool,
    stop: &AtomicBool,
    observer: &mut dyn Observe,
) -> Result<Checked, SolveError> {
    let mut report = check(problem.closed_loop(), options);
    let mut note = None;
    if run {
        match (&report.equilibrium, connectivity) {
            (_, Some(_)) => {
                note = Some("--run skipped: the graph is not strongly connected".to_string())
            }
            (None, _) => note = Some("--run skipped: no reference equilibrium".to_string()),
            (Some(x), None) => {
                let layout = *problem.closed_loop().layout();
                let mut extent = vec![0.0; layout.order()];
                layout.fold_plant_extent(problem.initial(), &mut extent);
                let mut reach = |s: &Sample<'_>| {
                    layout.fold_plant_extent(s.state, &mut extent);
                    observer.observe(s)
                };
                let r = simulate_with(
                    problem.closed_loop(),
                    problem.initial(),
                    x,
                    problem.sim(),
                    stop,
                    &mut reach,
                )?;
                report.measured_rate = crate::sim::metrics::convergence_rate(&r.times, &r.distance);
                report.run_stopped = (!r.stop.is_finished()).then(|| r.stop.to_string());
                report.confront_run(extent);
            }
        }
    }
    Ok(Checked { report, note })
}
