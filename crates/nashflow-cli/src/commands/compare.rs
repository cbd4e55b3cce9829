//! `nashflow compare`: several runs, their distance curves overlaid and a table.

use super::{execute, load};
use crate::exit::{Exit, Failure};
use crate::say::{say, sayln};
use crate::{folder, output, plots};
use anyhow::Context;
use std::path::{Path, PathBuf};

/// `nashflow compare`: runs the scenarios and writes their overlaid curves and table.
pub fn compare(
    paths: &[PathBuf],
    out: Option<PathBuf>,
    overrides: &[String],
    force: bool,
    quiet: bool,
) -> Result<(), Failure> {
    let out = out.unwrap_or_else(|| Path::new("out").join("compare"));
    let staged = folder::stage(&out, force)?;
    let runs = paths
        .iter()
        .map(|p| execute(load(p, overrides)?, quiet))
        .collect::<Result<Vec<_>, _>>()?;
    let summaries: Vec<output::Summary> = runs
        .iter()
        .map(|r| output::Summary::new(&r.scenario, &r.eq, &r.result))
        .collect();
    let table = output::comparison_table(&summaries);
    let written = write(staged.dir(), &runs, &summaries, &table);
    let all_finished = runs.iter().all(|r| r.result.stop.is_finished());
    let committed = staged
        .commit(written.is_ok() && all_finished)
        .with_context(|| format!("writing the output folder {}", out.display()))
        .map_err(Failure::run)?;
    written
        .with_context(|| format!("writing the output folder {}", committed.path.display()))
        .map_err(Failure::run)?;
    say!("{table}")?;
    sayln!("Output: {}", committed.path.display())?;
    if committed.beside {
        sayln!("(the previous results in {} are kept)", out.display())?;
    }
    let failed: Vec<&str> = runs
        .iter()
        .filter(|r| !r.result.stop.is_finished())
        .map(|r| r.scenario.name())
        .collect();
    let interrupted = runs
        .iter()
        .any(|r| matches!(r.result.stop, nashflow::sim::StopReason::Interrupted { .. }));
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure {
            exit: if interrupted {
                Exit::Interrupted
            } else {
                Exit::RunFailed
            },
            error: anyhow::anyhow!("runs stopped early: {}", failed.join(", ")),
        })
    }
}

/// The files of a comparison's folder, into `dir`.
fn write(
    dir: &Path,
    runs: &[super::Executed],
    summaries: &[output::Summary],
    table: &str,
) -> anyhow::Result<()> {
    let relative: Vec<Vec<f64>> = runs.iter().map(|r| r.result.relative_distance()).collect();
    let curves: Vec<plots::Curve<'_>> = runs
        .iter()
        .zip(&relative)
        .map(|(r, rel)| plots::Curve {
            label: format!(
                "{} ({})",
                r.scenario.spec().scenario.name,
                output::algorithm_name(&r.scenario)
            ),
            times: &r.result.times,
            values: rel,
            band: None,
        })
        .collect();
    plots::render_compare(dir, &curves)?;
    output::write_atomic(&dir.join("compare.txt"), table.as_bytes())?;
    let json = serde_json::to_string_pretty(summaries)? + "\n";
    output::write_atomic(&dir.join("compare.json"), json.as_bytes())
}
