//! One player as its own process: the digital controller of `[controller]`
//! ([`nashflow::sim::DigitalPlayer`], the same code the in-process run uses), its plant
//! simulated from the scenario, and its messages over zenoh.
//!
//! **Lockstep.** Logical time advances sample by sample. Before sample s the agent waits
//! until it holds, from each in-neighbour, every message sent at a sample before s (a message
//! with no delay is read from the next sample on, as in process); messages that run ahead
//! are queued and held only when their sample comes. The result equals the in-process
//! sampled run bit for bit.
//!
//! **Wall clock.** Sample s happens at the launch's start instant plus s·T_c/R in real time
//! (R the speed-up); nothing waits for a message: each sample reads the newest message held.
//! A message received at real time w is usable from logical time (w − start)·R + τ, τ the
//! delay `[network]` injects at the receiver, unless the injected loss drops it (both drawn per
//! message from the network's seeds offset by the receiver). Ages are measured at the
//! receiver: sample time minus the held message's send time.

use crate::deploy::certs::COLLECTOR_NAME;
pub use crate::error::{
    AgentError, MAX_PATIENCE_SECS, MAX_QUEUED, PATIENCE, PEER_PATIENCE, Patience,
};
use crate::trace::{Silence, Trace, resident_kb};
use crate::wire::Dropped;
pub use clock::{
    MAX_SPEED, MAX_START_AHEAD_MS, MAX_WALL_SECONDS, check_clock, instant_of, now_ms, real_time,
};
use links::{Links, wait_for_receivers};
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::Game;
use nashflow::graph::Player;
use nashflow::sampled::{Delay, Loss, Phase, SendPlan};
use nashflow::scenario::Problem;
use nashflow::sim::{DigitalPlayer, drive};
use sampler::{Halt, Sampler};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use zenoh::Wait;

mod clock;
mod durable;
mod links;
mod pace;
mod report;
mod sampler;

/// How an agent keeps time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Clock {
    /// Sample by sample, waiting for every message due.
    Lockstep,
    /// Real time: sample s at `start` + s·T_c/`speed`.
    Wall {
        /// The run's start, in milliseconds since the Unix epoch; 0 before it is known (a
        /// plan's, or a launch's before it starts its agents: the collector or the launcher
        /// gives it).
        start_ms: u64,
        /// Logical seconds per real second.
        speed: f64,
    },
}

/// What an agent is told to do.
#[derive(Clone, Debug)]
pub struct AgentArgs {
    /// Its clock.
    pub clock: Clock,
    /// Its player (1-based).
    pub player: usize,
    /// The run id.
    pub run: String,
    /// Endpoints it listens on.
    pub listen: Vec<String>,
    /// Endpoints it connects to.
    pub connect: Vec<String>,
    /// The run's secret (`nashflow:<secret>`).
    pub secret: PathBuf,
    /// Where it writes its trace (beside it, on the wall clock: `.ckpt`, its checkpoint after
    /// every sample, and `.rows`, its grid rows as they come).
    pub trace: PathBuf,
    /// Resume from the checkpoint after a kill (wall clock).
    pub resume: bool,
    /// The plant is another process's ([`crate::plant`]; lockstep), not simulated here.
    pub external_plant: bool,
    /// Mutual TLS with the run's certificates (a run on separate machines); the endpoints
    /// are then `tls/…`.
    pub tls: Option<crate::net::Tls>,
    /// The run has a collector ([`crate::collect`]; a run on separate machines): the agent
    /// measures its clock's offsets, takes the wall clock's start from the collector (the
    /// start of `clock` is then ignored), and hands it its trace when done.
    pub collector: bool,
    /// How long it waits for a peer, its plant, the collector and its neighbours' messages.
    pub patience: Patience,
}

/// Whether an external plant can drive `problem` on `clock`: in lockstep only, with every
/// point of the output grid at a controller sample (the agent knows its plant only there).
///
/// # Errors
/// The key (or flag) that stands in the way.
pub fn external_plant_for(problem: &Problem, clock: Clock) -> Result<(), AgentError> {
    if clock != Clock::Lockstep {
        return Err(AgentError::Scenario {
            key: "--plant",
            why: "an external plant runs in lockstep only (--clock lockstep)".into(),
        });
    }
    let config = problem.sim();
    let Some(controller) = config.sampling.controller else {
        return Ok(()); // send_plan_for names the missing [controller]
    };
    let on_samples = |t: f64| {
        let k = (t / controller.period).round();
        (t - k * controller.period).abs() <= 1e-9 * controller.period.max(t)
    };
    let dt = config.sample_time(1);
    if !(on_samples(dt) && on_samples(config.t_end)) {
        return Err(AgentError::Scenario {
            key: "simulation.samples",
            why: format!(
                "with an external plant every output time must be a controller sample: the grid step {dt} and simulation.t_end = {} must be multiples of controller.period = {}",
                config.t_end, controller.period
            ),
        });
    }
    Ok(())
}

/// The scenario's send plan, if agents on `clock` can run its message model: aligned sends,
/// no noise, quantisation or switching; in lockstep also no delay and no loss (what the
/// network gives in lockstep is exact); on the wall clock a delay and a Bernoulli loss are
/// injected at the receiver.
///
/// # Errors
/// The first key agents on this clock cannot honour.
pub fn send_plan_for(problem: &Problem, clock: Clock) -> Result<SendPlan, AgentError> {
    let Some(plan) = problem.sim().sampling.send_plan() else {
        return Err(AgentError::Scenario {
            key: "controller",
            why: "agents run a digital controller: give [controller] period and method".into(),
        });
    };
    let network = &plan.network;
    let name = match clock {
        Clock::Lockstep => "lockstep",
        Clock::Wall { .. } => "wall",
    };
    let refuse = |key: &'static str, what: &str| {
        Err(AgentError::Scenario {
            key,
            why: format!("{what} is not supported by --clock {name} yet"),
        })
    };
    if network.phase != Phase::Aligned {
        return refuse("network.phase", "a phase other than \"aligned\"");
    }
    let wall = matches!(clock, Clock::Wall { .. });
    if !wall && network.delay != Delay::Constant(0.0) {
        return refuse("network.delay", "a delay");
    }
    match network.loss {
        Loss::None => {}
        Loss::Bernoulli { .. } if wall => {}
        Loss::Bernoulli { .. } => return refuse("network.loss", "injected loss"),
        Loss::Gilbert { .. } => return refuse("network.loss", "Gilbert–Elliott loss"),
        _ => return refuse("network.loss", "this loss model"),
    }
    if network.noise.is_some() {
        return refuse("network.noise", "noise");
    }
    if network.quantise.is_some() {
        return refuse("network.quantise", "quantisation");
    }
    if network.schedule.is_some() {
        return refuse("network.schedule", "a switching schedule");
    }
    Ok(plan)
}

/// Runs player `args.player` of `problem` to the end, on its clock, and writes its trace.
///
/// # Errors
/// A scenario or clock agents cannot run ([`check_clock`]), a session that cannot open, a peer silent for
/// [`PATIENCE`], or a trace that cannot be written.
pub fn run(problem: &Problem, args: &AgentArgs, stop: &AtomicBool) -> Result<Trace, AgentError> {
    check_clock(problem, args.clock)?;
    let plan = send_plan_for(problem, args.clock)?;
    if args.external_plant {
        external_plant_for(problem, args.clock)?;
    }
    // an agent outlives no launcher: SIGTERM when the parent dies (it then stops at its next
    // step and writes what it has)
    let _ = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM));
    let (cl, config) = (problem.closed_loop(), problem.sim());
    let players = cl.layout().players();
    if args.player == 0 || args.player > players {
        return Err(AgentError::Player(args.player, players));
    }
    let me = Player::new(args.player - 1);
    let (links, wires) = Links::open(args, (cl.graph(), cl.layout().dim()), me)?;
    let receivers = receivers_of(cl.graph(), me);
    if !args.resume {
        wait_for_receivers(&links.session, args, &receivers, stop)?;
    }
    let (args, offsets) = &meet_collector(&links.session, args, (problem, &receivers), stop)?;
    let model = (cl, config, problem.initial());
    let net = (&links.session, wires);
    let mut sampler = Sampler::new(model, (args, plan), net, stop)?;
    let stopped = match drive(&mut sampler, &mut (), config.t_end) {
        Ok(()) => None,
        Err(Halt::Stopped(why)) => Some(why),
        Err(Halt::Failed(e)) => return Err(e),
    };
    let mut trace = sampler.finish(stopped);
    trace.offsets.clone_from(offsets);
    links.unsubscribe();
    trace.write(&args.trace).map_err(trace_error(&args.trace))?;
    if args.collector
        && let Err(why) = report::deliver(&links.session, args, &trace, stop)
    {
        eprintln!(
            "warning: player {}: the trace did not reach the collector ({why}); it is in {}",
            args.player,
            args.trace.display()
        );
    }
    let _ = links.session.close().wait();
    Ok(trace)
}

/// The out-neighbours of `me`: the players that read its messages.
fn receivers_of(graph: &nashflow::graph::Digraph, me: Player) -> Vec<Player> {
    graph
        .edges()
        .filter(|e| e.from == me)
        .map(|e| e.to)
        .collect()
}

/// With a collector: the clock offsets from the out-neighbours and the collector (warned of
/// beyond a tenth of the controller period), and the wall clock's start as the collector
/// announces it, in `args` returned; without, `args` as they are.
fn meet_collector(
    session: &zenoh::Session,
    args: &AgentArgs,
    (problem, receivers): (&Problem, &[Player]),
    stop: &AtomicBool,
) -> Result<(AgentArgs, Vec<crate::offset::ClockOffset>), AgentError> {
    let mut args = args.clone();
    if !args.collector {
        return Ok((args, Vec::new()));
    }
    let offsets = report::offsets(session, &args, receivers, stop)?;
    let period = (problem.sim().sampling.controller).map_or(0.0, |c| c.period);
    let whose = format!("player {}", args.player);
    for warning in crate::offset::beyond(&offsets, period / 10.0, &whose) {
        eprintln!("warning: {warning}");
    }
    if let Clock::Wall { speed, .. } = args.clock {
        let collector = offsets.iter().find(|o| o.peer == COLLECTOR_NAME);
        let start_ms = report::agreed_start(session, &args, collector, stop)?;
        args.clock = Clock::Wall { start_ms, speed };
        check_clock(problem, args.clock)?;
    }
    Ok((args, offsets))
}

/// The counters a finished agent reports: samples, the integrator's, what the wire checks
/// dropped by reason (and, as `plant`, what an external plant's checks dropped), and its
/// resident memory.
fn count_up<G: Game, D: PlayerDynamics>(
    trace: &mut Trace,
    player: &DigitalPlayer<'_, G, D>,
    dropped: crate::wire::DropCounts,
    plant_dropped: u64,
) {
    trace.samples = player.samples();
    let st = player.stats();
    trace.solver = [
        st.steps as u64,
        st.rejected_steps as u64,
        st.rhs_evaluations as u64,
        st.jacobian_evaluations as u64,
        st.jvp_evaluations as u64,
    ];
    trace.dropped = Dropped::ALL
        .iter()
        .map(|&r| (r.name().to_owned(), dropped.get(r)))
        .chain(std::iter::once(("plant".to_owned(), plant_dropped)))
        .filter(|(_, n)| *n > 0)
        .collect();
    trace.rss_kb = resident_kb();
}

/// The error of an agent's file at `path` (trace, checkpoint or row log).
fn trace_error(path: &std::path::Path) -> impl Fn(std::io::Error) -> AgentError + use<> {
    let path = path.display().to_string();
    move |e| AgentError::Trace {
        path: path.clone(),
        why: e.to_string(),
    }
}

/// Why an agent told to stop while waiting at its sample at `t` stopped.
fn interrupted(t: f64) -> String {
    nashflow::sim::StopReason::Interrupted { t }.to_string()
}

/// Records that in-neighbour `k` (1-based) went (`gone`) or came back at logical time `at`.
fn note_liveliness(trace: &mut Trace, senders: &[Player], k: usize, gone: bool, at: f64) {
    if !senders.iter().any(|p| p.index() + 1 == k) {
        return;
    }
    let open = trace
        .silences
        .iter_mut()
        .rev()
        .find(|s| s.player as usize == k && s.to.is_none());
    match (gone, open) {
        (true, None) => trace.silences.push(Silence {
            player: k as u32,
            from: at,
            to: None,
        }),
        (false, Some(silence)) => silence.to = Some(at),
        _ => {}
    }
}
