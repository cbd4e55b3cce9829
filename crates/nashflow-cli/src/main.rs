//! The `nashflow` command-line tool: one module per verb under `commands/` (the library
//! `nashflow_cli`). `launch`, `agent` and `plant` are run by the `nashflow-agent` binary
//! beside this one (see [`forward`]).
//!
//! Exit codes ([`nashflow_cli::exit::Exit`]): 0 success, 1 a run that failed midway (partial
//! results kept), 2 bad input (checked before computing), 130 interrupted.

use clap::{CommandFactory, Parser, Subcommand};
use nashflow_cli::commands::{check, compare, equilibrium, examples, run, shell, sweep, tune};
use nashflow_cli::exit::Failure;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

mod forward;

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
    /// plant simulated from the scenario, its messages over zenoh (started by `launch`; run
    /// by the `nashflow-agent` binary beside this one, whose `--help` lists its options).
    #[command(disable_help_flag = true)]
    Agent {
        /// Handed on unchanged to `nashflow-agent agent`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Run one player's plant as its own process, simulated from the scenario, for an agent
    /// started with --plant external (run by `nashflow-agent`, as `agent`).
    #[command(disable_help_flag = true)]
    Plant {
        /// Handed on unchanged to `nashflow-agent plant`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Run every player as its own agent process over zenoh on loopback, and write the run's
    /// folder as `run` does (run by `nashflow-agent`, as `agent`).
    #[command(disable_help_flag = true)]
    Launch {
        /// Handed on unchanged to `nashflow-agent launch`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Deal a scenario's players to hosts for a run on separate machines and write the
    /// deployment plan (run by `nashflow-agent`, as `agent`; docs/deploy.md).
    #[command(disable_help_flag = true)]
    Plan {
        /// Handed on unchanged to `nashflow-agent plan`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Issue a run's certificates for mutual TLS from its plan (run by `nashflow-agent`, as
    /// `agent`; docs/deploy.md).
    #[command(disable_help_flag = true)]
    Certs {
        /// Handed on unchanged to `nashflow-agent certs`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Join a run on separate machines as its collector: receive every agent's trace and
    /// write the run's folder as `launch` does (run by `nashflow-agent`, as `agent`;
    /// docs/deploy.md).
    #[command(disable_help_flag = true)]
    Collect {
        /// Handed on unchanged to `nashflow-agent collect`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// Run several scenarios and overlay their distance-to-NE curves (compare.png/.svg) with a
    /// table of settling time, rate, steps and wall time; or, with --laws, one scenario under
    /// several laws, with each law's outcome and local spectral abscissa.
    Compare {
        /// Two or more scenario files (one with --laws).
        #[arg(required = true, num_args = 1..)]
        scenarios: Vec<PathBuf>,
        /// Run the one scenario under each of these laws, `KIND` or `KIND:APPLY`
        /// (e.g. state,consensus-gradient,consensus-gradient:cascade); each reads its own keys
        /// of [algorithm] and leaves the others out.
        #[arg(long, value_delimiter = ',', value_name = "LAWS")]
        laws: Option<Vec<String>>,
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
    Tune(TuneCmd),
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
    Sweep(SweepCmd),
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

/// `nashflow tune`'s arguments.
#[derive(clap::Args, Debug)]
struct TuneCmd {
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
}

impl TuneCmd {
    fn run(self) -> Result<(), Failure> {
        tune::run(&tune::Args {
            path: &self.scenario,
            goal: self.goal.into(),
            bounds: &self.bounds,
            budget: self.budget,
            out: self.out,
            overrides: &self.overrides,
            simulate: !self.no_run,
            force: self.force,
        })
    }
}

/// `nashflow sweep`'s arguments.
#[derive(clap::Args, Debug)]
struct SweepCmd {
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
}

impl SweepCmd {
    fn run(self) -> Result<(), Failure> {
        sweep::run(&sweep::Args {
            path: &self.scenario,
            grids: &self.grids,
            overrides: &self.overrides,
            jobs: self.jobs,
            out: self.out,
            resume: self.resume,
            force: self.force,
            shard: self.shard,
            plots: !self.no_plots,
            seeds: self.seeds,
        })
    }
}

fn main() -> ExitCode {
    nashflow_cli::main_with(|cli: Cli| dispatch(cli.command))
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
        Command::Agent { args } => forward::to_agent_binary("agent", &args),
        Command::Plant { args } => forward::to_agent_binary("plant", &args),
        Command::Launch { args } => forward::to_agent_binary("launch", &args),
        Command::Plan { args } => forward::to_agent_binary("plan", &args),
        Command::Certs { args } => forward::to_agent_binary("certs", &args),
        Command::Collect { args } => forward::to_agent_binary("collect", &args),
        Command::Compare {
            scenarios,
            laws,
            out,
            overrides,
            force,
            quiet,
        } => match laws {
            Some(laws) => compare::compare_laws(&scenarios, &laws, out, &overrides, force, quiet),
            None => compare::compare(&scenarios, out, &overrides, force, quiet),
        },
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
        Command::Tune(cmd) => cmd.run(),
        Command::Sweep(cmd) => cmd.run(),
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
