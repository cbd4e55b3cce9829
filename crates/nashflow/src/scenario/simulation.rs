//! `[simulation]`: horizon, tolerances, output grid and method (`auto` resolved here, once
//! the closed loop is built).

use super::ScenarioError;
use super::context::Ctx;
use super::resolve;
use super::spec::*;
use crate::closed_loop::DynClosedLoop;
use crate::sim::SimConfig;
use crate::solve::{self, Method, SolverConfig};

/// The most values a run records (samples × (N·m + 3): the decisions, the time and the two
/// distances), 800 MB of f64; more is refused before the run starts.
pub const MAX_RECORDED: u64 = 100_000_000;

/// The settings that need nothing but the section itself.
pub(super) struct Settings {
    rtol: f64,
    atol: f64,
    samples: usize,
    max_steps: usize,
    /// `None` for `auto`.
    method: Option<Method>,
}

/// Checks what the section says on its own (validated before the closed loop is built, so
/// that its errors are reported with the others).
pub(super) fn check_settings(
    cx: &Ctx<'_>,
    spec: &SimulationSpec,
) -> Result<Settings, ScenarioError> {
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
    })
}

/// Refuses a recording of more than [`MAX_RECORDED`] values for `nm` = N·m decisions.
pub(super) fn check_recording(
    cx: &Ctx<'_>,
    settings: &Settings,
    nm: usize,
) -> Result<(), ScenarioError> {
    let values = settings.samples as u64 * (nm as u64 + 3);
    if values > MAX_RECORDED {
        return Err(cx.err(
            "simulation.samples",
            format!(
                "{} samples of {nm} decisions would record {values} values ({:.1} GB), above the limit of {MAX_RECORDED}: lower samples",
                settings.samples,
                values as f64 * 8e-9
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
) -> SimConfig {
    let method = settings
        .method
        .unwrap_or_else(|| solve::choose_method(cl, initial, spec.t_end));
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
        },
        divergence_bound,
    }
}
