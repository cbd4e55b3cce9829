//! `nashflow equilibrium`: the reference Nash equilibrium of a scenario's game.

use super::load;
use crate::exit::{Failure, bad_input};
use crate::output;
use crate::say::sayln;
use std::path::Path;

/// `nashflow equilibrium`: prints the reference Nash equilibrium of the scenario's game.
pub fn equilibrium(path: &Path, overrides: &[String], json: bool) -> Result<(), Failure> {
    let scenario = load(path, overrides)?;
    let game = scenario.closed_loop().game();
    let eq = nashflow::report::equilibrium(&scenario).map_err(bad_input)?;
    let m = nashflow::game::Game::dim(game);
    let mono = nashflow::check::monotonicity(game, Some(&eq.x), &Default::default());
    if json {
        let v = serde_json::json!({
            "scenario": scenario.spec().scenario.name,
            "equilibrium": output::rows(&eq.x, m),
            "residual": eq.residual,
            "iterations": eq.iterations,
            "omega": mono.omega,
            "theta": mono.theta,
            "estimated": mono.estimated(),
        });
        sayln!("{}", serde_json::to_string_pretty(&v).expect("json"))?;
    } else {
        sayln!(
            "Nash equilibrium of {} ({} game, {} players, m = {m}), ‖F(x*)‖ = {:.3e} after {} Newton iterations:",
            scenario.spec().scenario.name,
            nashflow::game::Game::kind(game),
            eq.x.len() / m,
            eq.residual,
            eq.iterations
        )?;
        for (i, row) in eq.x.chunks(m).enumerate() {
            let vals: Vec<String> = row.iter().map(|v| format!("{v:.10}")).collect();
            sayln!("  x_{} = [{}]", i + 1, vals.join(", "))?;
        }
        sayln!(
            "ω = {:.6e} (strong monotonicity), θ = {:.6e} (Lipschitz){}",
            mono.omega,
            mono.theta,
            if mono.estimated() {
                ", estimated over a box around x*"
            } else {
                ", exact"
            }
        )?;
    }
    Ok(())
}
