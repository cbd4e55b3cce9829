//! `[dynamics]`: the players' plants (sys), sized against the graph and the game's m.

use super::ScenarioError;
use super::context::Ctx;
use super::formulas;
use super::spec::*;
use crate::dynamics::{self, PlayerDynamics};

/// The largest order n accepted.
pub const MAX_ORDER: i64 = 64;

/// The order the section declares, when it is in range: for validating the law when the
/// dynamics themselves fail to build.
pub(super) fn declared_order(spec: &DynamicsSpec) -> Option<usize> {
    let order = match spec {
        DynamicsSpec::Integrator { order } | DynamicsSpec::Expr { order, .. } => *order,
        DynamicsSpec::Vehicle { order, .. } => order.unwrap_or(2),
    };
    (1..=MAX_ORDER).contains(&order).then_some(order as usize)
}

/// Builds the dynamics of `n` players with decisions in R^`m`.
pub(super) fn build_dynamics(
    cx: &Ctx<'_>,
    spec: &DynamicsSpec,
    n: usize,
    m: usize,
    source: Option<&Source>,
) -> Result<Box<dyn PlayerDynamics>, ScenarioError> {
    match spec {
        DynamicsSpec::Integrator { order } => {
            let order = cx.count("dynamics.order", *order, 1, MAX_ORDER)?;
            let plant =
                dynamics::Integrator::new(order).map_err(|e| cx.caused("dynamics.order", e))?;
            Ok(Box::new(plant))
        }
        DynamicsSpec::Expr {
            order,
            params,
            unknown,
            drift,
        } => {
            let order = cx.count("dynamics.order", *order, 1, MAX_ORDER)?;
            let origin = formulas::Origin {
                file: cx.file,
                source,
                players: n,
                dim: m,
            };
            formulas::expr_dynamics(&origin, order, params.as_ref(), unknown.as_ref(), drift)
        }
        DynamicsSpec::Vehicle {
            order,
            drag,
            air_density,
            players,
        } => vehicles(cx, *order, *drag, *air_density, players, n),
    }
}

/// Example 1's vehicles (`tab.veh`), one per player, of order 2.
fn vehicles(
    cx: &Ctx<'_>,
    order: Option<i64>,
    drag: Option<DragSpec>,
    air_density: Option<f64>,
    players: &[VehicleSpec],
    n: usize,
) -> Result<Box<dyn PlayerDynamics>, ScenarioError> {
    if order.is_some_and(|o| o != 2) {
        return Err(cx.err("dynamics.order", "vehicles are of order 2 by nature"));
    }
    if players.len() != n {
        return Err(cx.err(
            "dynamics.players",
            format!(
                "has {} vehicles, expected {n} (one per player)",
                players.len()
            ),
        ));
    }
    let law = match drag.unwrap_or(DragSpec::Signed) {
        DragSpec::Signed => dynamics::DragLaw::Signed,
        DragSpec::Paper => dynamics::DragLaw::Paper,
    };
    let rho = air_density.unwrap_or(super::resolve::AIR_DENSITY);
    if rho < 0.0 {
        return Err(cx.err("dynamics.air_density", format!("{rho} must be ≥ 0")));
    }
    let params: Vec<dynamics::VehicleParams> = players
        .iter()
        .map(|p| dynamics::VehicleParams {
            mass: p.mass,
            area: p.area,
            drag_coeff: p.drag_coeff,
            mech_drag: p.mech_drag,
        })
        .collect();
    let plants = dynamics::Vehicles::new(&params, rho, law).map_err(|i| {
        cx.err(
            format!("dynamics.players[{}]", i + 1),
            "mass must be > 0, area and drag_coeff ≥ 0",
        )
    })?;
    Ok(Box::new(plants))
}
