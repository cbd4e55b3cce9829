//! `[simulation]`: horizon, tolerances, output grid and method (`auto` resolved here).

use super::ScenarioError;
use super::context::Ctx;
use super::spec::*;
use crate::closed_loop::DynClosedLoop;
use crate::sim::SimConfig;
use crate::solve::{self, Method, SolverConfig};

pub(super) fn build_simulation(
    cx: &Ctx<'_>,
    spec: &mut SimulationSpec,
    cl: &DynClosedLoop,
    initial: &[f64],
) -> Result<SimConfig, ScenarioError> {
    if spec.t_end <= 0.0 {
        return Err(cx.err("simulation.t_end", format!("{} must be > 0", spec.t_end)));
    }
    let rtol = spec.rtol.unwrap_or(super::resolve::RTOL);
    if !(rtol > 0.0 && rtol < 1.0) {
        return Err(cx.err("simulation.rtol", format!("{rtol} must be in (0, 1)")));
    }
    let atol = spec.atol.unwrap_or(super::resolve::ATOL);
    if atol <= 0.0 {
        return Err(cx.err("simulation.atol", format!("{atol} must be > 0")));
    }
    let samples = cx.count(
        "simulation.samples",
        spec.samples.unwrap_or(super::resolve::SAMPLES),
        2,
        10_000_000,
    )?;
    let max_steps = cx.count(
        "simulation.max_steps",
        spec.max_steps.unwrap_or(super::resolve::MAX_STEPS),
        1,
        i64::MAX,
    )?;
    let name = spec.solver.clone().unwrap_or_else(|| "auto".into());
    let method = if name == "auto" {
        solve::choose_method(cl, initial, spec.t_end)
    } else {
        name.parse::<Method>()
            .map_err(|e| cx.err("simulation.solver", e))?
    };
    spec.solver = Some(method.name().into());
    let scale = initial.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let divergence_bound = *spec.divergence_bound.get_or_insert(1e10 * scale);
    if divergence_bound <= 0.0 {
        return Err(cx.err(
            "simulation.divergence_bound",
            format!("{divergence_bound} must be > 0"),
        ));
    }
    Ok(SimConfig {
        t_end: spec.t_end,
        samples,
        solver: SolverConfig {
            method,
            rtol,
            atol: vec![atol],
            max_steps,
        },
        divergence_bound,
    })
}
