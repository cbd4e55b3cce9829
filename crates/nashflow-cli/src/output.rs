//! The output folder of `nashflow run` (the output folder of the README): `summary.json`,
//! `scenario.resolved.toml` and the trajectory: `trajectory.csv` (and `estimates.csv`) or, with
//! `[output] format = "npy"`, one NumPy file per array. Every file is written to a temporary
//! name in the folder and renamed into place, so a file is either whole or absent.

use anyhow::Context;
use nashflow::scenario::{OutputFormat, Problem};
use nashflow::sim::SimResult;
use std::path::Path;

pub use nashflow::report::{SETTLING_TOLERANCE, Summary, algorithm_name, rows};

/// The table `nashflow compare` prints and writes to `compare.txt`.
pub fn comparison_table(summaries: &[Summary]) -> String {
    let mut t = format!(
        "{:<28} {:<9} {:>12} {:>11} {:>10} {:>8} {:>9} {:>10} {}\n",
        "scenario",
        "law",
        "rel. dist.",
        "settling",
        "rate (1/s)",
        "method",
        "steps",
        "wall (s)",
        "stop"
    );
    for s in summaries {
        // a run cut short has not shown that it settles: its prefix proves nothing
        let finished = s.stop_kind == nashflow::sim::StopKind::Finished;
        let settle = match s.settling_time {
            _ if !finished => "-".into(),
            Some(v) => format!("{v:.3}"),
            None => "never".into(),
        };
        let rate = s.convergence_rate.map_or("-".into(), |v| format!("{v:.4}"));
        t.push_str(&format!(
            "{:<28} {:<9} {:>12.3e} {:>11} {:>10} {:>8} {:>9} {:>10.4} {}\n",
            s.scenario,
            s.algorithm,
            s.last.relative_distance,
            settle,
            rate,
            s.solver.method,
            s.solver.steps,
            s.solver.wall_seconds,
            s.stop_kind
        ));
    }
    t
}

/// The one-paragraph human summary printed after a run whose folder is `out`.
pub fn paragraph(summary: &Summary, out: &Path) -> String {
    let settle = match summary.settling_time {
        Some(t) => {
            format!("settled (relative distance ≤ {SETTLING_TOLERANCE:e} for good) at t = {t:.4}")
        }
        None => format!("did not settle to a relative distance of {SETTLING_TOLERANCE:e}"),
    };
    let rate = summary
        .convergence_rate
        .map_or("no rate fitted".into(), |r| format!("fitted rate {r:.4}/s"));
    format!(
        "{name}: {n} players (m = {m}, order {order}) under the {alg}, t = 0 → {t:.4} ({stop}).\n\
         Final relative distance to the Nash equilibrium {rel:.3e} (distance {d:.3e}, estimate error {e:.3e}); {settle}; {rate}.\n\
         Solver {method}: {steps} steps ({rej} rejected), {rhs} right-hand-side and {jac} Jacobian evaluations, {wall:.3} s wall.\n\
         Output: {out}",
        name = summary.scenario,
        n = summary.players,
        m = summary.dim,
        order = summary.order,
        alg = nashflow::report::law_phrase(&summary.algorithm, summary.distributed),
        t = summary.last.t,
        stop = summary.stop_reason,
        rel = summary.last.relative_distance,
        d = summary.last.distance,
        e = summary.last.estimate_error,
        method = summary.solver.method,
        steps = summary.solver.steps,
        rej = summary.solver.rejected_steps,
        rhs = summary.solver.rhs_evaluations,
        jac = summary.solver.jacobian_evaluations,
        wall = summary.solver.wall_seconds,
        out = out.display(),
    )
}

/// Writes the files of the output folder, each atomically.
pub fn write_all(
    out: &Path,
    scenario: &Problem,
    summary: &Summary,
    result: &SimResult,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&out.join("summary.json"), summary.to_json().as_bytes())?;
    match scenario.output_format() {
        OutputFormat::Npy => write_npy(out, result)?,
        _ => {
            write_atomic(&out.join("trajectory.csv"), &trajectory_csv(result)?)?;
            if let Some(estimates) = &result.estimates {
                write_atomic(
                    &out.join("estimates.csv"),
                    &estimates_csv(result, estimates)?,
                )?;
            }
        }
    }
    write_atomic(
        &out.join("scenario.resolved.toml"),
        scenario.to_toml().as_bytes(),
    )?;
    Ok(())
}

/// `t.npy` (T,), `x.npy` (T, N, m), `distance.npy` (T,), `estimate_error.npy` (T,) and, when
/// recorded, `estimates.npy` (T, N, N, m): little-endian f64, C order.
fn write_npy(out: &Path, result: &SimResult) -> anyhow::Result<()> {
    let t = result.times.len() as u64;
    let (n, m) = (result.players as u64, result.dim as u64);
    write_array(&out.join("t.npy"), &[t], &result.times)?;
    write_array(&out.join("x.npy"), &[t, n, m], &result.decisions)?;
    write_array(&out.join("distance.npy"), &[t], &result.distance)?;
    write_array(
        &out.join("estimate_error.npy"),
        &[t],
        &result.estimate_error,
    )?;
    if let Some(estimates) = &result.estimates {
        write_array(&out.join("estimates.npy"), &[t, n, n, m], estimates)?;
    }
    Ok(())
}

/// One `.npy` file of `shape` holding `values`, streamed through a buffer and renamed into
/// place.
fn write_array(path: &Path, shape: &[u64], values: &[f64]) -> anyhow::Result<()> {
    use npyz::WriterBuilder;
    use std::io::Write;
    let tmp = temporary(path);
    let file =
        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut buffered = std::io::BufWriter::new(file);
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut buffered)
        .begin_nd()?;
    writer.extend(values.iter().copied())?;
    writer.finish()?;
    buffered.flush()?;
    buffered
        .into_inner()
        .map_err(|e| e.into_error())?
        .sync_all()?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

/// `t,x_1_1,…,x_N_m,distance,estimate_error`, one row per sample.
fn trajectory_csv(result: &SimResult) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["t".to_string()];
    for i in 1..=result.players {
        for k in 1..=result.dim {
            header.push(format!("x_{i}_{k}"));
        }
    }
    header.push("distance".into());
    header.push("estimate_error".into());
    w.write_record(&header)?;
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    for (s, &t) in result.times.iter().enumerate() {
        row.clear();
        row.push(format!("{t}"));
        row.extend(result.decisions_at(s).iter().map(|v| format!("{v}")));
        row.push(format!("{}", result.distance[s]));
        row.push(format!("{}", result.estimate_error[s]));
        w.write_record(&row)?;
    }
    w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))
}

/// `t,xhat_1_1_1,…,xhat_N_N_m`: x̂ of holder i about player j, component k (1-based).
fn estimates_csv(result: &SimResult, estimates: &[f64]) -> anyhow::Result<Vec<u8>> {
    let (n, m) = (result.players, result.dim);
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["t".to_string()];
    for i in 1..=n {
        for j in 1..=n {
            header.extend((1..=m).map(|k| format!("xhat_{i}_{j}_{k}")));
        }
    }
    w.write_record(&header)?;
    let width = n * n * m;
    for (s, &t) in result.times.iter().enumerate() {
        let row = &estimates[s * width..(s + 1) * width];
        w.write_record(std::iter::once(format!("{t}")).chain(row.iter().map(|v| format!("{v}"))))?;
    }
    w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))
}

/// Writes `bytes` to a temporary file beside `path`, syncs it and renames it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let tmp = temporary(path);
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    f.write_all(bytes)?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

/// The temporary name a file is written to before it is renamed to `path`.
fn temporary(path: &Path) -> std::path::PathBuf {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    dir.join(format!(".{name}.tmp-{}", std::process::id()))
}
