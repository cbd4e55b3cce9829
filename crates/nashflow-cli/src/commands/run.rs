//! `nashflow run`: simulate a scenario and write its output folder.

use super::{Executed, execute, load};
use crate::exit::{Exit, Failure};
use crate::say::sayln;
use crate::{folder, output, plots};
use anyhow::Context;
use nashflow::scenario::Problem;
use std::path::{Path, PathBuf};

/// `nashflow run`: simulates the scenario and writes its output folder.
pub fn run(
    path: &Path,
    out: Option<PathBuf>,
    overrides: &[String],
    plots: bool,
    force: bool,
    quiet: bool,
) -> Result<(), Failure> {
    let scenario = load(path, overrides)?;
    let out = out.unwrap_or_else(|| Path::new("out").join(&scenario.spec().scenario.name));
    let staged = folder::stage(&out, force)?;
    let executed = execute(scenario, quiet)?;
    finish(&out, staged, executed, plots, None)
}

/// Writes a run's folder into `staged` (committed to `out`), says what it found, and exits
/// as the run ended: `run` and `launch` alike.
pub fn finish(
    out: &Path,
    staged: folder::Staged,
    executed: Executed,
    plots: bool,
    agents: Option<serde_json::Value>,
) -> Result<(), Failure> {
    let Executed {
        scenario,
        eq,
        result,
    } = executed;
    let mut summary = output::Summary::new(&scenario, &eq, &result);
    summary.agents = agents;
    let written = write(staged.dir(), &scenario, &eq, &result, &summary, plots);
    let committed = staged
        .commit(written.is_ok() && result.stop.is_finished())
        .with_context(|| format!("writing the output folder {}", out.display()))
        .map_err(Failure::run)?;
    written
        .with_context(|| format!("writing the output folder {}", committed.path.display()))
        .map_err(Failure::run)?;
    sayln!("{}", output::paragraph(&summary, &committed.path))?;
    if result.stop.is_finished() {
        return Ok(());
    }
    let hint = result
        .stop
        .hint(result.method)
        .map_or(String::new(), |h| format!("\nhint: {h}"));
    let kept = if committed.beside {
        format!("; the previous results in {} are kept", out.display())
    } else {
        String::new()
    };
    let interrupted = matches!(result.stop, nashflow::sim::StopReason::Interrupted { .. });
    Err(Failure {
        exit: if interrupted {
            Exit::Interrupted
        } else {
            Exit::RunFailed
        },
        error: anyhow::anyhow!(
            "the run stopped early: {} (partial results written to {}{kept}){hint}",
            result.stop,
            committed.path.display()
        ),
    })
}

/// The files of a run's folder, into `dir`.
fn write(
    dir: &Path,
    scenario: &Problem,
    eq: &nashflow::game::Equilibrium,
    result: &nashflow::sim::SimResult,
    summary: &output::Summary,
    plots: bool,
) -> anyhow::Result<()> {
    output::write_all(dir, scenario, summary, result)?;
    if plots {
        plots::render_run(dir, &run_series(scenario, eq, result)).context("drawing the figures")?;
    }
    Ok(())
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
            "{} ({})",
            meta.name,
            nashflow::report::law_phrase(
                output::algorithm_name(scenario),
                nashflow::report::distributed(scenario)
            )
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
        switches: scenario
            .sim()
            .sampling
            .network
            .as_ref()
            .and_then(|n| n.schedule.as_ref())
            .map_or((Vec::new(), 0), |s| {
                let t_end = result.times.last().copied().unwrap_or(0.0);
                (s.instants(t_end, plots::MAX_MARKS), s.count_until(t_end))
            }),
    }
}
