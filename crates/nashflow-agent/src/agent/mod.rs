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

pub use crate::error::{AgentError, MAX_QUEUED, PATIENCE};
use crate::mailbox::Mailbox;
use crate::net::{self, NetError};
use crate::plant::ExternalPlant;
use crate::trace::{Checkpoint, CheckpointFile, RowLog, Silence, Trace, resident_kb};
use crate::wire::{Dropped, FORMAT_VERSION, Message, Receiver};
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::Game;
use nashflow::graph::Player;
use nashflow::sampled::{Channel, Delay, HeldInbox, Loss, Phase, SendPlan};
use nashflow::scenario::Problem;
use nashflow::sim::{DigitalPlayer, SampleClock};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// How an agent keeps time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Clock {
    /// Sample by sample, waiting for every message due.
    Lockstep,
    /// Real time: sample s at `start` + s·T_c/`speed`.
    Wall {
        /// The run's start, in milliseconds since the Unix epoch.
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

/// Runs player `args.player` of `problem` in lockstep to the end and writes its trace.
///
/// # Errors
/// A scenario agents cannot run, a session that cannot open, a peer silent for
/// [`PATIENCE`], or a trace that cannot be written.
pub fn run(problem: &Problem, args: &AgentArgs, stop: &AtomicBool) -> Result<Trace, AgentError> {
    let SendPlan { network, every } = send_plan_for(problem, args.clock)?;
    if args.external_plant {
        external_plant_for(problem, args.clock)?;
    }
    // an agent outlives no launcher: SIGTERM when the parent dies (it then stops at its next
    // step and writes what it has)
    let _ = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM));
    let cl = problem.closed_loop();
    let config = problem.sim();
    let layout = *cl.layout();
    let (players, m) = (layout.players(), layout.dim());
    if args.player == 0 || args.player > players {
        return Err(AgentError::Player(args.player, players));
    }
    let me = Player::new(args.player - 1);
    let controller = config
        .sampling
        .controller
        .expect("checked by send_plan_for");
    let tc = controller.period;
    let initial = problem.initial();
    let mut player = DigitalPlayer::new(cl, me, controller, &config.solver, initial);
    let mut held = HeldInbox::new(cl, initial);
    let graph = cl.graph();
    let senders: Vec<Player> = graph.in_neighbours(me).map(|(k, _)| k).collect();
    let receivers: Vec<Player> = graph
        .edges()
        .filter(|e| e.from == me)
        .map(|e| e.to)
        .collect();

    let Links {
        session,
        subscribers,
        messages: rx,
        publisher,
        token: _token,
        liveliness: _liveliness,
        live: live_rx,
    } = Links::open(args, &senders)?;
    let zerr = |e: zenoh::Error| AgentError::Net(NetError::Zenoh(e.to_string()));
    let mut plant = match args.external_plant {
        true => {
            player.plant_elsewhere();
            let len = player.measurement_len();
            Some(ExternalPlant::open(
                &session,
                &args.run,
                args.player,
                len,
                m,
            )?)
        }
        false => None,
    };
    if !args.resume {
        wait_for_receivers(&session, args, &receivers)?;
    }

    let clock = SampleClock {
        period: tc,
        t_end: config.t_end,
    };
    let receiver = Receiver::new(args.run.clone(), players, m);
    let injected = Channel::new(&network, players, args.player as u64);
    let mut mail = Mailbox::new(rx, receiver, injected, me);
    let mut content = vec![0.0; (players + 1) * m];
    let mut trace = Trace {
        player: args.player as u32,
        ..Trace::default()
    };
    let grid = |k: usize| config.sample_time(k);
    let mut times = Vec::new();
    let start = match args.clock {
        Clock::Lockstep => Instant::now(),
        Clock::Wall { start_ms, .. } => instant_of(start_ms),
    };
    let started = Instant::now();
    let (mut next, mut s) = (1usize, 0u64);
    let wall = match args.clock {
        Clock::Wall { speed, .. } => Some(speed),
        Clock::Lockstep => None,
    };
    let checkpoint = args.trace.with_extension("ckpt");
    let row_path = args.trace.with_extension("rows");
    let trace_err = trace_error;
    let mut log = None;
    match (wall, args.resume) {
        (Some(speed), true) => {
            let resumed = Resumed::read(&mut player, (&checkpoint, &row_path), |from| {
                // the plant flowed on under the held input while the agent was away: back at
                // the first sample after now
                let (mut s, now) = (from, start.elapsed().as_secs_f64() * speed);
                while clock.instant(s) < now && clock.instant(s) < config.t_end {
                    s += 1;
                }
                s
            })?;
            held = HeldInbox::new(cl, &vec![0.0; layout.len()]);
            trace = resumed.trace;
            log = Some(resumed.log);
            (next, s) = (trace.times.len(), resumed.samples);
            // the gap: from the checkpoint to the sample it resumes at
            let t_back = clock.instant(s);
            let grid = Grid {
                config,
                next: &mut next,
                times: &mut times,
                margin: 0.0,
            };
            let caught_up = advance_recorded(
                &mut player,
                (resumed.t, t_back),
                grid,
                stop,
                &mut trace,
                log.as_mut(),
            )
            .map_err(trace_err(&row_path))?;
            caught_up.map_err(|reason| AgentError::Plant {
                player: args.player,
                why: format!("its plant could not be carried over the gap: {reason}"),
            })?;
            trace.restarts.push(t_back);
        }
        (Some(_), false) => {
            let _ = std::fs::remove_file(&checkpoint);
            let mut fresh = RowLog::create(&row_path).map_err(trace_err(&row_path))?;
            fresh
                .push(0.0, player.state())
                .map_err(trace_err(&row_path))?;
            log = Some(fresh);
            trace.times.push(0.0);
            trace.rows.extend_from_slice(player.state());
        }
        (None, _) => {
            trace.times.push(0.0);
            trace.rows.extend_from_slice(player.state());
        }
    }
    // opened after a resume has read it, and after a fresh start has removed any old one
    let mut ckfile = match wall {
        Some(_) => Some(CheckpointFile::open(&checkpoint).map_err(trace_err(&checkpoint))?),
        None => None,
    };
    let stopped = 'run: loop {
        let t = clock.instant(s);
        if clock.samples_at(s) {
            match args.clock {
                // every message sent at samples 0..s−1: ⌈s/every⌉ of them
                Clock::Lockstep => {
                    let needed = s.div_ceil(every);
                    match mail.lockstep(needed, &senders, &mut held, &mut trace, stop) {
                        Err(AgentError::Interrupted) => break 'run Some(interrupted(t)),
                        waited => waited?,
                    }
                }
                Clock::Wall { speed, .. } => {
                    let at = start + Duration::from_secs_f64(t / speed);
                    if let Some(wait) = at.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    } else if Instant::now() - at > Duration::from_secs_f64(tc / speed) {
                        trace.overruns += 1;
                    }
                    mail.wall(t, start, speed, &mut held, &mut trace);
                    while let Ok((k, gone, _)) = live_rx.try_recv() {
                        // a sender whose last message was its final one finished, not failed
                        let finished = mail.last_sent(k) >= config.t_end - network.period;
                        if !(gone && finished) {
                            note_liveliness(&mut trace, &senders, k, gone, t);
                        }
                    }
                }
            }
            match plant.as_mut() {
                Some(plant) => match plant.measure((s, t), &player, stop) {
                    Err(AgentError::Interrupted) => break 'run Some(interrupted(t)),
                    measured => player.sample_measured(measured?, &held),
                },
                None => player.sample(&held),
            }
            let (sum, count, max) = held.ages_of(me, t);
            trace.age_sum += sum;
            trace.age_count += count as u64;
            trace.max_age = trace.max_age.max(max);
            if s.is_multiple_of(every) {
                player.message_into(&mut content);
                trace.sent += 1;
                let msg = Message {
                    version: FORMAT_VERSION,
                    run: args.run.clone(),
                    from: args.player as u32,
                    seq: trace.sent,
                    t,
                    x: content[..m].to_vec(),
                    xhat: content[m..].to_vec(),
                };
                publisher.put(msg.encode()).wait().map_err(zerr)?;
                trace.rounds += 1;
            }
            s += 1;
        }
        // an external plant is known at samples only, where its grid points lie
        let recorded_by = if plant.is_some() {
            t + 1e-9 * tc.max(t)
        } else {
            t
        };
        while next < config.samples && grid(next) <= recorded_by {
            trace.times.push(grid(next));
            trace.rows.extend_from_slice(player.state());
            if let Some(l) = log.as_mut() {
                l.push(grid(next), player.state())
                    .map_err(trace_err(&row_path))?;
            }
            next += 1;
        }
        if let Some(file) = ckfile.as_mut() {
            let plant = &player.state()[..layout.order() * m];
            write_checkpoint(file, t, player.samples(), plant, player.input(), &mut trace)
                .map_err(trace_err(&checkpoint))?;
        }
        let t_next = clock.instant(s);
        if let Some(plant) = plant.as_ref() {
            let end = t >= config.t_end;
            plant.actuate(s - 1, (t, t_next), player.input(), end)?;
        }
        if t >= config.t_end {
            break 'run None;
        }
        let output = Grid {
            config,
            next: &mut next,
            times: &mut times,
            margin: recorded_by - t,
        };
        let advanced = advance_recorded(
            &mut player,
            (t, t_next),
            output,
            stop,
            &mut trace,
            log.as_mut(),
        )
        .map_err(trace_err(&row_path))?;
        if let Err(reason) = advanced {
            let shown = trace.rows.len() / player.state().len();
            trace.times.truncate(shown);
            break 'run Some(reason.to_string());
        }
    };
    trace.interrupted = stop.load(std::sync::atomic::Ordering::Relaxed);
    trace.stopped = stopped;
    let plant_dropped = plant.as_ref().map_or(0, |p| p.dropped);
    count_up(&mut trace, &player, mail.dropped(), plant_dropped);
    trace.wall_seconds = started.elapsed().as_secs_f64();
    // the last round's messages: wait for them (their senders are finishing too) so that
    // every message sent is accounted for at a receiver
    if trace.stopped.is_none() && args.clock == Clock::Lockstep {
        mail.drain(s.div_ceil(every), &senders, &mut trace);
    }
    drop(subscribers);
    trace.write(&args.trace).map_err(|e| AgentError::Trace {
        path: args.trace.display().to_string(),
        why: e.to_string(),
    })?;
    let _ = session.close().wait();
    Ok(trace)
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

/// An agent's zenoh side: its session, its subscribers to its in-neighbours' messages (which
/// arrive on `messages` as (sender index, bytes, arrival)), its publisher, its liveliness
/// token, and the liveliness of the run's players (on `live` as (player, gone, when)).
struct Links {
    session: zenoh::Session,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    messages: mpsc::Receiver<(usize, Vec<u8>, Instant)>,
    publisher: zenoh::pubsub::Publisher<'static>,
    token: zenoh::liveliness::LivelinessToken,
    liveliness: zenoh::pubsub::Subscriber<()>,
    live: mpsc::Receiver<(usize, bool, Instant)>,
}

impl Links {
    /// Opens the session `args` give, subscribes to the messages of `senders`, and declares
    /// the agent's publisher and token (after its subscribers, so that a sender that sees
    /// the token knows it is heard).
    fn open(args: &AgentArgs, senders: &[Player]) -> Result<Links, AgentError> {
        let session = net::open(net::config(&args.listen, &args.connect, &args.secret)?)?;
        let zerr = |e: zenoh::Error| AgentError::Net(NetError::Zenoh(e.to_string()));
        let (tx, messages) = mpsc::channel();
        let mut subscribers = Vec::new();
        for &k in senders {
            let tx = tx.clone();
            let key = net::message_key(&args.run, k.index() + 1);
            let sub = session
                .declare_subscriber(&key)
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes().into_owned();
                    let _ = tx.send((k.index(), bytes, Instant::now()));
                })
                .wait()
                .map_err(zerr)?;
            subscribers.push(sub);
        }
        let publisher = session
            .declare_publisher(net::message_key(&args.run, args.player))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(zerr)?;
        let token = session
            .liveliness()
            .declare_token(net::ready_key(&args.run, args.player))
            .wait()
            .map_err(zerr)?;
        let (live_tx, live) = mpsc::channel();
        let liveliness = session
            .liveliness()
            .declare_subscriber(net::ready_keys(&args.run))
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                if let Some(k) = key.rsplit('/').next().and_then(|k| k.parse::<usize>().ok()) {
                    let gone = sample.kind() == zenoh::sample::SampleKind::Delete;
                    let _ = live_tx.send((k, gone, Instant::now()));
                }
            })
            .wait()
            .map_err(zerr)?;
        Ok(Links {
            session,
            subscribers,
            messages,
            publisher,
            token,
            liveliness,
            live,
        })
    }
}

/// What a killed agent comes back with: its trace so far (counters from the checkpoint, rows
/// from the row log cut back to it), the row log to append to, the checkpoint's time and the
/// sample it resumes at.
struct Resumed {
    trace: Trace,
    log: RowLog,
    t: f64,
    samples: u64,
}

impl Resumed {
    /// Reads the checkpoint and the row log and restarts `player`'s controller from them;
    /// `resume_at` gives the sample to resume at from the checkpoint's.
    fn read<G: Game, D: PlayerDynamics>(
        player: &mut DigitalPlayer<'_, G, D>,
        (checkpoint, rows): (&std::path::Path, &std::path::Path),
        resume_at: impl FnOnce(u64) -> u64,
    ) -> Result<Resumed, AgentError> {
        let err = trace_error;
        let ck = CheckpointFile::read(checkpoint).map_err(err(checkpoint))?;
        let (log, times, rows_so_far) =
            RowLog::resume(rows, player.state().len(), ck.t).map_err(err(rows))?;
        let mut trace = ck.trace;
        (trace.times, trace.rows) = (times, rows_so_far);
        player.restart(ck.samples, &ck.plant, &ck.input);
        Ok(Resumed {
            trace,
            log,
            t: ck.t,
            samples: resume_at(ck.samples),
        })
    }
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

/// The instant of `ms` milliseconds since the Unix epoch (in the past or the future).
pub fn instant_of(ms: u64) -> Instant {
    let now_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    let now = Instant::now();
    if ms >= now_ms {
        now + Duration::from_millis(ms - now_ms)
    } else {
        now.checked_sub(Duration::from_millis(now_ms - ms))
            .unwrap_or(now)
    }
}

/// The output grid's points still to record: the run's configuration, the next point's index,
/// a buffer for the points within a span, and how far before a span's end a point is left to
/// the next sample (an external plant is known at samples only).
struct Grid<'g> {
    config: &'g nashflow::sim::SimConfig,
    next: &'g mut usize,
    times: &'g mut Vec<f64>,
    margin: f64,
}

/// [`DigitalPlayer::advance`] over (t0, t1), its rows at the grid points inside it appended
/// to `trace` and to the row log; the outer error is the log's, the inner the run's.
fn advance_recorded<G: Game, D: PlayerDynamics>(
    player: &mut DigitalPlayer<'_, G, D>,
    (t0, t1): (f64, f64),
    grid: Grid<'_>,
    stop: &AtomicBool,
    trace: &mut Trace,
    mut log: Option<&mut RowLog>,
) -> std::io::Result<Result<(), nashflow::sim::StopReason>> {
    let Grid {
        config,
        next,
        times,
        margin,
    } = grid;
    times.clear();
    let points = (*next..config.samples).map(|k| config.sample_time(k));
    times.extend(points.take_while(|&g| g < t1 - margin));
    *next += times.len();
    let (times, bound) = (&*times, config.divergence_bound);
    let mut failed = None;
    let rows = &mut trace.rows;
    let advanced = player.advance(t0, t1, times, stop, bound, |j, own| {
        rows.extend_from_slice(own);
        if let Some(l) = log.as_deref_mut()
            && failed.is_none()
            && let Err(e) = l.push(times[j], own)
        {
            failed = Some(e);
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    trace.times.extend_from_slice(times);
    Ok(advanced)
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

/// Writes the checkpoint of the sample at `t` (the counters of `trace` without its rows,
/// which the row log keeps).
fn write_checkpoint(
    file: &mut CheckpointFile,
    t: f64,
    samples: u64,
    plant: &[f64],
    input: &[f64],
    trace: &mut Trace,
) -> std::io::Result<()> {
    let (times, rows) = (
        std::mem::take(&mut trace.times),
        std::mem::take(&mut trace.rows),
    );
    let mut ck = Checkpoint {
        t,
        samples,
        plant: plant.to_vec(),
        input: input.to_vec(),
        trace: std::mem::take(trace),
    };
    let written = file.write(&ck);
    *trace = std::mem::take(&mut ck.trace);
    (trace.times, trace.rows) = (times, rows);
    written
}

/// Waits until every out-neighbour has declared its subscribers (its liveliness token).
fn wait_for_receivers(
    session: &zenoh::Session,
    args: &AgentArgs,
    receivers: &[Player],
) -> Result<(), AgentError> {
    let keys = receivers
        .iter()
        .map(|p| net::ready_key(&args.run, p.index() + 1))
        .collect();
    net::wait_for_tokens(session, &net::ready_keys(&args.run), keys, PATIENCE).map_err(|missing| {
        let missing: Vec<&str> = missing
            .iter()
            .filter_map(|k| k.rsplit('/').next())
            .collect();
        AgentError::Silent {
            player: args.player,
            what: format!("players {missing:?} did not come up"),
        }
    })
}
