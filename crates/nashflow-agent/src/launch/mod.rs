//! `nashflow launch`: the N agents of a scenario as child processes on loopback, and the run
//! assembled from their traces.
//!
//! The launcher writes the resolved scenario and a fresh secret (`nashflow:<64 hex digits>`,
//! mode 0600) into a private temporary folder, gives agent i a TCP endpoint on 127.0.0.1 and
//! the endpoints of its lower-numbered neighbours on the graph (so every pair that exchanges
//! messages has one session), waits for them, and rebuilds the closed-loop state on the
//! output grid from their own states ([`nashflow::sim::Scatter`]), measured by the same
//! recorder as an in-process run.

mod assemble;
mod folder;
mod supervisor;

pub use assemble::assemble;

use crate::agent::{AgentError, Clock, check_clock, external_plant_for, send_plan_for};
use crate::trace::Trace;
use folder::RunFolder;
use nashflow::scenario::Problem;
use nashflow::sim::{SimResult, StopReason};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use supervisor::{Spawner, Supervisor};

/// The most agents one launch starts.
pub const MAX_AGENTS: usize = 256;

/// How many times a launch starts its processes when another process takes an agent's port
/// before the agent listens on it ([`PortTaken`]).
pub const MAX_ATTEMPTS: usize = 4;

/// An agent's port that another process bound between its reservation and the agent's own
/// bind (see [`crate::ports`]), so that the agent could not listen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PortTaken {
    /// The agent's player (1-based).
    pub player: usize,
    /// The port on 127.0.0.1.
    pub port: u16,
}

impl std::fmt::Display for PortTaken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "agent {}: port {} on 127.0.0.1 was taken by another process before the agent could listen on it",
            self.player, self.port
        )
    }
}

/// Why a launch failed.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The scenario does not suit agents.
    #[error(transparent)]
    Scenario(#[from] AgentError),
    /// More players than [`MAX_AGENTS`].
    #[error("game.players: {0} agents are more than a launch starts ({MAX_AGENTS})")]
    TooMany(usize),
    /// The agents' traces together would hold more than the recording limit.
    #[error(
        "simulation.samples: {samples} samples of every agent's own state ({states} states in all) would record {values} values in the agents' traces ({gb:.1} GB), above the limit of {limit}: lower simulation.samples",
        gb = *values as f64 * 8e-9,
        limit = nashflow::scenario::MAX_RECORDED
    )]
    Recording {
        /// simulation.samples.
        samples: usize,
        /// The loop's states (the agents' own states, summed).
        states: usize,
        /// samples × states.
        values: u64,
    },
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
    /// At each of [`MAX_ATTEMPTS`] attempts, another process took an agent's port first.
    #[error(
        "{0}, at each of {MAX_ATTEMPTS} attempts on fresh ports: other processes on this machine are binding ports below its ephemeral range (/proc/sys/net/ipv4/ip_local_port_range) as fast as the agents start"
    )]
    PortsTaken(PortTaken),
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
    /// Each agent's `--patience`.
    pub patience: crate::agent::Patience,
}

/// A finished launch.
#[derive(Debug)]
pub struct Launched {
    /// The run, as [`nashflow::sim::simulate`] reports one.
    pub result: SimResult,
    /// Every agent's trace, by player.
    pub traces: Vec<Trace>,
    /// The ports taken before their agents listened, each of which started the launch
    /// again on fresh ports, in order.
    pub taken: Vec<PortTaken>,
}

fn io(what: &str) -> impl Fn(std::io::Error) -> LaunchError + '_ {
    move |e| LaunchError::Io(format!("{what}: {e}"))
}

/// Refuses the kills that cannot take effect, before any process starts: each needs a player
/// that exists, must come, and its restart too, before the agent's last sample (a later one
/// finds its run done), and the kills of one agent must not overlap (one while it is down, or
/// after a kill with no restart). In lockstep (`wall` false) logical time stands still while
/// an agent is down, so D is in real seconds, each kill needs its restart, and D must lie
/// within the neighbours' patience (`peer_patience` seconds), which they wait for its message.
fn check_kills(
    kills: &[Kill],
    problem: &Problem,
    (wall, peer_patience): (bool, f64),
) -> Result<(), LaunchError> {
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
        LaunchError::Kill(format!("--kill {}@{}{back}: {why}", k.player, k.at))
    };
    for k in kills {
        let clock = (wall, peer_patience);
        check_kill(k, clock, players, (last, config.t_end)).map_err(|why| refuse(k, why))?;
    }
    let mut order: Vec<&Kill> = kills.iter().collect();
    order.sort_by(|a, b| {
        (a.player, a.at)
            .partial_cmp(&(b.player, b.at))
            .expect("finite")
    });
    for pair in order.windows(2) {
        let (first, next) = (pair[0], pair[1]);
        if first.player == next.player {
            disjoint(first, next, wall).map_err(|why| refuse(next, why))?;
        }
    }
    Ok(())
}

/// Why kill `k` cannot take effect in a run of `players` whose agents sample for the last
/// time at `last` before `t_end`, on the clock `(wall, peer_patience)` of [`check_kills`].
fn check_kill(
    k: &Kill,
    (wall, peer_patience): (bool, f64),
    players: usize,
    (last, t_end): (f64, f64),
) -> Result<(), String> {
    if k.player > players {
        return Err(format!("the scenario has players 1 to {players}"));
    }
    match (wall, k.back) {
        (false, None) => {
            return Err("under lockstep a killed agent must come back (+D): its neighbours wait for its messages".into());
        }
        (false, Some(d)) if d >= peer_patience => {
            return Err(format!(
                "under lockstep D is in real seconds and must be below the neighbours' patience for a message ({peer_patience} s, --patience and a quarter)"
            ));
        }
        _ => {}
    }
    let until = k.at + if wall { k.back.unwrap_or(0.0) } else { 0.0 };
    if until >= last {
        let what = if wall && k.back.is_some() {
            "T + D"
        } else {
            "T"
        };
        return Err(format!(
            "{what} = {until} must lie before the agent's last sample at t = {last} (simulation.t_end = {t_end}): a later kill or restart finds the run done"
        ));
    }
    Ok(())
}

/// Why kill `next` of an agent overlaps its kill `first` (earlier): it is down for good, or
/// still down (on the wall clock, for D after it; in lockstep only at the same T).
fn disjoint(first: &Kill, next: &Kill, wall: bool) -> Result<(), String> {
    let Some(d) = first.back else {
        return Err(format!(
            "agent {} is down for good from T = {}",
            first.player, first.at
        ));
    };
    let until = first.at + if wall { d } else { 0.0 };
    if next.at <= until {
        return Err(format!(
            "agent {} is down from T = {} to {until} (an earlier --kill): kills of one agent must not overlap",
            first.player, first.at
        ));
    }
    Ok(())
}

/// Runs `problem` as one agent process per player (`exe agent …`) as `options` say (on the
/// wall clock, `wall_speed` logical seconds per real second; otherwise in lockstep), and
/// assembles the run, measured against `x_star`. Stops every agent when `stop` is set. When
/// another process takes an agent's port before the agent listens on it, every process is
/// stopped and the launch starts again from the beginning on fresh ports, up to
/// [`MAX_ATTEMPTS`] times ([`Launched::taken`] says when).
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
    check_options(problem, options)?;
    let mut taken = Vec::new();
    loop {
        match attempt(problem, x_star, exe, options, stop) {
            Err(Attempt::PortTaken(port)) if taken.len() + 1 < MAX_ATTEMPTS => taken.push(port),
            Err(Attempt::PortTaken(port)) => return Err(LaunchError::PortsTaken(port)),
            Err(Attempt::Failed(e)) => return Err(e),
            Ok((result, traces)) => {
                return Ok(Launched {
                    result,
                    traces,
                    taken,
                });
            }
        }
    }
}

/// Why one attempt at a launch ended without a run.
#[derive(Debug)]
enum Attempt {
    /// Another process took an agent's port first: worth another attempt.
    PortTaken(PortTaken),
    /// Anything else.
    Failed(LaunchError),
}

impl From<LaunchError> for Attempt {
    fn from(e: LaunchError) -> Attempt {
        Attempt::Failed(e)
    }
}

/// One attempt at [`launch`]: a fresh folder, fresh ports, every process started and
/// watched, and the run assembled.
fn attempt(
    problem: &Problem,
    x_star: &[f64],
    exe: &Path,
    options: &Options<'_>,
    stop: &AtomicBool,
) -> Result<(SimResult, Vec<Trace>), Attempt> {
    let folder = RunFolder::create(problem)?;
    let spawner = Spawner::new(exe, &folder, problem, *options)?;
    let mut supervisor = Supervisor::start(&spawner)?;
    let interrupted = supervisor.watch(&spawner, stop)?;
    let stopped = interrupted || supervisor.ended_early();
    let traces = assemble::traces(problem, &folder, supervisor.away(), stopped)?;
    if traces.iter().any(|t| t.times.is_empty()) {
        if interrupted {
            return Err(LaunchError::Interrupted.into());
        }
        if let Some(t) = traces.iter().find(|t| t.reason.is_some()) {
            // stopped before the first grid time any other agent wrote
            return Err(LaunchError::Io(format!(
                "agent {} stopped before the first output time: {}",
                t.player,
                t.stopped.as_deref().unwrap_or("")
            ))
            .into());
        }
    }
    let mut result = assemble(problem, x_star, &traces, supervisor.away());
    if interrupted {
        result.stop = StopReason::Interrupted {
            t: result.times.last().copied().unwrap_or(0.0),
        };
    }
    Ok((result, traces))
}

/// Refuses, before any process starts, options a launch of `problem` cannot carry out: a
/// scenario or a clock agents cannot run ([`send_plan_for`], [`check_clock`]), too many
/// agents, a recording over budget, external plants or kills that cannot take effect.
///
/// # Errors
/// The first option that cannot take effect.
pub fn check_options(problem: &Problem, options: &Options<'_>) -> Result<(), LaunchError> {
    let probe = match options.wall_speed {
        None => Clock::Lockstep,
        Some(speed) => Clock::Wall { start_ms: 0, speed },
    };
    check_clock(problem, probe)?;
    send_plan_for(problem, probe)?;
    if !options.external.is_empty() {
        external_plant_for(problem, probe)?;
    }
    let players = problem.closed_loop().layout().players();
    if players > MAX_AGENTS {
        return Err(LaunchError::TooMany(players));
    }
    // each agent records its own state at every sample, and the launcher reads them all
    let (samples, states) = (problem.sim().samples, problem.closed_loop().layout().len());
    let values = samples as u64 * states as u64;
    if values > nashflow::scenario::MAX_RECORDED {
        return Err(LaunchError::Recording {
            samples,
            states,
            values,
        });
    }
    if let Some(&k) = options.external.iter().find(|&&k| k >= players) {
        return Err(LaunchError::Io(format!(
            "external plant {}: the scenario has players 1 to {players}",
            k + 1
        )));
    }
    let peer = options.patience.peer().as_secs_f64();
    check_kills(options.kills, problem, (options.wall_speed.is_some(), peer))
}
