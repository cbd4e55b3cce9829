//! The defaults of every section, written in one place and filled in before validation, so
//! that validation only reads and the resolved scenario states every value it ran with.
//! Defaults that follow from other values (k and β from the order, the divergence bound from
//! the initial state, the method `auto` picks, drawn values, generated edges) are filled in
//! by the section that computes them.

use super::spec::*;

/// ρ of the vehicles, kg/m³ (air at sea level).
pub const AIR_DENSITY: f64 = 1.225;
/// `simulation.rtol`.
pub const RTOL: f64 = 1e-8;
/// `simulation.atol`.
pub const ATOL: f64 = 1e-10;
/// `simulation.samples`.
pub const SAMPLES: i64 = 2001;
/// `simulation.max_steps`.
pub const MAX_STEPS: i64 = 10_000_000;

/// Fills in every default that does not depend on other values.
pub(super) fn defaults(spec: &mut ScenarioFile) {
    match &mut spec.game {
        GameSpec::Market { dim, .. } | GameSpec::Expr { dim, .. } => {
            dim.get_or_insert(1);
        }
        GameSpec::Formation { dim, offsets, .. } => {
            if let (None, Some(first)) = (&dim, offsets.first()) {
                *dim = Some(first.len() as i64);
            }
        }
        GameSpec::Quadratic { .. } => {}
    }
    if let DynamicsSpec::Vehicle {
        order,
        drag,
        air_density,
        ..
    } = &mut spec.dynamics
    {
        order.get_or_insert(2); // by nature: position and velocity
        drag.get_or_insert(DragSpec::Signed);
        air_density.get_or_insert(AIR_DENSITY);
    }
    let initial = &mut spec.initial;
    if spec.algorithm.kind == AlgorithmKind::Output {
        initial.observer.get_or_insert(ObserverStart::Measured);
    }
    let sim = &mut spec.simulation;
    sim.rtol.get_or_insert(RTOL);
    sim.atol.get_or_insert(ATOL);
    sim.samples.get_or_insert(SAMPLES);
    sim.max_steps.get_or_insert(MAX_STEPS);
    sim.solver.get_or_insert_with(|| "auto".into());
    let output = &mut spec.output;
    output.format.get_or_insert_with(|| "csv".into());
    output.estimates.get_or_insert(false);
}
