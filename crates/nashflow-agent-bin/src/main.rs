//! `nashflow-agent`: the verbs of `nashflow` that speak zenoh, `launch`, `agent` and `plant`,
//! and those that deploy agents on separate machines, `plan`, `certs` and `collect`, as a binary of
//! their own. `nashflow launch …` (and `agent`, `plant`) runs this binary, found
//! beside `nashflow`, with the same arguments, so building `nashflow` compiles no zenoh; the
//! launcher starts each player's agent (and each external plant) as `nashflow-agent agent …`
//! (`plant …`). See docs/agents.md.
//!
//! Exit codes ([`nashflow_cli::exit::Exit`]): 0 success, 1 a run that failed midway (partial
//! results kept), 2 bad input (checked before computing), 130 interrupted.

mod agents;
mod collect;
mod deploy;

use clap::{Parser, Subcommand};
use nashflow_agent::agent::Patience;
use nashflow_cli::exit::Failure;
use std::path::PathBuf;
use std::process::ExitCode;

/// nashflow's players as separate processes over zenoh (the verbs `launch`, `agent` and
/// `plant` of `nashflow`, which hands them to this binary).
#[derive(Parser, Debug)]
// named as the user calls it: `nashflow launch --help` prints `Usage: nashflow launch …`
#[command(name = "nashflow", bin_name = "nashflow", version, about)]
struct Cli {
    #[command(subcommand)]
    verb: Verb,
}

#[derive(Subcommand, Debug)]
enum Verb {
    /// Run one player as its own process: the digital controller of `[controller]`, its
    /// plant simulated from the scenario, its messages over zenoh (started by `launch`).
    Agent {
        #[command(flatten)]
        peer: agents::Peer,
        /// Where to write the agent's trace (CBOR; required, but with --plan: default
        /// trace-I.cbor here).
        #[arg(long, value_name = "FILE")]
        trace: Option<PathBuf>,
        /// lockstep (the default), or wall (real time, with --speed and --start-at-ms); not
        /// with --plan, which says it (and the collector gives the wall clock's start).
        #[arg(long, value_enum)]
        clock: Option<agents::Clock>,
        /// Wall clock: logical seconds per real second (default 1; refused under lockstep).
        #[arg(long)]
        speed: Option<f64>,
        /// Wall clock: the run's start, milliseconds since the Unix epoch (default: now).
        #[arg(long, value_name = "MS")]
        start_at_ms: Option<u64>,
        /// Resume from the checkpoint beside --trace (after a kill), which must be there.
        #[arg(long)]
        resume: bool,
        /// simulated (from the scenario, here), or external: another process owns the plant
        /// and exchanges u_i and the measurement over zenoh (docs/agents.md; lockstep).
        #[arg(long, value_enum, default_value = "simulated")]
        plant: agents::PlantSide,
        /// A run on separate machines: the deployment plan (`nashflow plan`), which gives
        /// --run, --listen and --connect (docs/deploy.md).
        #[arg(long, value_name = "FILE", requires = "certs")]
        plan: Option<PathBuf>,
        /// The run's certificates (`nashflow certs`): mutual TLS with player I's, and the
        /// run's secret.
        #[arg(long, value_name = "DIR", requires = "plan")]
        certs: Option<PathBuf>,
        /// Listen beyond loopback without TLS (messages unencrypted, peers checked by the
        /// secret alone; not with --plan, whose links are mutual TLS).
        #[arg(long, conflicts_with = "plan")]
        insecure: bool,
        /// How long an agent waits for a peer to come up, for its plant's answer and for the
        /// collector, in seconds (a quarter longer for a neighbour's message).
        #[arg(long, value_name = "S", default_value = "60", value_parser = patience)]
        patience: Patience,
    },
    /// Run one player's plant as its own process, simulated from the scenario, for an agent
    /// started with --plant external (the template for a real plant: docs/agents.md).
    Plant {
        #[command(flatten)]
        peer: agents::Peer,
        /// Listen beyond loopback without TLS (messages unencrypted, peers checked by the
        /// secret alone).
        #[arg(long)]
        insecure: bool,
    },
    /// Run every player as its own agent process over zenoh on loopback, and write the run's
    /// folder as `run` does.
    Launch {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// How time advances: lockstep (reproducible, equals `run`) or wall (real time).
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: agents::Clock,
        /// Wall clock: logical seconds per real second (default 1; refused under lockstep).
        #[arg(long)]
        speed: Option<f64>,
        /// Kill agent I at logical time T (a crash) and start it again D later from its
        /// checkpoint, e.g. 3@20+5 (repeatable). Under lockstep D is in real seconds, needed,
        /// and the run is the one without the kill.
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
        /// How long each agent waits for a peer to come up, for its plant's answer and for the
        /// collector, in seconds (a quarter longer for a neighbour's message).
        #[arg(long, value_name = "S", default_value = "60", value_parser = patience)]
        patience: Patience,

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
    /// Deal a scenario's players to hosts for a run on separate machines, and write the
    /// deployment plan (docs/deploy.md).
    Plan(deploy::PlanArgs),
    /// Issue a run's certificates for mutual TLS from its plan: a CA made for the run (its
    /// key never written), each player's and the collector's key pair and certificate, and
    /// the run's secret (docs/deploy.md).
    Certs {
        /// The deployment plan (`nashflow plan`).
        plan: PathBuf,
        /// The folder to write (new, or empty), readable by its owner only.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// How long the certificates are valid, in days.
        #[arg(long, default_value_t = nashflow_agent::deploy::certs::DEFAULT_DAYS)]
        days: i64,
    },
    /// Join a run on separate machines as its collector: give the wall clock's start,
    /// receive every agent's trace, and write the run's folder as `launch` does
    /// (docs/deploy.md).
    Collect(collect::Collect),
}

fn main() -> ExitCode {
    nashflow_cli::main_with(|cli: Cli| dispatch(cli.verb))
}

/// `--patience S`: whole seconds, 1 to a day.
fn patience(s: &str) -> Result<Patience, String> {
    let secs = s.parse::<u64>().map_err(|e| format!("{s}: {e}"))?;
    Patience::from_secs(secs)
}

fn dispatch(verb: Verb) -> Result<(), Failure> {
    match verb {
        Verb::Agent {
            peer,
            trace,
            clock,
            speed,
            start_at_ms,
            resume,
            plant,
            plan,
            certs,
            insecure,
            patience,
        } => {
            let clock = agents::agent_clock((clock, speed, start_at_ms), plan.is_some())?;
            let how = agents::AgentRun {
                clock,
                trace,
                resume,
                external_plant: plant == agents::PlantSide::External,
                deploy: plan.zip(certs),
                insecure,
                patience,
            };
            agents::agent(&peer, &how)
        }
        Verb::Plant { peer, insecure } => agents::plant(&peer, insecure),
        Verb::Launch {
            scenario,
            clock,
            speed,
            kills,
            external,
            plant_program,
            patience,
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
                patience,
            };
            agents::launch(&scenario, out, &overrides, &timing, !no_plots, force)
        }
        Verb::Plan(args) => deploy::plan(&args),
        Verb::Certs { plan, out, days } => deploy::certs(&plan, &out, days),
        Verb::Collect(args) => collect::collect(&args),
    }
}
