//! The `nashflow` command-line tool (DESIGN.md §3): `run`, `equilibrium`, `examples`.
//!
//! Exit codes: 0 success, 1 a run that failed midway (partial results kept), 2 bad input.

mod examples;
mod output;

use anyhow::Context;
use clap::{Parser, Subcommand};
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::scenario::Scenario;
use nashflow::sim::simulate;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Distributed Nash-equilibrium seeking for high-order nonlinear players over
/// weight-unbalanced digraphs (Deng & Luo).
#[derive(Parser, Debug)]
#[command(name = "nashflow", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate a scenario and write its output folder.
    Run {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output folder (default: out/<scenario name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a key of the scenario, e.g. --set algorithm.eps=10 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Print the reference Nash equilibrium of a scenario's game.
    Equilibrium {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Override a key of the scenario (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// List the shipped scenarios.
    Examples,
}

/// An error with the exit code it maps to.
struct Failure {
    code: u8,
    error: anyhow::Error,
}

fn bad_input(error: impl Into<anyhow::Error>) -> Failure {
    Failure {
        code: 2,
        error: error.into(),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure { code, error }) => {
            eprintln!("error: {error:#}");
            ExitCode::from(code)
        }
    }
}

fn dispatch(command: Command) -> Result<(), Failure> {
    match command {
        Command::Run {
            scenario,
            out,
            overrides,
        } => run(&scenario, out, &overrides),
        Command::Equilibrium {
            scenario,
            overrides,
            json,
        } => equilibrium(&scenario, &overrides, json),
        Command::Examples => {
            examples::print();
            Ok(())
        }
    }
}

fn load(path: &Path, overrides: &[String]) -> Result<Scenario, Failure> {
    Scenario::load(path, overrides).map_err(bad_input)
}

fn equilibrium(path: &Path, overrides: &[String], json: bool) -> Result<(), Failure> {
    let scenario = load(path, overrides)?;
    let game = scenario.closed_loop.game();
    let eq = solve_equilibrium(game, &NewtonOptions::default()).map_err(|e| {
        bad_input(anyhow::Error::new(e).context(format!("{}: `game`", path.display())))
    })?;
    let m = nashflow::game::Game::dim(game);
    if json {
        let v = serde_json::json!({
            "scenario": scenario.resolved.scenario.name,
            "equilibrium": output::rows(&eq.x, m),
            "residual": eq.residual,
            "iterations": eq.iterations,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!(
            "Nash equilibrium of {} ({} game, {} players, m = {m}), ‖F(x*)‖ = {:.3e} after {} Newton iterations:",
            scenario.resolved.scenario.name,
            nashflow::game::Game::kind(game),
            eq.x.len() / m,
            eq.residual,
            eq.iterations
        );
        for (i, row) in eq.x.chunks(m).enumerate() {
            let vals: Vec<String> = row.iter().map(|v| format!("{v:.10}")).collect();
            println!("  x_{} = [{}]", i + 1, vals.join(", "));
        }
    }
    Ok(())
}

fn run(path: &Path, out: Option<PathBuf>, overrides: &[String]) -> Result<(), Failure> {
    let scenario = load(path, overrides)?;
    let eq =
        solve_equilibrium(scenario.closed_loop.game(), &NewtonOptions::default()).map_err(|e| {
            bad_input(anyhow::Error::new(e).context(format!("{}: `game`", path.display())))
        })?;
    let out = out.unwrap_or_else(|| Path::new("out").join(&scenario.resolved.scenario.name));
    let result = simulate(
        &scenario.closed_loop,
        &scenario.initial,
        &eq.x,
        &scenario.sim,
    )
    .map_err(|e| Failure {
        code: 1,
        error: e.into(),
    })?;
    let summary = output::Summary::new(&scenario, &eq, &result);
    output::write_all(&out, &scenario, &summary, &result)
        .with_context(|| format!("writing the output folder {}", out.display()))
        .map_err(|error| Failure { code: 1, error })?;
    println!("{}", summary.paragraph(&out));
    if result.stop.is_finished() {
        Ok(())
    } else {
        Err(Failure {
            code: 1,
            error: anyhow::anyhow!(
                "the run stopped early: {} (partial results written to {})",
                result.stop,
                out.display()
            ),
        })
    }
}
