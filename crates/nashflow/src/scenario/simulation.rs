//! `[simulation]`: horizon, tolerances, output grid and method (`auto` resolved here, once
//! the closed loop is built); and `[output]`, what of the run is recorded and in which format.

use super::ScenarioError;
use super::context::Ctx;
use super::resolve;
use super::spec::*;
use crate::closed_loop::DynClosedLoop;
use crate::sampled::Sampling;
use crate::sim::SimConfig;
use crate::solve::{self, Method, SolverConfig};

/// The most values a run records (samples × (N·m + 3): the decisions, the time and the two
/// distances, plus N²·m estimates per sample with `[output] estimates`), 800 MB of f64; more
/// is refused before the run starts.
pub const MAX_RECORDED: u64 = 100_000_000;

/// How the trajectory is written (`[output] format`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum OutputFormat {
    /// `trajectory.csv` (and `estimates.csv`).
    Csv,
    /// `t.npy`, `x.npy` (T, N, m), `distance.npy`, `estimate_error.npy` (and `estimates.npy`,
    /// (T, N, N, m)).
    Npy,
}

impl OutputFormat {
    /// `"csv"` or `"npy"`.
    pub fn parse(name: &str) -> Option<OutputFormat> {
        match name {
            "csv" => Some(OutputFormat::Csv),
            "npy" => Some(OutputFormat::Npy),
            _ => None,
        }
    }
}

/// The settings that need nothing but the section itself.
pub(super) struct Settings {
    rtol: f64,
    atol: f64,
    samples: usize,
    max_steps: usize,
    /// `None` for `auto`.
    method: Option<Method>,
    /// `[output] estimates`.
    estimates: bool,
}

/// Checks what the section says on its own (validated before the closed loop is built, so
/// that its errors are reported with the others).
pub(super) fn check_settings(
    cx: &Ctx<'_>,
    spec: &SimulationSpec,
    output: &OutputSpec,
) -> Result<Settings, ScenarioError> {
    let format = output.format.as_deref().unwrap_or("csv");
    if OutputFormat::parse(format).is_none() {
        return Err(cx.err(
            "output.format",
            format!("{format:?} is not a format: use \"csv\" or \"npy\""),
        ));
    }
    if spec.t_end <= 0.0 {
        return Err(cx.err("simulation.t_end", format!("{} must be > 0", spec.t_end)));
    }
    let rtol = spec.rtol.unwrap_or(resolve::RTOL);
    if !(rtol > 0.0 && rtol < 1.0) {
        return Err(cx.err("simulation.rtol", format!("{rtol} must be in (0, 1)")));
    }
    let atol = spec.atol.unwrap_or(resolve::ATOL);
    if atol <= 0.0 {
        return Err(cx.err("simulation.atol", format!("{atol} must be > 0")));
    }
    let samples = cx.count(
        "simulation.samples",
        spec.samples.unwrap_or(resolve::SAMPLES),
        2,
        10_000_000,
    )?;
    // t_k = t_end·k/(samples − 1) must stay finite for every k
    if !(spec.t_end * (samples - 1) as f64).is_finite() {
        return Err(cx.err(
            "simulation.t_end",
            format!(
                "{:?} is too large: t_end × (samples − 1) overflows, so the sample times would not be finite",
                spec.t_end
            ),
        ));
    }
    let max_steps = cx.count(
        "simulation.max_steps",
        spec.max_steps.unwrap_or(resolve::MAX_STEPS),
        1,
        i64::MAX,
    )?;
    let method = match spec.solver.as_deref().unwrap_or("auto") {
        "auto" => None,
        name => Some(
            name.parse::<Method>()
                .map_err(|e| cx.err("simulation.solver", e))?,
        ),
    };
    if let Some(bound) = spec.divergence_bound.filter(|b| *b <= 0.0) {
        return Err(cx.err(
            "simulation.divergence_bound",
            format!("{bound} must be > 0"),
        ));
    }
    Ok(Settings {
        rtol,
        atol,
        samples,
        max_steps,
        method,
        estimates: output.estimates.unwrap_or(false),
    })
}

/// Refuses a recording of more than [`MAX_RECORDED`] values for N = `n` players in R^`m`.
pub(super) fn check_recording(
    cx: &Ctx<'_>,
    settings: &Settings,
    n: usize,
    m: usize,
) -> Result<(), ScenarioError> {
    let nm = n as u64 * m as u64;
    let estimates = if settings.estimates { n as u64 * nm } else { 0 };
    let values = settings.samples as u64 * (nm + 3 + estimates);
    if values > MAX_RECORDED {
        let (key, what) = if settings.estimates {
            (
                "output.estimates",
                format!("{nm} decisions and {estimates} estimates"),
            )
        } else {
            ("simulation.samples", format!("{nm} decisions"))
        };
        return Err(cx.err(
            key,
            format!(
                "{} samples of {what} would record {values} values ({:.1} GB), above the limit of {MAX_RECORDED}: lower simulation.samples{}",
                settings.samples,
                values as f64 * 8e-9,
                if settings.estimates { " or set output.estimates = false" } else { "" }
            ),
        ));
    }
    Ok(())
}

/// The simulation settings for the built closed loop: the method `auto` picks and the default
/// divergence bound, both recorded in `spec`.
pub(super) fn finish(
    spec: &mut SimulationSpec,
    settings: Settings,
    cl: &DynClosedLoop,
    initial: &[f64],
    sampling: Sampling,
) -> SimConfig {
    let method = settings.method.unwrap_or_else(|| {
        if sampling.is_continuous() {
            solve::choose_method(cl, initial, spec.t_end)
        } else {
            crate::sim::choose_hybrid_method(&sampling, cl, initial, spec.t_end)
        }
    });
    spec.solver = Some(method.name().into());
    let scale = initial.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let divergence_bound = *spec.divergence_bound.get_or_insert(1e10 * scale);
    SimConfig {
        t_end: spec.t_end,
        samples: settings.samples,
        solver: SolverConfig {
            method,
            rtol: settings.rtol,
            atol: vec![settings.atol],
            max_steps: settings.max_steps,
            ..SolverConfig::default()
        },
        divergence_bound,
        record_estimates: settings.estimates,
        sampling,
    }
}
