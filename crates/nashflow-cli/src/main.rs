//! The `nashflow` command-line tool (DESIGN.md §3): `run`, `equilibrium`, `examples`.
//!
//! Exit codes: 0 success, 1 a run that failed midway (partial results kept), 2 bad input.

mod check;
mod examples;
mod output;
mod plots;
mod sweep;
mod tune;

use anyhow::Context;
use clap::{Parser, Subcommand};
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::scenario::Scenario;
use nashflow::sim::{simulate, simulate_until};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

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
        /// Do not draw the figures.
        #[arg(long)]
        no_plots: bool,
        /// Overwrite an existing, non-empty output folder.
        #[arg(long)]
        force: bool,
    },
    /// Run several scenarios and overlay their distance-to-NE curves (compare.png/.svg) with a
    /// table of settling time, rate, steps and wall time.
    Compare {
        /// Two or more scenario files.
        #[arg(required = true, num_args = 2..)]
        scenarios: Vec<PathBuf>,
        /// Output folder (default: out/compare/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Overwrite an existing, non-empty output folder.
        #[arg(long)]
        force: bool,
        /// Override a key in every scenario (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Report the paper's assumptions, its gain certificates and the local picture.
    Check {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Override a key of the scenario (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Also simulate, and report the measured rate beside the predicted one.
        #[arg(long)]
        run: bool,
        /// Bound on |x^(l)| for Lipschitz constants that only hold locally (e.g. vehicle drag).
        #[arg(long, default_value_t = 10.0)]
        region: f64,
    },
    /// Suggest gains: maximise the predicted local rate, or satisfy the paper's certificate
    /// with the least gain, within bounds; writes the tuned scenario.
    Tune {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// rate (default) | certificate.
        #[arg(long, default_value = "rate")]
        goal: String,
        /// Bounds of one gain, e.g. --bound eps=1:100 (default: a decade either side of the
        /// scenario's value). Gains: eps, alpha1, alpha2, alpha3, mu.
        #[arg(long = "bound", value_name = "GAIN=LO:HI")]
        bounds: Vec<String>,
        /// Candidates to evaluate.
        #[arg(long, default_value_t = 400)]
        budget: usize,
        /// Where to write the tuned scenario (default: out/<name>-tuned.toml).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a key of the scenario (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Do not simulate the original and the tuned scenario to compare measured rates.
        #[arg(long)]
        no_run: bool,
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
    /// Run every combination of the --grid values in parallel: a table (sweep.csv and the
    /// terminal) of converged / settling time / rate / final distance / wall time per point,
    /// and a heat map for two axes. Interrupted sweeps keep finished points (--resume).
    Sweep {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// One axis, KEY=V1,V2,… (repeatable; points are all combinations).
        #[arg(long = "grid", value_name = "KEY=V1,V2,…")]
        grids: Vec<String>,
        /// Points run at once (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output folder (default: out/<scenario name>-sweep[-KofM]/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue an interrupted sweep in its folder: run only the missing points.
        #[arg(long, conflicts_with = "force")]
        resume: bool,
        /// Overwrite an existing, non-empty output folder.
        #[arg(long)]
        force: bool,
        /// Run one slice of the grid, K/M (points k with k mod M = K − 1), e.g. for a Slurm
        /// array; join the slices with sweep-merge.
        #[arg(long, value_name = "K/M")]
        shard: Option<String>,
        /// Override a key in every point (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Do not draw the heat map.
        #[arg(long)]
        no_plots: bool,
    },
    /// Join the folders of sharded sweeps into one table (and heat map).
    SweepMerge {
        /// The shard folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Overwrite an existing, non-empty output folder.
        #[arg(long)]
        force: bool,
        /// Do not draw the heat map.
        #[arg(long)]
        no_plots: bool,
    },
    /// List the shipped scenarios.
    Examples,
}

/// An error with the exit code it maps to.
pub(crate) struct Failure {
    pub(crate) code: u8,
    pub(crate) error: anyhow::Error,
}

pub(crate) fn bad_input(error: impl Into<anyhow::Error>) -> Failure {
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
            eprintln!("{}", render_error(&error));
            ExitCode::from(code)
        }
    }
}

/// Renders an error for people: formula errors as miette diagnostics that underline the
/// offending span in the scenario text (each with file, line and column), others as text.
fn render_error(error: &anyhow::Error) -> String {
    use miette::{
        GraphicalReportHandler, GraphicalTheme, LabeledSpan, MietteDiagnostic, NamedSource,
    };
    let Some(nashflow::scenario::ScenarioError::Formula {
        origin,
        diagnostics,
    }) = error.downcast_ref::<nashflow::scenario::ScenarioError>()
    else {
        return format!("error: {error:#}");
    };
    let handler = GraphicalReportHandler::new_themed(GraphicalTheme::unicode_nocolor());
    let mut out = String::new();
    for d in diagnostics {
        let (line, col) = nashflow::scenario::line_column(&origin.text, d.span.start);
        let diag = MietteDiagnostic::new(format!(
            "{}:{line}:{col}: `{}`: {}",
            origin.name, d.key, d.message
        ))
        .with_label(LabeledSpan::at(d.span.clone(), d.message.clone()));
        let report = miette::Report::new(diag).with_source_code(NamedSource::new(
            origin.name.clone(),
            origin.text.to_string(),
        ));
        let mut text = String::new();
        if handler.render_report(&mut text, report.as_ref()).is_err() {
            text = format!(
                "error: {}:{line}:{col}: `{}`: {}",
                origin.name, d.key, d.message
            );
        }
        out.push_str(&text);
    }
    out.trim_end().to_owned()
}

fn dispatch(command: Command) -> Result<(), Failure> {
    match command {
        Command::Run {
            scenario,
            out,
            overrides,
            no_plots,
            force,
        } => run(&scenario, out, &overrides, !no_plots, force),
        Command::Compare {
            scenarios,
            out,
            overrides,
            force,
        } => compare(&scenarios, out, &overrides, force),
        Command::Equilibrium {
            scenario,
            overrides,
            json,
        } => equilibrium(&scenario, &overrides, json),
        Command::Check {
            scenario,
            overrides,
            json,
            run,
            region,
        } => check_cmd(&scenario, &overrides, json, run, region),
        Command::Tune {
            scenario,
            goal,
            bounds,
            budget,
            out,
            overrides,
            no_run,
        } => tune::run(&tune::Args {
            path: &scenario,
            goal: &goal,
            bounds: &bounds,
            budget,
            out,
            overrides: &overrides,
            simulate: !no_run,
        }),
        Command::Sweep {
            scenario,
            grids,
            jobs,
            out,
            resume,
            force,
            shard,
            overrides,
            no_plots,
        } => sweep::run(&sweep::Args {
            path: &scenario,
            grids: &grids,
            overrides: &overrides,
            jobs,
            out,
            resume,
            force,
            shard: shard.as_deref(),
            plots: !no_plots,
        }),
        Command::SweepMerge {
            dirs,
            out,
            force,
            no_plots,
        } => sweep::merge(&dirs, &out, force, !no_plots),
        Command::Examples => {
            examples::print();
            Ok(())
        }
    }
}

fn load(path: &Path, overrides: &[String]) -> Result<Scenario, Failure> {
    Scenario::load(path, overrides).map_err(bad_input)
}

fn check_cmd(
    path: &Path,
    overrides: &[String],
    json: bool,
    run: bool,
    region: f64,
) -> Result<(), Failure> {
    if !(region.is_finite() && region > 0.0) {
        return Err(bad_input(anyhow::anyhow!(
            "--region {region}: must be finite and > 0"
        )));
    }
    let spec = nashflow::scenario::load(path, overrides).map_err(bad_input)?;
    let (scenario, connectivity) = Scenario::build_unconnected(spec, path).map_err(bad_input)?;
    let options = nashflow::check::CheckOptions::default().with_region(region);
    let mut report = nashflow::check::check(&scenario.closed_loop, &options);
    let mut note = None;
    if run {
        match (&report.equilibrium, &connectivity) {
            (_, Some(_)) => {
                note = Some("--run skipped: the graph is not strongly connected".to_string())
            }
            (None, _) => note = Some("--run skipped: no reference equilibrium".to_string()),
            (Some(x), None) => {
                let r = simulate(&scenario.closed_loop, &scenario.initial, x, &scenario.sim)
                    .map_err(|e| Failure {
                        code: 1,
                        error: e.into(),
                    })?;
                report.measured_rate =
                    nashflow::sim::metrics::convergence_rate(&r.times, &r.distance);
            }
        }
    }
    let name = &scenario.resolved.scenario.name;
    let algorithm = output::algorithm_name(&scenario);
    if json {
        let mut v = serde_json::to_value(&report).expect("report serialises");
        v["scenario"] = serde_json::json!(name);
        v["algorithm"] = serde_json::json!(algorithm);
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        print!("{}", check::render(name, algorithm, &report));
        if let Some(n) = note {
            println!("  {n}");
        }
    }
    Ok(())
}

fn equilibrium(path: &Path, overrides: &[String], json: bool) -> Result<(), Failure> {
    let scenario = load(path, overrides)?;
    let game = scenario.closed_loop.game();
    let eq = solve_equilibrium(game, &NewtonOptions::default()).map_err(|e| {
        bad_input(anyhow::Error::new(e).context(format!("{}: `game`", path.display())))
    })?;
    let m = nashflow::game::Game::dim(game);
    let mono = nashflow::check::monotonicity(game, Some(&eq.x), &Default::default());
    if json {
        let v = serde_json::json!({
            "scenario": scenario.resolved.scenario.name,
            "equilibrium": output::rows(&eq.x, m),
            "residual": eq.residual,
            "iterations": eq.iterations,
            "omega": mono.omega,
            "theta": mono.theta,
            "estimated": mono.estimated(),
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
        println!(
            "ω = {:.6e} (strong monotonicity), θ = {:.6e} (Lipschitz){}",
            mono.omega,
            mono.theta,
            if mono.estimated() {
                ", estimated over a box around x*"
            } else {
                ", exact"
            }
        );
    }
    Ok(())
}

/// A scenario, its reference equilibrium and its simulated run.
pub(crate) struct Executed {
    scenario: Scenario,
    eq: nashflow::game::Equilibrium,
    result: nashflow::sim::SimResult,
}

/// Set by SIGINT/SIGTERM: the run stops at its next step and keeps what it computed.
pub(crate) fn interrupt_flag() -> &'static Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // registration only fails for forbidden signals; these two are allowed
            let _ = signal_hook::flag::register(sig, Arc::clone(&flag));
        }
        flag
    })
}

/// Refuses to write into an existing, non-empty folder unless `force`.
pub(crate) fn check_out_dir(out: &Path, force: bool) -> Result<(), Failure> {
    let non_empty = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !force {
        return Err(bad_input(anyhow::anyhow!(
            "output folder {} already exists and is not empty: pass --force to overwrite it, or --out DIR",
            out.display()
        )));
    }
    Ok(())
}

pub(crate) fn execute(scenario: Scenario, path: &Path) -> Result<Executed, Failure> {
    let eq =
        solve_equilibrium(scenario.closed_loop.game(), &NewtonOptions::default()).map_err(|e| {
            bad_input(anyhow::Error::new(e).context(format!("{}: `game`", path.display())))
        })?;
    let result = simulate_until(
        &scenario.closed_loop,
        &scenario.initial,
        &eq.x,
        &scenario.sim,
        interrupt_flag(),
    )
    .map_err(|e| Failure {
        code: 1,
        error: e.into(),
    })?;
    Ok(Executed {
        scenario,
        eq,
        result,
    })
}

fn run(
    path: &Path,
    out: Option<PathBuf>,
    overrides: &[String],
    plots: bool,
    force: bool,
) -> Result<(), Failure> {
    let scenario = load(path, overrides)?;
    let out = out.unwrap_or_else(|| Path::new("out").join(&scenario.resolved.scenario.name));
    check_out_dir(&out, force)?;
    let Executed {
        scenario,
        eq,
        result,
    } = execute(scenario, path)?;
    let summary = output::Summary::new(&scenario, &eq, &result);
    let write_failed = |error| Failure { code: 1, error };
    output::write_all(&out, &scenario, &summary, &result)
        .with_context(|| format!("writing the output folder {}", out.display()))
        .map_err(write_failed)?;
    if plots {
        plots::render_run(&out, &run_series(&scenario, &eq, &result))
            .with_context(|| format!("drawing the figures in {}", out.display()))
            .map_err(write_failed)?;
    }
    println!("{}", summary.paragraph(&out));
    if result.stop.is_finished() {
        return Ok(());
    }
    let hint = result
        .stop
        .hint(result.method)
        .map_or(String::new(), |h| format!("\nhint: {h}"));
    let interrupted = matches!(result.stop, nashflow::sim::StopReason::Interrupted { .. });
    Err(Failure {
        code: if interrupted { 130 } else { 1 },
        error: anyhow::anyhow!(
            "the run stopped early: {} (partial results written to {}){hint}",
            result.stop,
            out.display()
        ),
    })
}

/// The figure inputs of a run, with the scenario's axis labels.
fn run_series<'a>(
    scenario: &Scenario,
    eq: &'a nashflow::game::Equilibrium,
    result: &'a nashflow::sim::SimResult,
) -> plots::RunSeries<'a> {
    let meta = &scenario.resolved.scenario;
    let time_label = match &meta.time_unit {
        Some(u) => format!("time ({u})"),
        None => "time".to_owned(),
    };
    plots::RunSeries {
        title: format!(
            "{} ({}-based law)",
            meta.name,
            output::algorithm_name(scenario)
        ),
        decision_label: meta
            .decision_label
            .clone()
            .unwrap_or_else(|| "decision x_i".into()),
        decision_unit: meta.decision_unit.clone(),
        outline: nashflow::game::Game::kind(scenario.closed_loop.game()) == "formation",
        time_label,
        players: result.players,
        dim: result.dim,
        times: &result.times,
        decisions: &result.decisions,
        equilibrium: &eq.x,
        distance: &result.distance,
        estimate_error: &result.estimate_error,
    }
}

fn compare(
    paths: &[PathBuf],
    out: Option<PathBuf>,
    overrides: &[String],
    force: bool,
) -> Result<(), Failure> {
    let out = out.unwrap_or_else(|| Path::new("out").join("compare"));
    check_out_dir(&out, force)?;
    let runs = paths
        .iter()
        .map(|p| execute(load(p, overrides)?, p))
        .collect::<Result<Vec<_>, _>>()?;
    let write_failed = |error| Failure { code: 1, error };
    std::fs::create_dir_all(&out)
        .with_context(|| format!("creating {}", out.display()))
        .map_err(write_failed)?;
    let relative: Vec<Vec<f64>> = runs.iter().map(|r| r.result.relative_distance()).collect();
    let curves: Vec<plots::Curve<'_>> = runs
        .iter()
        .zip(&relative)
        .map(|(r, rel)| plots::Curve {
            label: format!(
                "{} ({})",
                r.scenario.resolved.scenario.name,
                output::algorithm_name(&r.scenario)
            ),
            times: &r.result.times,
            values: rel,
        })
        .collect();
    plots::render_compare(&out, &curves).map_err(write_failed)?;
    let summaries: Vec<output::Summary> = runs
        .iter()
        .map(|r| output::Summary::new(&r.scenario, &r.eq, &r.result))
        .collect();
    let table = output::comparison_table(&summaries);
    output::write_atomic(&out.join("compare.txt"), table.as_bytes()).map_err(write_failed)?;
    let json = serde_json::to_string_pretty(&summaries).expect("json") + "\n";
    output::write_atomic(&out.join("compare.json"), json.as_bytes()).map_err(write_failed)?;
    print!("{table}");
    println!("Output: {}", out.display());
    let failed: Vec<&str> = runs
        .iter()
        .filter(|r| !r.result.stop.is_finished())
        .map(|r| r.scenario.resolved.scenario.name.as_str())
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure {
            code: 1,
            error: anyhow::anyhow!("runs stopped early: {}", failed.join(", ")),
        })
    }
}
