//! The `nashflow` command-line tool: one module per verb under `commands/`.
//!
//! Exit codes ([`exit::Exit`]): 0 success, 1 a run that failed midway (partial results kept),
//! 2 bad input (checked before computing), 130 interrupted.

use std::io::Write;

mod commands;
mod exit;
mod folder;
mod output;
mod plots;
mod progress;
mod render;
mod say;

use clap::{CommandFactory, Parser, Subcommand};
use commands::{agents, check, compare, equilibrium, examples, run, shell, sweep, tune};
use exit::{Exit, Failure};
use std::path::PathBuf;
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
        /// Do not draw the figures.
        #[arg(long)]
        no_plots: bool,
        /// Write into a non-empty folder nashflow did not write, replacing only the files of
        /// the same names (a folder nashflow wrote is replaced without it).
        #[arg(long)]
        force: bool,
        /// Draw no progress bar (it is drawn on a terminal only, for runs over a second).
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run one player as its own process: the digital controller of `[controller]`, its
    /// plant simulated from the scenario, its messages over zenoh (started by `launch`).
    Agent {
        #[command(flatten)]
        peer: agents::Peer,
        /// Where to write the agent's trace (CBOR).
        #[arg(long, value_name = "FILE")]
        trace: PathBuf,
        /// lockstep, or wall (real time, with --speed and --start-at-ms).
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: agents::Clock,
        /// Wall clock: logical seconds per real second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Wall clock: the run's start, milliseconds since the Unix epoch (default: now).
        #[arg(long, value_name = "MS")]
        start_at_ms: Option<u64>,
        /// Resume from the checkpoint beside --trace (after a kill; wall clock).
        #[arg(long)]
        resume: bool,
        /// simulated (from the scenario, here), or external: another process owns the plant
        /// and exchanges u_i and the measurement over zenoh (docs/agents.md; lockstep).
        #[arg(long, value_enum, default_value = "simulated")]
        plant: agents::PlantSide,
    },
    /// Run one player's plant as its own process, simulated from the scenario, for an agent
    /// started with --plant external (the template for a real plant: docs/agents.md).
    Plant {
        #[command(flatten)]
        peer: agents::Peer,
    },
    /// Run every player as its own agent process over zenoh on loopback, and write the run's
    /// folder as `run` does.
    Launch {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// How time advances: lockstep (reproducible, equals `run`) or wall (real time).
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: agents::Clock,
        /// Wall clock: logical seconds per real second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Kill agent I at logical time T (a crash) and start it again D later from its
        /// checkpoint, e.g. 3@20+5 (repeatable; wall clock).
        #[arg(long = "kill", value_name = "I@T[+D]")]
        kills: Vec<nashflow_agent::launch::Kill>,
        /// Give player I's plant to its own process (`nashflow plant`, or --plant-program),
        /// its agent started with --plant external; I may be `all` (repeatable; lockstep).
        #[arg(long = "external-plant", value_name = "I")]
        external: Vec<nashflow_agent::launch::Players>,
        /// The program run for each external plant, as `PROGRAM SCENARIO --player I --run ID
        /// --secret FILE --connect EP` (default: this nashflow's `plant`).
        #[arg(long, value_name = "PROGRAM")]
        plant_program: Option<PathBuf>,
        /// Output folder (default: out/<scenario name>-agents/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a key of the scenario, e.g. --set controller.period=0.01 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Do not draw the figures.
        #[arg(long)]
        no_plots: bool,
        /// Write into a non-empty folder nashflow did not write.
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
        /// Write into a non-empty folder nashflow did not write, replacing only the files of
        /// the same names (a folder nashflow wrote is replaced without it).
        #[arg(long)]
        force: bool,
        /// Override a key in every scenario (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Draw no progress bar (it is drawn on a terminal only, for runs over a second).
        #[arg(long, short)]
        quiet: bool,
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
        /// Draw no progress bar (it is drawn on a terminal only, for runs over a second).
        #[arg(long, short)]
        quiet: bool,
        /// With [network] or [controller]: also search the largest stable message period,
        /// delay and controller period of the linearised sampled loop.
        #[arg(long)]
        limits: bool,
    },
    /// Suggest gains: maximise the predicted local rate, or satisfy the paper's certificate
    /// with the least gain, within bounds; writes the tuned scenario.
    Tune {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// rate (default) | certificate.
        #[arg(long, value_enum, default_value_t = tune::GoalArg::Rate)]
        goal: tune::GoalArg,
        /// Bounds of one gain, e.g. --bound eps=1:100 (default: a decade either side of the
        /// scenario's value). Gains: eps, alpha1, alpha2, alpha3, mu.
        #[arg(long = "bound", value_name = "GAIN=LO:HI")]
        bounds: Vec<String>,
        /// Candidates to evaluate.
        #[arg(long, default_value_t = 400)]
        budget: usize,
        /// Where to write the tuned scenario (default: out/<name>-tuned.toml, replaced by
        /// each tune).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a key of the scenario (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Do not simulate the original and the tuned scenario to compare measured rates.
        #[arg(long)]
        no_run: bool,
        /// Replace an existing file given with --out (never the input scenario).
        #[arg(long)]
        force: bool,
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
        shard: Option<sweep::Shard>,
        /// Override a key in every point (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Repeat every point over K seeds (repetition r adds r to every `seed` of the
        /// scenario); writes seeds.csv (median and 5–95 % of settling time and final distance
        /// per point), bands.csv and band.png.
        #[arg(long, value_name = "K")]
        seeds: Option<usize>,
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
    /// Print the shell completion script, e.g. `nashflow completions bash >
    /// ~/.local/share/bash-completion/completions/nashflow`.
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff), e.g. `nashflow man > ~/.local/share/man/man1/nashflow.1`.
    Man,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            let exit = if e.use_stderr() {
                Exit::BadInput
            } else {
                Exit::Success
            };
            return exit.into();
        }
    };
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure { exit, error }) => {
            // a closed or full stderr cannot be reported anywhere: the exit code still is
            let _ = writeln!(std::io::stderr(), "{}", render::render_error(&error));
            exit.into()
        }
    }
}

fn dispatch(command: Command) -> Result<(), Failure> {
    match command {
        Command::Run {
            scenario,
            out,
            overrides,
            no_plots,
            force,
            quiet,
        } => run::run(&scenario, out, &overrides, !no_plots, force, quiet),
        Command::Agent {
            peer,
            trace,
            clock,
            speed,
            start_at_ms,
            resume,
            plant,
        } => {
            let clock = match clock {
                agents::Clock::Lockstep => nashflow_agent::agent::Clock::Lockstep,
                agents::Clock::Wall => nashflow_agent::agent::Clock::Wall {
                    start_ms: start_at_ms.unwrap_or_else(|| {
                        std::time::SystemTime::now()
                            .duration_since(std::time::UNIX_EPOCH)
                            .map_or(0, |d| d.as_millis() as u64)
                    }),
                    speed,
                },
            };
            let (scenario, overrides, link) = peer.split();
            let args = nashflow_agent::agent::AgentArgs {
                clock,
                player: link.player,
                run: link.run,
                listen: link.listen,
                connect: link.connect,
                secret: link.secret,
                trace,
                resume,
                external_plant: plant == agents::PlantSide::External,
            };
            agents::agent(&scenario, &overrides, &args)
        }
        Command::Plant { peer } => {
            let (scenario, overrides, link) = peer.split();
            agents::plant(&scenario, &overrides, &link)
        }
        Command::Launch {
            scenario,
            clock,
            speed,
            kills,
            external,
            plant_program,
            out,
            overrides,
            no_plots,
            force,
        } => {
            let timing = agents::Timing {
                clock,
                speed,
                kills,
                external,
                plant_program,
            };
            agents::launch(&scenario, out, &overrides, &timing, !no_plots, force)
        }
        Command::Compare {
            scenarios,
            out,
            overrides,
            force,
            quiet,
        } => compare::compare(&scenarios, out, &overrides, force, quiet),
        Command::Equilibrium {
            scenario,
            overrides,
            json,
        } => equilibrium::equilibrium(&scenario, &overrides, json),
        Command::Check {
            scenario,
            overrides,
            json,
            run,
            region,
            quiet,
            limits,
        } => check::check_cmd(
            &scenario,
            &overrides,
            check::Flags {
                json,
                run,
                region,
                quiet,
                limits,
            },
        ),
        Command::Tune {
            scenario,
            goal,
            bounds,
            budget,
            out,
            overrides,
            no_run,
            force,
        } => tune::run(&tune::Args {
            path: &scenario,
            goal: goal.into(),
            bounds: &bounds,
            budget,
            out,
            overrides: &overrides,
            simulate: !no_run,
            force,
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
            seeds,
            no_plots,
        } => sweep::run(&sweep::Args {
            path: &scenario,
            grids: &grids,
            overrides: &overrides,
            jobs,
            out,
            resume,
            force,
            shard,
            plots: !no_plots,
            seeds,
        }),
        Command::SweepMerge {
            dirs,
            out,
            force,
            no_plots,
        } => sweep::merge(&dirs, &out, force, !no_plots),
        Command::Examples => examples::print(),
        Command::Completions { shell } => shell::completions(shell, Cli::command()),
        Command::Man => shell::man(Cli::command()),
    }
}
