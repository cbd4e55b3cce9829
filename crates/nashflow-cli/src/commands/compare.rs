//! `nashflow compare`: several runs, their distance curves overlaid and a table.

use super::{check_out_dir, execute, load};
use crate::exit::{Exit, Failure};
use crate::say::{say, sayln};
use crate::{output, plots};
use anyhow::Context;
use std::path::{Path, PathBuf};

pub fn compare(
    paths: &[PathBuf],
    out: Option<PathBuf>,
    overrides: &[String],
    force: bool,
) -> Result<(), Failure> {
    let out = out.unwrap_or_else(|| Path::new("out").join("compare"));
    check_out_dir(&out, force)?;
    let runs = paths
        .iter()
        .map(|p| execute(load(p, overrides)?, p))
        .collect::<Result<Vec<_>, _>>()?;
    let write_failed = Failure::run;
    std::fs::create_dir_all(&out)
        .with_context(|| format!("creating {}", out.display()))
        .map_err(write_failed)?;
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
        })
        .collect();
    plots::render_compare(&out, &curves).map_err(write_failed)?;
    let summaries: Vec<output::Summary> = runs
        .iter()
        .map(|r| output::Summary::new(&r.scenario, &r.eq, &r.result))
        .collect();
    let table = output::comparison_table(&summaries);
    output::write_atomic(&out.join("compare.txt"), table.as_bytes()).map_err(write_failed)?;
    let json = serde_json::to_string_pretty(&summaries).expect("json") + "\n";
    output::write_atomic(&out.join("compare.json"), json.as_bytes()).map_err(write_failed)?;
    say!("{table}")?;
    sayln!("Output: {}", out.display())?;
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
