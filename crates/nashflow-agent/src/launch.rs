//! `nashflow launch`: the N agents of a scenario as child processes on loopback, and the run
//! assembled from their traces.
//!
//! The launcher writes the resolved scenario and a fresh secret (`nashflow:<64 hex digits>`,
//! mode 0600) into a private temporary folder, gives agent i a TCP endpoint on 127.0.0.1 and
//! the endpoints of its lower-numbered neighbours on the graph (so every pair that exchanges
//! messages has one session), waits for them, and rebuilds the closed-loop state on the
//! output grid from their own states ([`nashflow::sim::Scatter`]), measured by the same
//! recorder as an in-process run.

use crate::agent::{AgentError, Clock, external_plant_for, send_plan_for};
use crate::ports::Ports;
use crate::trace::{CheckpointFile, RowLog, Trace};
use nashflow::graph::Player;
use nashflow::sampled::{ControllerStats, NetworkStats};
use nashflow::scenario::Problem;
use nashflow::sim::{DigitalPlayer, Recorder, SimResult, StopReason};
use nashflow::solve::SolverStats;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The most agents one launch starts.
pub const MAX_AGENTS: usize = 256;

/// Why a launch failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The scenario does not suit agents.
    #[error(transparent)]
    Scenario(#[from] AgentError),
    /// More players than [`MAX_AGENTS`].
    #[error("game.players: {0} agents are more than a launch starts ({MAX_AGENTS})")]
    TooMany(usize),
    /// The run's folder, ports or processes.
    #[error("{0}")]
    Io(String),
    /// An agent exited with an error.
    #[error("agent {player} failed ({status}){log}")]
    Agent {
        /// Its player (1-based).
        player: usize,
        /// Its exit status.
        status: String,
        /// The end of what it wrote to stderr.
        log: String,
    },
    /// A plant process exited with an error.
    #[error("the plant of player {player} failed ({status}){log}")]
    Plant {
        /// Its player (1-based).
        player: usize,
        /// Its exit status.
        status: String,
        /// The end of what it wrote to stderr.
        log: String,
    },
    /// Ctrl-C.
    #[error("interrupted")]
    Interrupted,
    /// A `--kill` that cannot be carried out.
    #[error("{0}")]
    Kill(String),
}

/// `--kill I@T[+D]`: agent I killed at logical time T (SIGKILL: a crash), and started again
/// D later from its checkpoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kill {
    /// The player (1-based).
    pub player: usize,
    /// T.
    pub at: f64,
    /// D, if it comes back.
    pub back: Option<f64>,
}

impl std::str::FromStr for Kill {
    type Err = String;

    /// `I@T` or `I@T+D`, e.g. `3@20+5`.
    fn from_str(s: &str) -> Result<Kill, String> {
        let bad = || format!("`{s}`: expected I@T or I@T+D, e.g. 3@20+5");
        let (player, rest) = s.split_once('@').ok_or_else(bad)?;
        let (at, back) = match rest.split_once('+') {
            Some((at, back)) => (at, Some(back)),
            None => (rest, None),
        };
        let number = |v: &str| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
        };
        Ok(Kill {
            player: player
                .trim()
                .parse()
                .ok()
                .filter(|&p| p > 0)
                .ok_or_else(bad)?,
            at: number(at).ok_or_else(bad)?,
            back: match back {
                Some(b) => Some(number(b).ok_or_else(bad)?),
                None => None,
            },
        })
    }
}

/// `--external-plant I`: player I, or `all`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Players {
    /// Every player.
    All,
    /// One player (1-based).
    One(usize),
}

impl std::str::FromStr for Players {
    type Err = String;

    /// `all` or a player number.
    fn from_str(s: &str) -> Result<Players, String> {
        if s.trim() == "all" {
            return Ok(Players::All);
        }
        s.trim()
            .parse()
            .ok()
            .filter(|&p| p > 0)
            .map(Players::One)
            .ok_or_else(|| format!("`{s}`: expected a player number (1-based) or `all`"))
    }
}

impl Players {
    /// The players (0-based, sorted, each once) `choices` name among `players`.
    ///
    /// # Errors
    /// A player beyond `players`.
    pub fn resolve(choices: &[Players], players: usize) -> Result<Vec<usize>, String> {
        let mut out = Vec::new();
        for c in choices {
            match *c {
                Players::All => out.extend(0..players),
                Players::One(p) if p <= players => out.push(p - 1),
                Players::One(p) => {
                    return Err(format!(
                        "--external-plant {p}: the scenario has players 1 to {players}"
                    ));
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        Ok(out)
    }
}

/// How a launch runs its agents, beyond the scenario.
#[derive(Clone, Copy, Debug, Default)]
pub struct Options<'a> {
    /// The wall clock's speed-up (none: lockstep).
    pub wall_speed: Option<f64>,
    /// Agents killed and restarted.
    pub kills: &'a [Kill],
    /// Players (0-based) whose plant is its own process.
    pub external: &'a [usize],
    /// The program each external plant runs (none: `exe plant`).
    pub plant_program: Option<&'a Path>,
}

/// A finished launch.
#[derive(Debug)]
pub struct Launched {
    /// The run, as [`nashflow::sim::simulate`] reports one.
    pub result: SimResult,
    /// Every agent's trace, by player.
    pub traces: Vec<Trace>,
}

fn io(what: &str) -> impl Fn(std::io::Error) -> LaunchError + '_ {
    move |e| LaunchError::Io(format!("{what}: {e}"))
}

/// Refuses the kills that cannot take effect, before any process starts: each needs the wall
/// clock and a player that exists, must come, and its restart too, before the agent's last
/// sample (a later one finds its run done), and the kills of one agent must not overlap (one
/// while it is down, or after a kill with no restart).
fn check_kills(kills: &[Kill], problem: &Problem, wall: bool) -> Result<(), LaunchError> {
    let players = problem.closed_loop().layout().players();
    let config = problem.sim();
    // the last sample strictly before t_end: there the agent acts for the last time and flows
    // its plant to t_end, so a kill after it finds every row written
    let last = match config.sampling.controller {
        Some(c) => ((config.t_end / c.period - 1e-9).ceil() - 1.0).max(0.0) * c.period,
        None => config.t_end,
    };
    let refuse = |k: &Kill, why: String| {
        let back = k.back.map_or(String::new(), |d| format!("+{d}"));
        Err(LaunchError::Kill(format!(
            "--kill {}@{}{back}: {why}",
            k.player, k.at
        )))
    };
    for k in kills {
        if !wall {
            return refuse(
                k,
                "needs --clock wall (a lockstep run would wait for the dead agent)".into(),
            );
        }
        if k.player > players {
            return refuse(k, format!("the scenario has players 1 to {players}"));
        }
        let until = k.at + k.back.unwrap_or(0.0);
        if until >= last {
            let what = if k.back.is_some() { "T + D" } else { "T" };
            return refuse(
                k,
                format!(
                    "{what} = {until} must lie before the agent's last sample at t = {last} (simulation.t_end = {}): a later kill or restart finds the run done",
                    config.t_end
                ),
            );
        }
    }
    let mut order: Vec<&Kill> = kills.iter().collect();
    order.sort_by(|a, b| {
        (a.player, a.at)
            .partial_cmp(&(b.player, b.at))
            .expect("finite")
    });
    for pair in order.windows(2) {
        let (first, next) = (pair[0], pair[1]);
        if first.player != next.player {
            continue;
        }
        match first.back {
            None => {
                return refuse(
                    next,
                    format!(
                        "agent {} is down for good from T = {}",
                        first.player, first.at
                    ),
                );
            }
            Some(d) if next.at <= first.at + d => {
                return refuse(
                    next,
                    format!(
                        "agent {} is down from T = {} to {} (an earlier --kill): kills of one agent must not overlap",
                        first.player,
                        first.at,
                        first.at + d
                    ),
                );
            }
            Some(_) => {}
        }
    }
    Ok(())
}

/// Runs `problem` as one agent process per player (`exe agent …`) as `options` say (on the
/// wall clock, `wall_speed` logical seconds per real second; otherwise in lockstep), and
/// assembles the run, measured against `x_star`. Stops every agent when `stop` is set.
///
/// # Errors
/// A scenario agents cannot run, a folder, port or process that cannot be had, an agent
/// or plant process that fails (named, with the end of its log), or an interruption.
pub fn launch(
    problem: &Problem,
    x_star: &[f64],
    exe: &Path,
    options: &Options<'_>,
    stop: &AtomicBool,
) -> Result<Launched, LaunchError> {
    let Options {
        wall_speed,
        kills,
        external,
        plant_program,
    } = *options;
    let probe = match wall_speed {
        None => Clock::Lockstep,
        Some(speed) => Clock::Wall { start_ms: 0, speed },
    };
    send_plan_for(problem, probe)?;
    if !external.is_empty() {
        external_plant_for(problem, probe)?;
    }
    let cl = problem.closed_loop();
    let players = cl.layout().players();
    if players > MAX_AGENTS {
        return Err(LaunchError::TooMany(players));
    }
    if let Some(&k) = external.iter().find(|&&k| k >= players) {
        return Err(LaunchError::Io(format!(
            "external plant {}: the scenario has players 1 to {players}",
            k + 1
        )));
    }
    check_kills(kills, problem, wall_speed.is_some())?;
    let dir = tempfile::Builder::new()
        .prefix("nashflow-launch-")
        .tempdir()
        .map_err(io("creating the run's folder"))?;
    let scenario = dir.path().join("scenario.toml");
    std::fs::write(&scenario, problem.to_toml()).map_err(io("writing the scenario"))?;
    let secret = dir.path().join("secret");
    write_secret(&secret)?;
    let run = format!("r{}", std::process::id());
    let ports = Ports::reserve(players).map_err(io("finding free ports on 127.0.0.1"))?;
    let endpoint = |k: usize| ports.endpoint(k);
    let mut peers = vec![Vec::new(); players];
    for e in cl.graph().edges() {
        let (a, b) = (
            e.from.index().max(e.to.index()),
            e.from.index().min(e.to.index()),
        );
        if !peers[a].contains(&b) {
            peers[a].push(b);
        }
    }
    // the wall clock starts for everyone at once, once every agent has had time to come up
    let start_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
        + 1500
        + 40 * players as u64;
    let trace_path = |k: usize| dir.path().join(format!("trace-{}.cbor", k + 1));
    let log_path = |k: usize| dir.path().join(format!("agent-{}.log", k + 1));
    let spawn = |k: usize, resume: bool| -> Result<Child, LaunchError> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log_path(k))
            .map_err(io("creating an agent's log"))?;
        let mut cmd = Command::new(exe);
        cmd.arg("agent")
            .arg(&scenario)
            .args(["--player", &(k + 1).to_string(), "--run", &run])
            .args(["--listen", &endpoint(k)])
            .arg("--secret")
            .arg(&secret)
            .arg("--trace")
            .arg(trace_path(k))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log);
        for &p in &peers[k] {
            cmd.args(["--connect", &endpoint(p)]);
        }
        if let Some(speed) = wall_speed {
            cmd.args(["--clock", "wall", "--speed", &speed.to_string()])
                .args(["--start-at-ms", &start_ms.to_string()]);
        }
        if resume {
            cmd.arg("--resume");
        }
        if external.contains(&k) {
            cmd.args(["--plant", "external"]);
        }
        ports.release(k);
        cmd.spawn()
            .map_err(|e| LaunchError::Io(format!("starting agent {}: {e}", k + 1)))
    };
    let plant_log = |k: usize| dir.path().join(format!("plant-{}.log", k + 1));
    let spawn_plant = |k: usize| -> Result<Child, LaunchError> {
        let log = std::fs::File::create(plant_log(k)).map_err(io("creating a plant's log"))?;
        let mut cmd = match plant_program {
            Some(program) => Command::new(program),
            None => {
                let mut cmd = Command::new(exe);
                cmd.arg("plant");
                cmd
            }
        };
        cmd.arg(&scenario)
            .args(["--player", &(k + 1).to_string(), "--run", &run])
            .arg("--secret")
            .arg(&secret)
            .args(["--connect", &endpoint(k)])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log);
        cmd.spawn()
            .map_err(|e| LaunchError::Io(format!("starting the plant of player {}: {e}", k + 1)))
    };
    let mut children: Vec<Child> = Vec::with_capacity(players);
    for k in 0..players {
        match spawn(k, false) {
            Ok(child) => children.push(child),
            Err(e) => {
                stop_all(&mut children);
                return Err(e);
            }
        }
    }
    // the plant processes follow the agents in `children`: child players + j is the plant
    // of player external[j]
    for &k in external {
        match spawn_plant(k) {
            Ok(child) => children.push(child),
            Err(e) => {
                stop_all(&mut children);
                return Err(e);
            }
        }
    }
    // kills and restarts, by real time from the start
    let start = Instant::now()
        + Duration::from_millis(
            start_ms.saturating_sub(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_millis() as u64),
            ),
        );
    let speed = wall_speed.unwrap_or(1.0);
    let at = |t: f64| start + Duration::from_secs_f64(t / speed);
    let mut plan: Vec<(Instant, usize, bool)> = Vec::new();
    for kill in kills {
        plan.push((at(kill.at), kill.player - 1, false));
        if let Some(back) = kill.back {
            plan.push((at(kill.at + back), kill.player - 1, true));
        }
    }
    plan.sort_by_key(|p| p.0);
    let mut plan = plan.into_iter().peekable();
    let mut away = vec![false; children.len()];
    let mut done = vec![false; children.len()];
    let mut interrupted = false;
    while done.contains(&false) {
        if stop.load(Ordering::Relaxed) {
            // SIGTERM: each agent stops at its next step and writes the trace it has
            stop_all(&mut children);
            interrupted = true;
            break;
        }
        while let Some(&(when, k, restart)) = plan.peek() {
            if when > Instant::now() {
                break;
            }
            plan.next();
            if restart {
                match spawn(k, true) {
                    Ok(child) => children[k] = child,
                    Err(e) => {
                        stop_all(&mut children);
                        return Err(e);
                    }
                }
                away[k] = false;
            } else if !done[k] {
                // a crash, not a shutdown: nothing is written on the way out
                let _ = children[k].kill();
                let _ = children[k].wait();
                away[k] = true;
            }
        }
        for (k, child) in children.iter_mut().enumerate() {
            if done[k] || away[k] {
                continue;
            }
            match child.try_wait() {
                Ok(Some(status)) if status.success() => done[k] = true,
                Ok(Some(status)) => {
                    stop_all(&mut children);
                    let status = status.to_string();
                    return Err(match k.checked_sub(players) {
                        None => LaunchError::Agent {
                            player: k + 1,
                            status,
                            log: tail(&log_path(k)),
                        },
                        Some(j) => LaunchError::Plant {
                            player: external[j] + 1,
                            status,
                            log: tail(&plant_log(external[j])),
                        },
                    });
                }
                Ok(None) => {}
                Err(e) => {
                    stop_all(&mut children);
                    return Err(LaunchError::Io(format!("waiting for agent {}: {e}", k + 1)));
                }
            }
        }
        if away.iter().zip(&done).any(|(a, d)| *a && !*d) && plan.peek().is_none() {
            // killed for good: its trace ends where its row log does
            for k in (0..players).filter(|&k| away[k]) {
                done[k] = true;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let len = |k: usize| {
        let controller = problem
            .sim()
            .sampling
            .controller
            .expect("agents run a controller");
        let p = DigitalPlayer::new(
            cl,
            Player::new(k),
            controller,
            &problem.sim().solver,
            problem.initial(),
        );
        p.state().len()
    };
    let traces = (0..players)
        .map(|k| match away[k] {
            // an interrupted agent that had not written its trace yet left nothing
            false if interrupted && !trace_path(k).exists() => Ok(Trace::default()),
            false => Trace::read(&trace_path(k)).map_err(io("reading an agent's trace")),
            true => dead_trace(&trace_path(k), len(k))
                .map_err(io("reading a killed agent's checkpoint")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    if interrupted && traces.iter().any(|t| t.times.is_empty()) {
        return Err(LaunchError::Interrupted);
    }
    let mut result = assemble(problem, x_star, &traces);
    if interrupted {
        result.stop = StopReason::Interrupted {
            t: result.times.last().copied().unwrap_or(0.0),
        };
    }
    Ok(Launched { result, traces })
}

/// The run from the agents' traces: the closed-loop state at each grid time every agent
/// reached, measured as in process.
pub fn assemble(problem: &Problem, x_star: &[f64], traces: &[Trace]) -> SimResult {
    let started = Instant::now();
    let cl = problem.closed_loop();
    let config = problem.sim();
    let layout = *cl.layout();
    let controller = config.sampling.controller.expect("agents run a controller");
    let initial = problem.initial();
    let scatters: Vec<_> = Player::all(layout.players())
        .map(|i| DigitalPlayer::new(cl, i, controller, &config.solver, initial))
        .collect();
    let mut recorder = Recorder::new(layout, x_star, config.samples, config.record_estimates);
    let rows = traces.iter().map(|t| t.times.len()).min().unwrap_or(0);
    let mut state = initial.to_vec();
    for j in 0..rows {
        for (p, trace) in scatters.iter().zip(traces) {
            let len = p.state().len();
            p.scatter()
                .write(&trace.rows[j * len..(j + 1) * len], &mut state);
        }
        recorder.record(traces[0].times[j], &state);
    }
    let t = if rows > 0 {
        traces[0].times[rows - 1]
    } else {
        0.0
    };
    let stop = match traces
        .iter()
        .find_map(|tr| tr.stopped.as_ref().map(|s| (tr.player, s)))
    {
        Some((player, why)) => StopReason::SolverFailed {
            t,
            message: format!("agent {player} stopped: {why}"),
        },
        None => StopReason::Finished,
    };
    let mut stats = SolverStats::default();
    for tr in traces {
        stats.steps += tr.solver[0] as usize;
        stats.rejected_steps += tr.solver[1] as usize;
        stats.rhs_evaluations += tr.solver[2] as usize;
        stats.jacobian_evaluations += tr.solver[3] as usize;
        stats.jvp_evaluations += tr.solver[4] as usize;
    }
    let graph = cl.graph();
    let sent: u64 = traces
        .iter()
        .map(|tr| {
            let out = graph
                .edges()
                .filter(|e| e.from.index() + 1 == tr.player as usize);
            tr.sent * out.count() as u64
        })
        .sum();
    let delivered: u64 = traces.iter().map(|tr| tr.received + tr.stale).sum();
    let lost: u64 = traces.iter().map(|tr| tr.lost).sum();
    let (age_sum, age_count) = traces
        .iter()
        .fold((0.0, 0u64), |(s, n), tr| (s + tr.age_sum, n + tr.age_count));
    let mut result = recorder.finish(
        state,
        stop,
        config.solver.method,
        stats,
        traces
            .iter()
            .map(|t| t.wall_seconds)
            .fold(0.0, f64::max)
            .max(started.elapsed().as_secs_f64()),
    );
    result.network = Some(NetworkStats {
        messages_sent: sent,
        delivered,
        lost,
        in_flight: sent.saturating_sub(delivered + lost),
        stale: traces.iter().map(|tr| tr.stale).sum(),
        mean_age: if age_count > 0 {
            age_sum / age_count as f64
        } else {
            0.0
        },
        max_age: traces.iter().map(|tr| tr.max_age).fold(0.0, f64::max),
        events: traces.iter().map(|tr| tr.samples).max().unwrap_or(0),
    });
    result.controller = Some(ControllerStats {
        period: controller.period,
        method: controller.method.name(),
        samples: traces.iter().map(|tr| tr.samples).max().unwrap_or(0),
    });
    result
}

/// The trace of an agent killed for good: its last checkpoint's counters and its row log up
/// to that checkpoint, marked stopped.
fn dead_trace(trace: &Path, len: usize) -> std::io::Result<Trace> {
    let ck = CheckpointFile::read(&trace.with_extension("ckpt"))?;
    let (_, times, rows) = RowLog::resume(&trace.with_extension("rows"), len, ck.t)?;
    let mut dead = ck.trace;
    (dead.times, dead.rows) = (times, rows);
    dead.stopped = Some(format!("killed after its sample at t = {}", ck.t));
    Ok(dead)
}

/// Writes `nashflow:<64 hex digits from the OS's random source>` to `path`, readable by its
/// owner only.
fn write_secret(path: &Path) -> Result<(), LaunchError> {
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(io("drawing the run's secret"))?;
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut file = options.open(path).map_err(io("writing the run's secret"))?;
    std::io::Write::write_all(
        &mut file,
        format!("{}:{hex}\n", crate::net::USER).as_bytes(),
    )
    .map_err(io("writing the run's secret"))
}

/// Stops every child still running (SIGTERM, then SIGKILL after a second) and reaps it.
fn stop_all(children: &mut [Child]) {
    for child in children.iter_mut() {
        if let Ok(None) = child.try_wait()
            && let Some(pid) = rustix::process::Pid::from_raw(child.id() as i32)
        {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
        }
    }
    // time for an agent to finish its step and write its trace
    let deadline = Instant::now() + Duration::from_secs(3);
    for child in children.iter_mut() {
        while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        if matches!(child.try_wait(), Ok(None)) {
            let _ = child.kill();
        }
        let _ = child.wait();
    }
}

/// The last lines of an agent's log, for an error message.
fn tail(path: &PathBuf) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let from = lines.len().saturating_sub(8);
    if lines.is_empty() {
        String::new()
    } else {
        format!(": {}", lines[from..].join("\n  "))
    }
}
