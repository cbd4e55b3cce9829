//! `nashflow run`: simulate a scenario and write its output folder.

use super::{Executed, check_out_dir, execute, load};
use crate::exit::{Exit, Failure};
use crate::say::sayln;
use crate::{output, plots};
use anyhow::Context;
use nashflow::scenario::Problem;
use std::path::{Path, PathBuf};

pub fn run(
    path: &Path,
    out: Option<PathBuf>,
    overrides: &[String],
    plots: bool,
    force: bool,
) -> Result<(), Failure> {
    let scenario = load(path, overrides)?;
    let out = out.unwrap_or_else(|| Path::new("out").join(&scenario.spec().scenario.name));
    check_out_dir(&out, force)?;
    let Executed {
        scenario,
        eq,
        result,
    } = execute(scenario, path)?;
    let summary = output::Summary::new(&scenario, &eq, &result);
    let write_failed = Failure::run;
    output::write_all(&out, &scenario, &summary, &result)
        .with_context(|| format!("writing the output folder {}", out.display()))
        .map_err(write_failed)?;
    if plots {
        plots::render_run(&out, &run_series(&scenario, &eq, &result))
            .with_context(|| format!("drawing the figures in {}", out.display()))
            .map_err(write_failed)?;
    }
    sayln!("{}", summary.paragraph(&out))?;
    if result.stop.is_finished() {
        return Ok(());
    }
    let hint = result
        .stop
        .hint(result.method)
        .map_or(String::new(), |h| format!("\nhint: {h}"));
    let interrupted = matches!(result.stop, nashflow::sim::StopReason::Interrupted { .. });
    Err(Failure {
        exit: if interrupted {
            Exit::Interrupted
        } else {
            Exit::RunFailed
        },
        error: anyhow::anyhow!(
            "the run stopped early: {} (partial results written to {}){hint}",
            result.stop,
            out.display()
        ),
    })
}

/// The figure inputs of a run, with the scenario's axis labels.
pub fn run_series<'a>(
    scenario: &Problem,
    eq: &'a nashflow::game::Equilibrium,
    result: &'a nashflow::sim::SimResult,
) -> plots::RunSeries<'a> {
    let meta = &scenario.spec().scenario;
    let time_label = match &meta.time_unit {
        Some(u) => format!("time ({u})"),
        None => "time".to_owned(),
    };
    plots::RunSeries {
        title: format!(
            "{} ({}-based law)",
            meta.name,
            output::algorithm_name(scenario)
        ),
        decision_label: meta
            .decision_label
            .clone()
            .unwrap_or_else(|| "decision x_i".into()),
        decision_unit: meta.decision_unit.clone(),
        outline: matches!(
            scenario.spec().game,
            nashflow::scenario::spec::GameSpec::Formation { .. }
        ),
        time_label,
        players: result.players,
        dim: result.dim,
        times: &result.times,
        decisions: &result.decisions,
        equilibrium: &eq.x,
        distance: &result.distance,
        estimate_error: &result.estimate_error,
    }
}
