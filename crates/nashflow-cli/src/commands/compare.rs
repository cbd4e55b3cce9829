//! `nashflow compare`: several runs, their distance curves overlaid and a table; with
//! `--laws`, one scenario under several laws, each beside its local picture from `check`.

use super::{bad_input, execute, load};
use crate::exit::{Exit, Failure};
use crate::say::{say, sayln};
use crate::{folder, output, plots};
use anyhow::Context;
use nashflow::sim::StopKind;
use std::path::{Path, PathBuf};

/// `nashflow compare`: runs the scenarios and writes their overlaid curves and table.
pub fn compare(
    paths: &[PathBuf],
    out: Option<PathBuf>,
    overrides: &[String],
    force: bool,
    quiet: bool,
) -> Result<(), Failure> {
    if paths.len() < 2 {
        return Err(bad_input(anyhow::anyhow!(
            "compare needs two or more scenarios, or one with --laws"
        )));
    }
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
    let labels: Vec<String> = runs
        .iter()
        .map(|r| {
            format!(
                "{} ({})",
                r.scenario.spec().scenario.name,
                output::algorithm_name(&r.scenario)
            )
        })
        .collect();
    let written = write(staged.dir(), (&runs, &labels), &summaries, &table);
    let failed: Vec<String> = runs
        .iter()
        .filter(|r| !r.result.stop.is_finished())
        .map(|r| r.scenario.name().to_owned())
        .collect();
    let interrupted = runs
        .iter()
        .any(|r| matches!(r.result.stop, nashflow::sim::StopReason::Interrupted { .. }));
    finish(staged, &out, written, &table, (&failed, interrupted))
}

/// `nashflow compare SCENARIO --laws L1,L2,…`: the scenario under each law, their curves
/// overlaid, and a table of each law's outcome beside its local spectral abscissa from
/// `check` (`compare.txt`, `laws.json`; `compare.json` holds the summaries). A law whose run
/// diverges is a result: the exit code is 1 only for a run that stopped otherwise.
pub fn compare_laws(
    paths: &[PathBuf],
    laws: &[String],
    out: Option<PathBuf>,
    overrides: &[String],
    force: bool,
    quiet: bool,
) -> Result<(), Failure> {
    let [path] = paths else {
        return Err(bad_input(anyhow::anyhow!(
            "--laws runs one scenario under several laws: give one scenario, not {}",
            paths.len()
        )));
    };
    if laws.len() > MAX_LAWS {
        return Err(bad_input(anyhow::anyhow!(
            "--laws: {} laws, more than the {MAX_LAWS} one comparison runs",
            laws.len()
        )));
    }
    let choices = laws
        .iter()
        .map(|l| nashflow::scenario::LawChoice::parse(l))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad_input(anyhow::anyhow!("--laws: {e}")))?;
    let problems = choices
        .iter()
        .map(|law| nashflow::scenario::Problem::load_for_law(path, overrides, law))
        .collect::<Result<Vec<_>, _>>()
        .map_err(bad_input)?;
    let labels: Vec<String> = problems.iter().map(|p| p.law_label()).collect();
    nashflow::scenario::distinct_laws(laws, &labels)
        .map_err(|e| bad_input(anyhow::anyhow!("--laws: {e}")))?;
    let out = out.unwrap_or_else(|| Path::new("out").join("compare"));
    let staged = folder::stage(&out, force)?;
    let runs = problems
        .into_iter()
        .map(|p| execute(p, quiet))
        .collect::<Result<Vec<_>, _>>()?;
    let summaries: Vec<output::Summary> = runs
        .iter()
        .map(|r| output::Summary::new(&r.scenario, &r.eq, &r.result))
        .collect();
    let rows: Vec<nashflow::report::LawRow> = runs
        .iter()
        .zip(&summaries)
        .map(|(r, s)| {
            let options = nashflow::check::CheckOptions::default()
                .with_sampling(r.scenario.sim().sampling.clone(), false);
            let report = r.scenario.closed_loop().check(&options);
            nashflow::report::law_row(&r.scenario, s, &report)
        })
        .collect();
    let table = nashflow::report::law_table(&rows);
    let labels: Vec<String> = rows
        .iter()
        .map(|r| match r.distributed {
            true => r.law.clone(),
            false => format!("{} (not distributed)", r.law),
        })
        .collect();
    let written = write(staged.dir(), (&runs, &labels), &summaries, &table).and_then(|()| {
        let json = serde_json::to_string_pretty(&rows)? + "\n";
        output::write_atomic(&staged.dir().join("laws.json"), json.as_bytes())
    });
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| !matches!(r.stop_kind, StopKind::Finished | StopKind::Diverged))
        .map(|r| format!("{} ({})", r.law, r.stop_kind))
        .collect();
    let interrupted = rows.iter().any(|r| r.stop_kind == StopKind::Interrupted);
    finish(staged, &out, written, &table, (&failed, interrupted))
}

/// The most laws one `compare --laws` runs.
pub const MAX_LAWS: usize = 32;

/// Puts the staged folder in place (as partial results when a run stopped early), prints
/// `table`, and fails naming the runs that stopped early: exit 1, or 130 when one was
/// interrupted.
fn finish(
    staged: folder::Staged,
    out: &Path,
    written: anyhow::Result<()>,
    table: &str,
    (failed, interrupted): (&[String], bool),
) -> Result<(), Failure> {
    let committed = staged
        .commit(written.is_ok() && failed.is_empty())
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
    if failed.is_empty() {
        return Ok(());
    }
    Err(Failure {
        exit: if interrupted {
            Exit::Interrupted
        } else {
            Exit::RunFailed
        },
        error: anyhow::anyhow!("runs stopped early: {}", failed.join(", ")),
    })
}

/// The files of a comparison's folder, into `dir`: the runs' curves under their labels, the
/// table and the summaries.
fn write(
    dir: &Path,
    (runs, labels): (&[super::Executed], &[String]),
    summaries: &[output::Summary],
    table: &str,
) -> anyhow::Result<()> {
    let relative: Vec<Vec<f64>> = runs.iter().map(|r| r.result.relative_distance()).collect();
    let curves: Vec<plots::Curve<'_>> = runs
        .iter()
        .zip(&relative)
        .zip(labels)
        .map(|((r, rel), label)| plots::Curve {
            label: label.clone(),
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
