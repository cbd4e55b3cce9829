//! `nashflow collect`: the last step of a run on separate machines (docs/deploy.md). It
//! joins the mesh as the plan's collector, gives the wall clock's start, receives every
//! agent's trace and writes the run's folder as `launch` does, naming each agent it did not
//! hear from.

use crate::agents::finish_run;
use nashflow::scenario::Problem;
use nashflow::sim::StopReason;
use nashflow_agent::agent::Clock;
use nashflow_agent::collect::{self, CollectArgs, Collected};
use nashflow_agent::deploy::certs::COLLECTOR_NAME;
use nashflow_agent::deploy::identity::Identity;
use nashflow_agent::deploy::plan::{Plan, PlanClock};
use nashflow_agent::launch;
use nashflow_agent::trace::Trace;
use nashflow_cli::commands::{Executed, interrupt_flag, load, resolved_sha256};
use nashflow_cli::exit::{Exit, Failure, bad_input};
use nashflow_cli::folder;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The longest `--patience`, in seconds: a day, as an agent's.
const MAX_PATIENCE: u64 = nashflow_agent::agent::MAX_PATIENCE_SECS;

/// What `nashflow collect` is given.
#[derive(Debug, clap::Args)]
pub struct Collect {
    /// The scenario file (TOML), the plan's.
    scenario: PathBuf,
    /// Override a key of the scenario (repeatable), as the plan was made with.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// The deployment plan (`nashflow plan`).
    #[arg(long, value_name = "FILE")]
    plan: PathBuf,
    /// The run's certificates (`nashflow certs`): the collector's, ca.pem and secret.
    #[arg(long, value_name = "DIR")]
    certs: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Seconds a player may be absent (its agent not up, or gone) before the collector
    /// stops waiting for its trace.
    #[arg(long, value_name = "S", default_value_t = 60)]
    patience: u64,
    /// Do not draw the figures.
    #[arg(long)]
    no_plots: bool,
    /// Write into a non-empty folder nashflow did not write.
    #[arg(long)]
    force: bool,
}

/// `nashflow collect`.
pub fn collect(args: &Collect) -> Result<(), Failure> {
    let (problem, how, wall_speed) = checked(args)?;
    let staged = folder::stage(&args.out, args.force)?;
    let eq = nashflow::report::equilibrium(&problem).map_err(bad_input)?;
    let collected = collect::collect(&problem, &how, interrupt_flag()).map_err(Failure::run)?;
    let (traces, away) = traces_of(&collected);
    if traces.iter().any(|t| t.times.is_empty()) {
        return Err(nothing_reached(&collected, &traces, &args.out));
    }
    for (k, why) in &collected.missing {
        eprintln!("warning: player {k}: no trace reached the collector: {why}");
    }
    let mut result = launch::assemble(&problem, &eq.x, &traces, &away);
    if collected.interrupted {
        let t = result.times.last().copied().unwrap_or(0.0);
        result.stop = StopReason::Interrupted { t };
    }
    let executed = Executed {
        scenario: problem,
        eq,
        result,
    };
    let plots = !args.no_plots;
    finish_run((&args.out, staged), executed, &traces, wall_speed, plots)
}

/// What `collect` runs, after refusing (exit 2) what it cannot: the scenario (with a plan
/// whose hash and players are its own, and options `launch` would take), the collector's
/// place and identity, and the wall clock's speed if the plan has one.
fn checked(args: &Collect) -> Result<(Problem, CollectArgs, Option<f64>), Failure> {
    let path = &args.scenario;
    let problem = load(path, &args.overrides)?;
    if !(1..=MAX_PATIENCE).contains(&args.patience) {
        return Err(bad_input(anyhow::anyhow!(
            "--patience {}: expected 1 to {MAX_PATIENCE} seconds",
            args.patience
        )));
    }
    let plan = Plan::read(&args.plan).map_err(bad_input)?;
    plan.check_scenario(&args.plan, &resolved_sha256(&problem))
        .map_err(bad_input)?;
    let players = problem.closed_loop().layout().players();
    plan.check_players(&args.plan, players).map_err(bad_input)?;
    let identity = Identity::load(&args.certs, COLLECTOR_NAME, &plan).map_err(bad_input)?;
    let (clock, wall_speed) = match plan.clock {
        PlanClock::Lockstep => (Clock::Lockstep, None),
        PlanClock::Wall { speed } => (Clock::Wall { start_ms: 0, speed }, Some(speed)),
    };
    let options = launch::Options {
        wall_speed,
        ..launch::Options::default()
    };
    launch::check_options(&problem, &options)
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
    let how = CollectArgs {
        run: plan.run_id(),
        listen: vec![plan.locator(&plan.collector)],
        secret: identity.secret,
        tls: identity.tls,
        patience: Duration::from_secs(args.patience),
        clock,
    };
    Ok((problem, how, wall_speed))
}

/// Every player's trace, by player, and which are missing: a missing one stands as an empty
/// trace that says why.
fn traces_of(collected: &Collected) -> (Vec<Trace>, Vec<bool>) {
    let players = collected.traces.len();
    let mut away = vec![false; players];
    let mut traces = Vec::with_capacity(players);
    for (k, trace) in collected.traces.iter().enumerate() {
        traces.push(trace.clone().unwrap_or_else(|| {
            away[k] = true;
            let why = collected.missing.iter().find(|(p, _)| *p == k + 1);
            Trace {
                player: k as u32 + 1,
                stopped: Some(format!(
                    "not heard from by the collector: {}",
                    why.map_or("", |(_, w)| w.as_str())
                )),
                ..Trace::default()
            }
        }));
    }
    (traces, away)
}

/// The failure of a collection in which no output time was reached by every agent: nothing
/// to write but who is missing and why.
fn nothing_reached(collected: &Collected, traces: &[Trace], out: &Path) -> Failure {
    let empty = traces
        .iter()
        .filter(|t| t.times.is_empty() && t.stopped.is_none())
        .map(|t| format!("player {}: its trace holds no output time", t.player));
    let missing: Vec<String> = (collected.missing.iter())
        .map(|(k, why)| format!("player {k}: {why}"))
        .chain(empty)
        .collect();
    Failure {
        exit: match collected.interrupted {
            true => Exit::Interrupted,
            false => Exit::RunFailed,
        },
        error: anyhow::anyhow!(
            "no output time was reached by every agent, so {} was not written (each agent's own trace stays on its host): {}",
            out.display(),
            missing.join("; ")
        ),
    }
}
