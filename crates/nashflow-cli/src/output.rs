//! The output folder of `nashflow run` (the output folder of the README): `summary.json`,
//! `scenario.resolved.toml` and the trajectory: `trajectory.csv` (and `estimates.csv`) or, with
//! `[output] format = "npy"`, one NumPy file per array. Every file is written to a temporary
//! name in the folder and renamed into place, so a file is either whole or absent.

use anyhow::Context;
use nashflow::game::Equilibrium;
use nashflow::scenario::{OutputFormat, Problem};
use nashflow::sim::{SimResult, metrics};
use serde::Serialize;
use std::path::Path;

/// Relative distance below which, from some time on, a run counts as converged.
pub const SETTLING_TOLERANCE: f64 = 1e-3;

/// Splits a flat N·m vector into N rows of m values.
pub fn rows(flat: &[f64], m: usize) -> Vec<Vec<f64>> {
    flat.chunks(m).map(<[f64]>::to_vec).collect()
}

/// `"state"` or `"output"`: the law the scenario runs.
pub fn algorithm_name(scenario: &Problem) -> &'static str {
    if scenario.closed_loop().observer().is_some() {
        "output"
    } else {
        "state"
    }
}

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

/// `summary.json`.
#[derive(Serialize, Debug)]
pub struct Summary {
    scenario: String,
    algorithm: String,
    players: usize,
    dim: usize,
    order: usize,
    t_end: f64,
    equilibrium: Vec<Vec<f64>>,
    equilibrium_residual: f64,
    initial_distance: f64,
    #[serde(rename = "final")]
    pub(crate) last: Final,
    pub(crate) converged: bool,
    pub(crate) settling_time: Option<f64>,
    pub(crate) convergence_rate: Option<f64>,
    pub(crate) stop_reason: String,
    pub(crate) stop_kind: nashflow::sim::StopKind,
    #[serde(skip_serializing_if = "Option::is_none")]
    hint: Option<String>,
    gains: Gains,
    pub(crate) solver: Solver,
    /// With `[network]` or `[controller]`: what the network carried.
    #[serde(skip_serializing_if = "Option::is_none")]
    network: Option<nashflow::sampled::NetworkStats>,
    /// With `[controller]`: what the digital controller did.
    #[serde(skip_serializing_if = "Option::is_none")]
    controller: Option<nashflow::sampled::ControllerStats>,
}

#[derive(Serialize, Debug)]
pub(crate) struct Final {
    t: f64,
    x: Vec<Vec<f64>>,
    distance: f64,
    pub(crate) relative_distance: f64,
    estimate_error: f64,
}

#[derive(Serialize, Debug)]
struct Gains {
    alpha1: f64,
    alpha2: f64,
    alpha3: f64,
    eps: f64,
    k: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mu: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    beta: Option<Vec<f64>>,
}

#[derive(Serialize, Debug)]
pub(crate) struct Solver {
    method: String,
    rtol: f64,
    atol: f64,
    pub(crate) steps: usize,
    rejected_steps: usize,
    rhs_evaluations: usize,
    jacobian_evaluations: usize,
    jvp_evaluations: usize,
    wall_seconds: f64,
}

impl Summary {
    /// The summary of `result` for `scenario` against the reference `eq`.
    pub fn new(scenario: &Problem, eq: &Equilibrium, result: &SimResult) -> Summary {
        let last = result.times.len() - 1;
        let rel = result.relative_distance();
        let settling_time = metrics::settling_time(&result.times, &rel, SETTLING_TOLERANCE);
        let law = scenario.closed_loop().law();
        let g = law.gains();
        Summary {
            scenario: scenario.spec().scenario.name.clone(),
            algorithm: if scenario.closed_loop().observer().is_some() {
                "output"
            } else {
                "state"
            }
            .into(),
            players: result.players,
            dim: result.dim,
            order: law.order(),
            t_end: scenario.sim().t_end,
            equilibrium: rows(&eq.x, result.dim),
            equilibrium_residual: eq.residual,
            initial_distance: result.initial_distance(),
            last: Final {
                t: result.times[last],
                x: rows(result.decisions_at(last), result.dim),
                distance: result.distance[last],
                relative_distance: rel[last],
                estimate_error: result.estimate_error[last],
            },
            converged: result.stop.is_finished() && settling_time.is_some(),
            settling_time,
            convergence_rate: metrics::convergence_rate(&result.times, &result.distance),
            stop_reason: result.stop.to_string(),
            stop_kind: result.stop.kind(),
            hint: result.stop.hint(result.method),
            gains: Gains {
                alpha1: g.alpha1,
                alpha2: g.alpha2,
                alpha3: g.alpha3,
                eps: g.eps,
                k: law.polynomial().coefficients().to_vec(),
                mu: scenario.closed_loop().observer().map(|o| o.mu()),
                beta: scenario.spec().algorithm.beta.clone(),
            },
            solver: Solver {
                method: result.method.name().into(),
                rtol: scenario.sim().solver.rtol,
                atol: scenario.sim().solver.atol[0],
                steps: result.stats.steps,
                rejected_steps: result.stats.rejected_steps,
                rhs_evaluations: result.stats.rhs_evaluations,
                jacobian_evaluations: result.stats.jacobian_evaluations,
                jvp_evaluations: result.stats.jvp_evaluations,
                wall_seconds: result.wall_seconds,
            },
            network: result.network,
            controller: result.controller,
        }
    }

    /// The one-paragraph human summary printed after a run.
    pub fn paragraph(&self, out: &Path) -> String {
        let settle = match self.settling_time {
            Some(t) => format!(
                "settled (relative distance ≤ {SETTLING_TOLERANCE:e} for good) at t = {t:.4}"
            ),
            None => format!("did not settle to a relative distance of {SETTLING_TOLERANCE:e}"),
        };
        let rate = self
            .convergence_rate
            .map_or("no rate fitted".into(), |r| format!("fitted rate {r:.4}/s"));
        format!(
            "{name}: {n} players (m = {m}, order {order}) under the {alg}-based law, t = 0 → {t:.4} ({stop}).\n\
             Final relative distance to the Nash equilibrium {rel:.3e} (distance {d:.3e}, estimate error {e:.3e}); {settle}; {rate}.\n\
             Solver {method}: {steps} steps ({rej} rejected), {rhs} right-hand-side and {jac} Jacobian evaluations, {wall:.3} s wall.\n\
             Output: {out}",
            name = self.scenario,
            n = self.players,
            m = self.dim,
            order = self.order,
            alg = self.algorithm,
            t = self.last.t,
            stop = self.stop_reason,
            rel = self.last.relative_distance,
            d = self.last.distance,
            e = self.last.estimate_error,
            method = self.solver.method,
            steps = self.solver.steps,
            rej = self.solver.rejected_steps,
            rhs = self.solver.rhs_evaluations,
            jac = self.solver.jacobian_evaluations,
            wall = self.solver.wall_seconds,
            out = out.display(),
        )
    }
}

/// Writes the files of the output folder, each atomically.
pub fn write_all(
    out: &Path,
    scenario: &Problem,
    summary: &Summary,
    result: &SimResult,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let json = serde_json::to_string_pretty(summary)? + "\n";
    write_atomic(&out.join("summary.json"), json.as_bytes())?;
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
