//! `nashflow agent` (one player as its own process over zenoh) and `nashflow launch` (all
//! of a scenario's players as agents on loopback, written as a run's folder).

use nashflow::scenario::Problem;
use nashflow_agent::agent::{self, AgentArgs, AgentError};
use nashflow_agent::deploy::certs::player_name;
use nashflow_agent::deploy::identity::Identity;
use nashflow_agent::deploy::plan::{Plan, PlanClock};
use nashflow_agent::launch::{self, LaunchError};
use nashflow_agent::plant::{self, PlantArgs};
use nashflow_cli::commands::{Executed, interrupt_flag, load, resolved_sha256};
use nashflow_cli::exit::{Exit, Failure, bad_input};
use nashflow_cli::folder;
use std::path::{Path, PathBuf};

/// How `launch` keeps time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    /// Logical time in rounds of the message period: reproducible, equal to `run`.
    Lockstep,
    /// Real time scaled by --speed: each agent uses the newest message it holds.
    Wall,
}

/// What each process of a run (an agent, a plant) is started with.
#[derive(Clone, Debug, clap::Args)]
pub struct Peer {
    /// The scenario file (TOML).
    pub(crate) scenario: PathBuf,
    /// Override a key of the scenario (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) overrides: Vec<String>,
    /// The player (1-based).
    #[arg(long)]
    pub(crate) player: usize,
    /// The run's id (its zenoh keys are nashflow/<run>/…): letters, digits, `-` and `_`, at
    /// most 128 bytes (required, but with `agent --plan`, which gives it).
    #[arg(long, value_parser = run_id)]
    pub(crate) run: Option<String>,
    /// A zenoh endpoint to listen on (default tcp/127.0.0.1:0; not with --plan). A
    /// non-loopback one needs --insecure (no TLS but with --plan).
    #[arg(long, value_name = "EP")]
    pub(crate) listen: Vec<String>,
    /// A zenoh endpoint to connect to (repeatable; not with --plan).
    #[arg(long, value_name = "EP")]
    pub(crate) connect: Vec<String>,
    /// The run's secret file, one line `nashflow:<secret>` (required, but with `agent
    /// --plan`, which reads it from --certs).
    #[arg(long, value_name = "FILE")]
    pub(crate) secret: Option<PathBuf>,
}

impl Peer {
    /// The process's place in the run as the command line gives it: `--run` and `--secret`
    /// required, listening on tcp/127.0.0.1:0 unless told otherwise, and on no address
    /// beyond loopback without TLS unless `insecure` (then with a warning).
    ///
    /// # Errors
    /// A missing `--run` or `--secret`, a `tls/` endpoint (TLS needs `--plan`), or a
    /// non-loopback `--listen` without `insecure`.
    pub fn link(&self, insecure: bool) -> Result<PlantArgs, Failure> {
        let missing = |flag: &str| {
            bad_input(anyhow::anyhow!(
                "{flag} is required (a run on separate machines gives it with --plan and --certs)"
            ))
        };
        let run = self.run.clone().ok_or_else(|| missing("--run"))?;
        let secret = self.secret.clone().ok_or_else(|| missing("--secret"))?;
        let listen = self.listen.iter().map(|e| (e, true));
        for (endpoint, listens) in listen.chain(self.connect.iter().map(|e| (e, false))) {
            check_plain(endpoint, listens, insecure)?;
        }
        let listen = match self.listen.is_empty() {
            true => vec!["tcp/127.0.0.1:0".to_owned()],
            false => self.listen.clone(),
        };
        Ok(PlantArgs {
            player: self.player,
            run,
            listen,
            connect: self.connect.clone(),
            secret,
        })
    }
}

/// Refuses a `tls/` or `quic/` endpoint without a plan, one that is not `tcp/HOST:PORT`
/// (port 0, any free one, only to listen on), and a plain one beyond loopback unless
/// `insecure` (then warns: its messages cross the network in the clear).
fn check_plain(endpoint: &str, listens: bool, insecure: bool) -> Result<(), Failure> {
    let refuse = |why: &str| Err(bad_input(anyhow::anyhow!("{endpoint}: {why}")));
    if ["tls/", "quic/"].iter().any(|p| endpoint.starts_with(p)) {
        return refuse("TLS needs the run's certificates: give --plan and --certs");
    }
    let Some(address) = endpoint.strip_prefix("tcp/") else {
        return refuse("expected tcp/HOST:PORT");
    };
    // any free port (0) is for a listener; Place reads 1 to 65535
    let any_port = address.strip_suffix(":0").filter(|_| listens);
    let read = any_port.map_or(address.to_owned(), |host| format!("{host}:1"));
    let place = match nashflow_agent::deploy::plan::Place::parse(&read, 0) {
        Ok(place) if place.port > 0 => place,
        Ok(_) => return refuse("expected tcp/HOST:PORT: no port"),
        Err(why) => return refuse(&why),
    };
    match (place.host.is_loopback(), insecure) {
        (true, _) => Ok(()),
        (false, false) => refuse(
            "beyond loopback without TLS: run on separate machines with --plan and --certs (docs/deploy.md), or say --insecure",
        ),
        (false, true) => {
            eprintln!(
                "warning: {endpoint}: --insecure: messages cross the network unencrypted and peers are checked by the run's secret alone"
            );
            Ok(())
        }
    }
}

/// Where an agent's plant is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantSide {
    /// Simulated by the agent from the scenario.
    Simulated,
    /// Another process's, over zenoh.
    External,
}

/// How a launch keeps time and what it does to its agents: `--clock`, `--speed`, `--kill`,
/// `--external-plant` and `--plant-program`.
pub struct Timing {
    /// `--clock`.
    pub clock: Clock,
    /// `--speed`, if given.
    pub speed: Option<f64>,
    /// `--kill`.
    pub kills: Vec<launch::Kill>,
    /// `--external-plant`.
    pub external: Vec<launch::Players>,
    /// `--plant-program`.
    pub plant_program: Option<PathBuf>,
    /// `--patience`.
    pub patience: agent::Patience,
}

/// The wall clock's speed (`None`: lockstep): `--speed` only with `--clock wall`, positive and
/// at most [`agent::MAX_SPEED`].
pub fn wall_speed(clock: Clock, speed: Option<f64>) -> Result<Option<f64>, Failure> {
    match (clock, speed) {
        (Clock::Lockstep, None) => Ok(None),
        (Clock::Lockstep, Some(s)) => Err(bad_input(anyhow::anyhow!(
            "--speed {s}: only with --clock wall (a lockstep run goes as fast as its agents can)"
        ))),
        (Clock::Wall, s) => {
            let s = s.unwrap_or(1.0);
            if s.is_finite() && s > 0.0 && s <= agent::MAX_SPEED {
                Ok(Some(s))
            } else {
                Err(bad_input(anyhow::anyhow!(
                    "--speed {s}: must be positive and at most {}",
                    agent::MAX_SPEED
                )))
            }
        }
    }
}

/// Refuses (exit 2) a wall clock of `speed` agents cannot keep for `problem`
/// ([`agent::check_clock`]: the run's length in real time).
pub fn check_wall_time(problem: &Problem, speed: Option<f64>, path: &Path) -> Result<(), Failure> {
    let Some(speed) = speed else {
        return Ok(());
    };
    let clock = agent::Clock::Wall { start_ms: 0, speed };
    agent::check_clock(problem, clock)
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))
}

/// `nashflow agent`'s clock from `--clock`, `--speed` and `--start-at-ms` (default: lockstep;
/// a wall clock starts now unless told): none with `--plan`, which says it.
///
/// # Errors
/// Exit 2: a clock flag beside `--plan`, or a speed [`wall_speed`] refuses.
pub fn agent_clock(
    (clock, speed, start_at_ms): (Option<Clock>, Option<f64>, Option<u64>),
    planned: bool,
) -> Result<Option<agent::Clock>, Failure> {
    if planned {
        let given = [
            ("--clock", clock.is_some()),
            ("--speed", speed.is_some()),
            ("--start-at-ms", start_at_ms.is_some()),
        ];
        return match given.iter().find(|(_, on)| *on) {
            Some((flag, _)) => Err(bad_input(anyhow::anyhow!(
                "{flag}: not with --plan, which says how the run keeps time (the collector gives the wall clock's start)"
            ))),
            None => Ok(None),
        };
    }
    if start_at_ms == Some(0) {
        return Err(bad_input(anyhow::anyhow!(
            "--start-at-ms 0: the epoch itself; give the run's start, milliseconds since the Unix epoch"
        )));
    }
    Ok(Some(
        match wall_speed(clock.unwrap_or(Clock::Lockstep), speed)? {
            None => agent::Clock::Lockstep,
            Some(speed) => agent::Clock::Wall {
                start_ms: start_at_ms.unwrap_or_else(agent::now_ms),
                speed,
            },
        },
    ))
}

/// How `nashflow agent` runs, beyond its [`Peer`] flags.
pub struct AgentRun {
    /// `--clock`, `--speed`, `--start-at-ms` (none with `--plan`, which says it).
    pub clock: Option<agent::Clock>,
    /// `--trace` (default with `--plan`: `trace-I.cbor` here).
    pub trace: Option<PathBuf>,
    /// `--resume`.
    pub resume: bool,
    /// `--plant external`.
    pub external_plant: bool,
    /// `--plan` and `--certs`: a run on separate machines.
    pub deploy: Option<(PathBuf, PathBuf)>,
    /// `--insecure`.
    pub insecure: bool,
    /// `--patience`.
    pub patience: agent::Patience,
}

/// `nashflow agent`.
pub fn agent(peer: &Peer, how: &AgentRun) -> Result<(), Failure> {
    let path = &peer.scenario;
    let problem = load(path, &peer.overrides)?;
    let (link, tls, clock) = match (&how.deploy, how.clock) {
        (Some((plan, certs)), _) => {
            let (link, tls, clock) = planned(&problem, peer, plan, certs)?;
            (link, Some(tls), clock)
        }
        (None, clock) => (
            peer.link(how.insecure)?,
            None,
            clock.unwrap_or(agent::Clock::Lockstep),
        ),
    };
    let trace = match (&how.trace, &how.deploy) {
        (Some(trace), _) => trace.clone(),
        (None, Some(_)) => PathBuf::from(format!("trace-{}.cbor", peer.player)),
        (None, None) => {
            return Err(bad_input(anyhow::anyhow!(
                "--trace is required (but with --plan)"
            )));
        }
    };
    readable("--secret", &link.secret)?;
    if how.deploy.is_some() && how.external_plant {
        return Err(bad_input(anyhow::anyhow!(
            "--plant external: not with --plan (a plan has no places for plants yet)"
        )));
    }
    if how.resume {
        let checkpoint = trace.with_extension("ckpt");
        if let Err(e) = nashflow_agent::trace::CheckpointFile::read(&checkpoint) {
            return Err(bad_input(anyhow::anyhow!(
                "--resume: {}: {e}: nothing to resume from",
                checkpoint.display()
            )));
        }
    }
    let args = AgentArgs {
        clock,
        player: link.player,
        run: link.run,
        listen: link.listen,
        connect: link.connect,
        secret: link.secret,
        trace,
        resume: how.resume,
        external_plant: how.external_plant,
        collector: tls.is_some(),
        tls,
        patience: how.patience,
    };
    agent::check_clock(&problem, args.clock)
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
    match agent::run(&problem, &args, interrupt_flag()) {
        Ok(trace) => match trace.stopped {
            None => Ok(()),
            Some(why) => Err(Failure {
                exit: match trace.interrupted {
                    true => Exit::Interrupted,
                    false => Exit::RunFailed,
                },
                error: anyhow::anyhow!("player {}: the run stopped early: {why}", args.player),
            }),
        },
        Err(e @ AgentError::Interrupted) => Err(Failure {
            exit: Exit::Interrupted,
            error: e.into(),
        }),
        Err(e @ (AgentError::Scenario { .. } | AgentError::Player(..))) => {
            Err(bad_input(anyhow::anyhow!("{}: {e}", path.display())))
        }
        Err(e) => Err(Failure::run(e)),
    }
}

/// Refuses (exit 2) a file given by `flag` that cannot be opened for reading, before anything
/// starts.
fn readable(flag: &str, file: &Path) -> Result<(), Failure> {
    std::fs::File::open(file)
        .map(drop)
        .map_err(|e| bad_input(anyhow::anyhow!("{flag} {}: {e}", file.display())))
}

/// Refuses (exit 2) a `--plant-program` that is not an executable file, before any agent
/// starts.
fn executable(program: &Path) -> Result<(), Failure> {
    use std::os::unix::fs::PermissionsExt;
    let refuse = |why: String| {
        bad_input(anyhow::anyhow!(
            "--plant-program {}: {why}",
            program.display()
        ))
    };
    // a bare name is looked up on PATH, as the process will be started
    let found = match program.components().count() {
        1 if !program.exists() => std::env::var_os("PATH")
            .iter()
            .flat_map(std::env::split_paths)
            .map(|dir| dir.join(program))
            .find(|p| p.is_file()),
        _ => None,
    };
    let meta = std::fs::metadata(found.as_deref().unwrap_or(program))
        .map_err(|e| refuse(e.to_string()))?;
    if !meta.is_file() {
        return Err(refuse("not a file".into()));
    }
    if meta.permissions().mode() & 0o111 == 0 {
        return Err(refuse("not executable".into()));
    }
    Ok(())
}

/// `nashflow plant`.
pub fn plant(peer: &Peer, insecure: bool) -> Result<(), Failure> {
    let (path, args) = (&peer.scenario, &peer.link(insecure)?);
    let problem = load(path, &peer.overrides)?;
    readable("--secret", &args.secret)?;
    match plant::serve(&problem, args, interrupt_flag()) {
        Ok(_) => Ok(()),
        Err(e @ AgentError::Interrupted) => Err(Failure {
            exit: Exit::Interrupted,
            error: e.into(),
        }),
        Err(e @ AgentError::Player(..)) => {
            Err(bad_input(anyhow::anyhow!("{}: {e}", path.display())))
        }
        Err(e) => Err(Failure::run(e)),
    }
}

/// `nashflow launch`.
pub fn launch(
    path: &Path,
    out: Option<PathBuf>,
    overrides: &[String],
    timing: &Timing,
    plots: bool,
    force: bool,
) -> Result<(), Failure> {
    let Timing {
        clock,
        speed,
        ref kills,
        ref external,
        ref plant_program,
        patience,
    } = *timing;
    let scenario = load(path, overrides)?;
    let wall_speed = wall_speed(clock, speed)?;
    check_wall_time(&scenario, wall_speed, path)?;
    let external = launchable(
        &scenario,
        path,
        wall_speed,
        external,
        plant_program.as_deref(),
    )?;
    let out = out.unwrap_or_else(|| {
        Path::new("out").join(format!("{}-agents", scenario.spec().scenario.name))
    });
    let staged = folder::stage(&out, force)?;
    let eq = nashflow::report::equilibrium(&scenario).map_err(bad_input)?;
    let exe = std::env::current_exe()
        .map_err(|e| Failure::run(anyhow::anyhow!("finding the nashflow binary: {e}")))?;
    let options = launch::Options {
        wall_speed,
        kills,
        external: &external,
        plant_program: plant_program.as_deref(),
        patience,
    };
    let launched = launch::launch(&scenario, &eq.x, &exe, &options, interrupt_flag()).map_err(
        |e| match e {
            LaunchError::Scenario(_)
            | LaunchError::TooMany(_)
            | LaunchError::Recording { .. }
            | LaunchError::Kill(_) => bad_input(e),
            LaunchError::Interrupted => Failure {
                exit: Exit::Interrupted,
                error: e.into(),
            },
            e => Failure::run(e),
        },
    )?;
    for taken in &launched.taken {
        eprintln!("warning: {taken}: the launch started again on fresh ports");
    }
    let executed = Executed {
        scenario,
        eq,
        result: launched.result,
    };
    finish_run(
        (&out, staged),
        executed,
        &launched.traces,
        wall_speed,
        plots,
    )
}

/// Writes a run of agents (a launch's, a collector's) as `run` writes its folder, with every
/// agent's counters as `summary.json`'s `agents`, after warning of what did not go as the
/// scenario says ([`warnings`]).
pub fn finish_run(
    (out, staged): (&Path, folder::Staged),
    executed: Executed,
    traces: &[nashflow_agent::trace::Trace],
    wall_speed: Option<f64>,
    plots: bool,
) -> Result<(), Failure> {
    let period = (executed.scenario.sim().sampling.controller).map_or(0.0, |c| c.period);
    for warning in warnings(traces, &executed.result, (wall_speed, period)) {
        eprintln!("warning: {warning}");
    }
    let agents = traces.iter().map(agent_json).collect();
    nashflow_cli::commands::run::finish(out, staged, executed, plots, Some(agents))
}

/// The players whose plants run apart, after refusing what a launch could not run: a
/// --plant-program without external plants or that is not executable, and a scenario
/// whose send plan (or external plant) the agents cannot follow under this clock.
fn launchable(
    scenario: &Problem,
    path: &Path,
    wall_speed: Option<f64>,
    external: &[launch::Players],
    plant_program: Option<&Path>,
) -> Result<Vec<usize>, Failure> {
    if let (Some(program), true) = (plant_program, external.is_empty()) {
        return Err(bad_input(anyhow::anyhow!(
            "--plant-program {}: needs --external-plant (it is the program of the external plants)",
            program.display()
        )));
    }
    if let Some(program) = plant_program {
        executable(program)?;
    }
    let probe = match wall_speed {
        None => agent::Clock::Lockstep,
        Some(speed) => agent::Clock::Wall { start_ms: 0, speed },
    };
    let external = launch::Players::resolve(external, scenario.closed_loop().layout().players())
        .map_err(|e| bad_input(anyhow::anyhow!("{e}")))?;
    agent::send_plan_for(scenario, probe)
        .and_then(|_| match external.is_empty() {
            true => Ok(()),
            false => agent::external_plant_for(scenario, probe),
        })
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
    Ok(external)
}

/// What a finished run of agents did not do as the scenario says: agents that fell behind
/// the wall clock (more than 1 % of their samples started a period late), clocks more than a
/// tenth of the controller `period` apart, and messages that never arrived.
fn warnings(
    traces: &[nashflow_agent::trace::Trace],
    result: &nashflow::sim::SimResult,
    (wall_speed, period): (Option<f64>, f64),
) -> Vec<String> {
    let mut out: Vec<String> = traces
        .iter()
        .filter(|t| t.overruns > 0 && t.overruns * 100 >= t.samples)
        .map(|t| {
            format!(
                "agent {} started {} of its {} samples more than a controller period late: it could not keep the wall clock{}, so its loop ran slower than the scenario's; lower --speed",
                t.player,
                t.overruns,
                t.samples,
                wall_speed.map_or(String::new(), |s| format!(" at --speed {s}"))
            )
        })
        .collect();
    for t in traces {
        let whose = format!("player {}", t.player);
        out.extend(nashflow_agent::offset::beyond(
            &t.offsets,
            period / 10.0,
            &whose,
        ));
    }
    // the agents whose own run stopped early (diverged, …), named with when they stopped
    let own: Vec<_> = traces.iter().filter(|t| t.reason.is_some()).collect();
    for t in own.iter().take(3) {
        out.push(format!(
            "agent {} stopped its own run after {:.3} s of real time: {}",
            t.player,
            t.wall_seconds,
            t.stopped.as_deref().unwrap_or("")
        ));
    }
    if own.len() > 3 {
        out.push(format!(
            "{} more agents stopped their own runs",
            own.len() - 3
        ));
    }
    if let Some(net) = &result.network
        && net.undelivered > 0
    {
        out.push(format!(
            "{} of {} messages never arrived (the transport dropped them, or they came after their receiver had stopped); they are counted as `undelivered`, not in flight",
            net.undelivered, net.messages_sent
        ));
    }
    out
}

/// One agent's counters in `summary.json`'s `agents`.
fn agent_json(t: &nashflow_agent::trace::Trace) -> serde_json::Value {
    let dropped: serde_json::Map<String, serde_json::Value> = t
        .dropped
        .iter()
        .map(|(k, n)| (k.clone(), (*n).into()))
        .collect();
    serde_json::json!({
        "player": t.player,
        "samples": t.samples,
        "rounds": t.rounds,
        "sent": t.sent,
        "received": t.received,
        "stale": t.stale,
        "arrived": t.arrived,
        "lost": t.lost,
        "overruns": t.overruns,
        "dropped": dropped,
        "mean_age": if t.age_count > 0 { t.age_sum / t.age_count as f64 } else { 0.0 },
        "max_age": t.max_age,
        "wall_seconds": t.wall_seconds,
        "rounds_per_second": if t.wall_seconds > 0.0 { t.rounds as f64 / t.wall_seconds } else { 0.0 },
        "rss_kb": t.rss_kb,
        "stopped": t.stopped,
        "silences": t.silences.iter().map(|s| serde_json::json!({"player": s.player, "from": s.from, "to": s.to})).collect::<Vec<_>>(),
        "restarts": t.restarts,
        "offsets": t.offsets.iter().map(|o| serde_json::json!({"peer": o.peer, "offset": o.offset, "rtt": o.rtt})).collect::<Vec<_>>(),
    })
}

/// A run id as `--run` takes it: what a zenoh key segment and the wire format hold.
fn run_id(id: &str) -> Result<String, String> {
    let limit = nashflow_agent::wire::MAX_RUN_ID;
    if id.is_empty() || id.len() > limit {
        return Err(format!("{} bytes: a run id has 1 to {limit}", id.len()));
    }
    match id
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_'))
    {
        Some(c) => Err(format!("{c:?} is not a letter, digit, '-' or '_'")),
        None => Ok(id.to_owned()),
    }
}

/// An agent's place in a run on separate machines, from its plan and certificates: the
/// plan checked against the scenario (its hash, its players), player I's endpoints (where
/// the plan has it listen; its lower-numbered neighbours' places and the collector's), the
/// run id, its identity (certificate valid now, key and secret readable), and the plan's
/// clock (a wall clock's start is the collector's to give).
///
/// # Errors
/// Exit 2: `--run`, `--listen`, `--connect` or `--secret` given beside the plan, a plan for
/// another scenario or other players, a player the plan lacks, certificates that cannot be
/// read or are not valid now.
pub fn planned(
    problem: &nashflow::scenario::Problem,
    peer: &Peer,
    plan_path: &Path,
    certs_dir: &Path,
) -> Result<(PlantArgs, nashflow_agent::net::Tls, agent::Clock), Failure> {
    let given = [
        ("--run", peer.run.is_some()),
        ("--listen", !peer.listen.is_empty()),
        ("--connect", !peer.connect.is_empty()),
        ("--secret", peer.secret.is_some()),
    ];
    if let Some((flag, _)) = given.iter().find(|(_, on)| *on) {
        return Err(bad_input(anyhow::anyhow!(
            "{flag}: not with --plan, which says it (docs/deploy.md)"
        )));
    }
    let plan = Plan::read(plan_path).map_err(bad_input)?;
    plan.check_scenario(plan_path, &resolved_sha256(problem))
        .map_err(bad_input)?;
    let players = problem.closed_loop().layout().players();
    plan.check_players(plan_path, players).map_err(bad_input)?;
    let player = peer.player;
    if plan.place(player).is_none() {
        return Err(bad_input(anyhow::anyhow!(
            "--player {player}: the plan {} places players 1 to {players}",
            plan_path.display()
        )));
    }
    let identity = Identity::load(certs_dir, &player_name(player), &plan).map_err(bad_input)?;
    let connections = nashflow_agent::net::connections(problem.closed_loop().graph());
    let (listen, connect) = plan.endpoints(player, &connections);
    let link = PlantArgs {
        player,
        run: plan.run_id(),
        listen,
        connect,
        secret: identity.secret,
    };
    let clock = match plan.clock {
        PlanClock::Lockstep => agent::Clock::Lockstep,
        PlanClock::Wall { speed } => agent::Clock::Wall { start_ms: 0, speed },
    };
    Ok((link, identity.tls, clock))
}
