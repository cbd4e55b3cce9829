//! `nashflow plan` (which player runs where) and `nashflow certs` (the run's certificates for
//! mutual TLS): the first two steps of a run on separate machines (docs/deploy.md).

use crate::agents::{Clock, check_wall_time, wall_speed};
use nashflow_agent::agent;
use nashflow_agent::deploy::certs::{self, MAX_DAYS, Validity};
use nashflow_agent::deploy::hosts::read_hosts;
use nashflow_agent::deploy::plan::{DEFAULT_PORT_BASE, Deal, Plan, PlanClock, Transport};
use nashflow_cli::commands::{load, resolved_sha256};
use nashflow_cli::exit::{Failure, bad_input};
use nashflow_cli::output::write_atomic;
use std::path::{Path, PathBuf};

/// What `nashflow plan` is given.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Override a key of the scenario (repeatable); the plan pins the result.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// The hosts, one address a line (`#` comments); players are dealt to them in turn.
    #[arg(long, value_name = "HOSTS.txt")]
    hosts: PathBuf,
    /// Where the collector listens, ADDR or ADDR:PORT (default: the first host, on the
    /// port base).
    #[arg(long, value_name = "ADDR")]
    collector: Option<String>,
    /// Player I listens on port P + I, the collector on P.
    #[arg(long, value_name = "P", default_value_t = DEFAULT_PORT_BASE)]
    port_base: u16,
    /// How the run keeps time: lockstep (reproducible, equals `run`) or wall (real time).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: Clock,
    /// Wall clock: logical seconds per real second (default 1; refused under lockstep).
    #[arg(long)]
    speed: Option<f64>,
    /// What carries the links, mutual TLS either way: tls (over TCP) or quic (over UDP;
    /// survives links that fail, where zenoh 1.10.2's TLS link may not: docs/deploy.md).
    #[arg(long, default_value = "tls", value_parser = transport_name())]
    transport: Transport,
    /// The plan file to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Replace a file at --out that is not a plan (never the scenario or the hosts file).
    #[arg(long)]
    force: bool,
}

/// Refuses to write the plan over what `plan` did not write (unless `force`): a directory,
/// one of its own `inputs` (even with `force`), or a file that is not a plan.
fn check_out(out: &Path, inputs: &[&Path], force: bool) -> Result<(), Failure> {
    use std::os::unix::fs::MetadataExt;
    let refuse = |why: String| Err(bad_input(anyhow::anyhow!("--out {}: {why}", out.display())));
    let Ok(there) = std::fs::metadata(out) else {
        return Ok(()); // nothing there (or its folder is missing: the write says so)
    };
    if there.is_dir() {
        return refuse("is a directory; give the plan file's path".into());
    }
    for input in inputs {
        let same = std::fs::metadata(input)
            .is_ok_and(|m| (m.dev(), m.ino()) == (there.dev(), there.ino()));
        if same {
            return refuse(format!(
                "is {}, an input of this command: an output never replaces an input",
                input.display()
            ));
        }
    }
    if !force && Plan::read(out).is_err() {
        return refuse(
            "exists and is not a plan nashflow wrote: give --force to replace it".into(),
        );
    }
    Ok(())
}

/// `--transport`'s parser: one of [`Transport::NAMES`] (listed in `--help`), as a
/// [`Transport`].
fn transport_name() -> impl clap::builder::TypedValueParser<Value = Transport> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(Transport::NAMES)
        .try_map(|name| Transport::parse(&name).ok_or("not a transport"))
}

/// `nashflow plan`: deals the scenario's players to the hosts and writes the plan, after
/// checking that agents on the plan's clock can run the scenario.
pub fn plan(args: &PlanArgs) -> Result<(), Failure> {
    let path = &args.scenario;
    check_out(&args.out, &[path, &args.hosts], args.force)?;
    let problem = load(path, &args.overrides)?;
    let speed = wall_speed(args.clock, args.speed)?;
    check_wall_time(&problem, speed, path)?;
    let clock = match speed {
        None => agent::Clock::Lockstep,
        Some(speed) => agent::Clock::Wall { start_ms: 0, speed },
    };
    agent::send_plan_for(&problem, clock)
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
    let hosts = read_hosts(&args.hosts).map_err(bad_input)?;
    let players = problem.closed_loop().layout().players();
    let deal = Deal {
        hosts: &hosts,
        players,
        collector: args.collector.as_deref(),
        port_base: args.port_base,
    };
    let (collector, places) = Plan::places(&deal).map_err(|e| bad_input(anyhow::anyhow!(e)))?;
    let plan = Plan {
        scenario: path.display().to_string(),
        scenario_sha256: resolved_sha256(&problem),
        overrides: args.overrides.clone(),
        clock: speed.map_or(PlanClock::Lockstep, |speed| PlanClock::Wall { speed }),
        transport: args.transport,
        collector,
        players: places,
    };
    write_atomic(&args.out, plan.to_toml().as_bytes()).map_err(Failure::run)?;
    let used = hosts.len().min(players);
    say(format_args!(
        "{}: {players} players on {used} host{}, the collector at {}; the agents listen on {} ports {} to {} (open them between the hosts), the collector on {}",
        args.out.display(),
        if used == 1 { "" } else { "s" },
        plan.collector,
        plan.transport.socket(),
        args.port_base + 1,
        usize::from(args.port_base) + players,
        plan.collector.port,
    ))
}

/// `nashflow certs`: issues the run's certificate authority, each player's and the
/// collector's key pair and certificate, and the run's secret, into `out`.
pub fn certs(plan_path: &Path, out: &Path, days: i64) -> Result<(), Failure> {
    if !(1..=MAX_DAYS).contains(&days) {
        return Err(bad_input(anyhow::anyhow!(
            "--days {days}: expected 1 to {MAX_DAYS}"
        )));
    }
    let plan = Plan::read(plan_path).map_err(bad_input)?;
    certs::issue(&plan, out, Validity::days_from_now(days)).map_err(bad_input)?;
    say(format_args!(
        "{}: the run's CA (ca.pem), {} players' and the collector's certificates and keys, and the secret, valid {days} days; give each host ca.pem, secret and its own player-I.pem and player-I.key, nothing else",
        out.display(),
        plan.players.len()
    ))
}

/// A line on standard output.
fn say(line: std::fmt::Arguments<'_>) -> Result<(), Failure> {
    nashflow_cli::say::write_out(format_args!("{line}\n"))
}
