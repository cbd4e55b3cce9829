//! An agent's run as a regime of the library's one event loop ([`nashflow::sim::drive`]):
//! its events are its controller's samples, at each of which it waits as its [`Pace`] says,
//! measures (its own plant, or an external one over zenoh), samples, and publishes its
//! message every `every` samples; between them its plant flows under the held input, and the
//! output grid's rows are recorded into its trace (and its row log, when it has one).

use super::durable::{Durable, Resumed};
use super::links::Wires;
use super::pace::{Inbox, Pace, pace_for};
use super::{AgentArgs, count_up, interrupted};
use crate::error::AgentError;
use crate::mailbox::Mailbox;
use crate::net::NetError;
use crate::plant::ExternalPlant;
use crate::trace::Trace;
use crate::wire::{FORMAT_VERSION, Message, Receiver};
use nashflow::closed_loop::ClosedLoop;
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::Game;
use nashflow::graph::Player;
use nashflow::sampled::{Channel, HeldInbox, SendPlan};
use nashflow::sim::{DigitalPlayer, Regime, SampleClock, SimConfig, StopReason};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Why an agent's run ended before its end: a stop it records in its trace (interrupted, a
/// failed integration), or a failure that leaves no trace (a silent peer, a file error).
pub(super) enum Halt {
    Stopped(String),
    Failed(AgentError),
}

impl From<AgentError> for Halt {
    fn from(e: AgentError) -> Self {
        Halt::Failed(e)
    }
}

/// An error while waiting at the sample at `t`: an interrupt is a stop there.
fn halt_at(t: f64) -> impl Fn(AgentError) -> Halt {
    move |e| match e {
        AgentError::Interrupted => Halt::Stopped(interrupted(t)),
        e => Halt::Failed(e),
    }
}

/// What an agent publishes: (x_i, x̂^i) every `every` samples.
struct Outbox {
    publisher: super::links::Publishing,
    /// Lockstep: the last messages, kept for an out-neighbour that comes back.
    recent: Option<super::links::Recent>,
    run: String,
    me: Player,
    every: u64,
    dim: usize,
    content: Vec<f64>,
}

impl Outbox {
    /// Publishes `player`'s message of the sample at `t`.
    fn send<G: Game, D: PlayerDynamics>(
        &mut self,
        t: f64,
        player: &DigitalPlayer<'_, G, D>,
        trace: &mut Trace,
    ) -> Result<(), AgentError> {
        player.message_into(&mut self.content);
        let m = self.dim;
        trace.sent += 1;
        let msg = Message {
            version: FORMAT_VERSION,
            run: self.run.clone(),
            from: self.me.index() as u32 + 1,
            seq: trace.sent,
            t,
            x: self.content[..m].to_vec(),
            xhat: self.content[m..].to_vec(),
        };
        let zerr = |e: zenoh::Error| AgentError::Net(NetError::Zenoh(e.to_string()));
        if let Some(recent) = &self.recent {
            recent.record((msg.from, msg.seq, t), &self.content);
        }
        self.publisher.put(msg.encode()).map_err(zerr)?;
        trace.rounds += 1;
        Ok(())
    }
}

/// The output grid's points still to record, and where they go besides the trace.
struct Rows<'c> {
    config: &'c SimConfig,
    /// The first grid point not recorded yet.
    next: usize,
    /// The grid points within one span (a buffer).
    times: Vec<f64>,
    durable: Option<Durable>,
}

impl Rows<'_> {
    /// Records `row` at every grid point up to `t` not recorded yet.
    fn through(&mut self, t: f64, row: &[f64], trace: &mut Trace) -> Result<(), AgentError> {
        while self.next < self.config.samples && self.config.sample_time(self.next) <= t {
            let at = self.config.sample_time(self.next);
            trace.times.push(at);
            trace.rows.extend_from_slice(row);
            if let Some(d) = self.durable.as_mut() {
                d.push(at, row)?;
            }
            self.next += 1;
        }
        Ok(())
    }

    /// [`DigitalPlayer::advance`] over (t0, t1), its rows at the grid points before
    /// t1 − `margin` appended to `trace` and to the row log; the outer error is the log's,
    /// the inner the run's.
    fn advance<G: Game, D: PlayerDynamics>(
        &mut self,
        player: &mut DigitalPlayer<'_, G, D>,
        (t0, t1, margin): (f64, f64, f64),
        stop: &AtomicBool,
        trace: &mut Trace,
    ) -> Result<Result<(), StopReason>, AgentError> {
        let config = self.config;
        self.times.clear();
        let points = (self.next..config.samples).map(|k| config.sample_time(k));
        self.times.extend(points.take_while(|&g| g < t1 - margin));
        self.next += self.times.len();
        let (times, bound) = (&self.times, config.divergence_bound);
        let mut failed = None;
        let (rows, durable) = (&mut trace.rows, &mut self.durable);
        let advanced = player.advance(t0, t1, times, stop, bound, |j, own| {
            rows.extend_from_slice(own);
            if let Some(d) = durable.as_mut()
                && failed.is_none()
                && let Err(e) = d.push(times[j], own)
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
}

/// One agent's run: its controller and plant, what it holds and receives, how it keeps
/// time, what it publishes and records.
pub(super) struct Sampler<'a, G: Game, D: PlayerDynamics> {
    player: DigitalPlayer<'a, G, D>,
    held: HeldInbox,
    mail: Mailbox,
    pace: Box<dyn Pace + 'a>,
    plant: Option<ExternalPlant>,
    out: Outbox,
    rows: Rows<'a>,
    trace: Trace,
    clock: SampleClock,
    /// The next sample's index.
    s: u64,
    /// The first event's time: 0, or where a resumed agent goes on.
    begun_at: f64,
    stop: &'a AtomicBool,
    started: Instant,
}

impl<'a, G: Game, D: PlayerDynamics> Sampler<'a, G, D> {
    /// Player `args.player` of the closed loop `cl` run as `config` and `plan` say, from
    /// `initial`, over `session` and `wires`: its plant opened (external) and its
    /// out-neighbours waited for, then started afresh or resumed.
    ///
    /// # Errors
    /// A plant or a peer that does not come, or a trace file that cannot be written or read.
    pub(super) fn new(
        (cl, config, initial): (&'a ClosedLoop<G, D>, &'a SimConfig, &[f64]),
        (args, plan): (&AgentArgs, SendPlan),
        (session, wires): (&zenoh::Session, Wires),
        stop: &'a AtomicBool,
    ) -> Result<Self, AgentError> {
        let layout = *cl.layout();
        let (players, m, me) = (layout.players(), layout.dim(), Player::new(args.player - 1));
        let controller = config
            .sampling
            .controller
            .expect("checked by send_plan_for");
        let mut player = DigitalPlayer::new(cl, me, controller, &config.solver, initial);
        let plant = match args.external_plant {
            true => {
                player.plant_elsewhere();
                let len = player.measurement_len();
                Some(
                    ExternalPlant::open(session, &args.run, args.player, len, m)?
                        .waiting(args.patience.own()),
                )
            }
            false => None,
        };
        let graph = cl.graph();
        let senders: Vec<Player> = graph.in_neighbours(me).map(|(k, _)| k).collect();
        let (period, t_end) = (controller.period, config.t_end);
        let timing = (period, t_end - plan.network.period, plan.every);
        let pace = pace_for(args.clock, timing, (senders, wires.live), stop);
        let receiver = Receiver::new(args.run.clone(), players, m);
        let injected = Channel::new(&plan.network, players, args.player as u64);
        let mut sampler = Sampler {
            player,
            held: HeldInbox::new(cl, initial),
            mail: Mailbox::new(
                (wires.messages, receiver),
                (injected, wires.recovery),
                me,
                args.patience,
            ),
            pace,
            plant,
            out: Outbox {
                publisher: wires.publisher,
                recent: wires.recent,
                run: args.run.clone(),
                me,
                every: plan.every,
                dim: m,
                content: vec![0.0; (players + 1) * m],
            },
            rows: Rows {
                config,
                next: 1,
                times: Vec::new(),
                durable: None,
            },
            trace: Trace {
                player: args.player as u32,
                ..Trace::default()
            },
            clock: SampleClock {
                period: controller.period,
                t_end: config.t_end,
            },
            s: 0,
            begun_at: 0.0,
            stop,
            started: Instant::now(),
        };
        sampler.begin((cl, initial), &args.trace, args.resume)?;
        Ok(sampler)
    }

    /// Starts the trace with the row at t = 0, or, for an agent told to resume, from its
    /// checkpoint; either way it keeps a row log and checkpoints (beside the trace at `trace`).
    fn begin(
        &mut self,
        model: (&ClosedLoop<G, D>, &[f64]),
        trace: &Path,
        resume: bool,
    ) -> Result<(), AgentError> {
        if resume {
            return self.resume(model, trace);
        }
        self.rows.durable = Some(Durable::fresh(trace, self.player.state())?);
        self.trace.times.push(0.0);
        self.trace.rows.extend_from_slice(self.player.state());
        Ok(())
    }

    /// Back after a kill: the trace, the controller and the messages held from the
    /// checkpoint, then the period after it flowed. On a clock with a "now" the controller
    /// was down meanwhile: the plant is carried over the gap under the held input to the first
    /// sample after now. In lockstep nothing moved while it was down: the run goes on as if
    /// it had not been killed.
    fn resume(
        &mut self,
        (cl, initial): (&ClosedLoop<G, D>, &[f64]),
        path: &Path,
    ) -> Result<(), AgentError> {
        let (clock, pace) = (self.clock, &self.pace);
        let now = pace.logical_now();
        let (durable, resumed) =
            Durable::resume(path, (&mut self.player, now.is_some()), |from| {
                let (mut s, now) = (from, now.unwrap_or(f64::NEG_INFINITY));
                while clock.instant(s) < now && clock.instant(s) < clock.t_end {
                    s += 1;
                }
                s
            })?;
        let Resumed {
            trace,
            t,
            samples,
            held,
            sent,
        } = resumed;
        if let Some(recent) = &self.out.recent {
            for m in &sent {
                recent.record((m.from, m.seq, m.t), &m.content);
            }
        }
        let me = self.out.me;
        self.held = HeldInbox::new(cl, initial);
        for m in &held {
            let from = (m.from as usize).checked_sub(1).map(Player::new);
            let fits = from.is_some_and(|k| self.held.receive(k, me, m.seq, m.t, &m.content));
            if !fits {
                return Err(AgentError::Trace {
                    path: path.with_extension("ckpt").display().to_string(),
                    why: format!(
                        "it holds a message from player {}, not an in-neighbour",
                        m.from
                    ),
                });
            }
            self.mail
                .resume_after(Player::new(m.from as usize - 1), m.seq);
        }
        self.trace = trace;
        self.rows.durable = Some(durable);
        (self.rows.next, self.s) = (self.trace.times.len(), samples);
        let t_back = clock.instant(samples);
        let span = (t, t_back, 0.0);
        let caught_up = self
            .rows
            .advance(&mut self.player, span, self.stop, &mut self.trace)?;
        caught_up.map_err(|reason| AgentError::Plant {
            player: me.index() + 1,
            why: format!("its plant could not be carried over the gap: {reason}"),
        })?;
        self.trace.restarts.push(t_back);
        self.begun_at = t_back;
        Ok(())
    }

    /// The sample at `t`: wait, measure, sample, publish.
    fn sample(&mut self, t: f64) -> Result<(), Halt> {
        let inbox = Inbox {
            mail: &mut self.mail,
            held: &mut self.held,
            trace: &mut self.trace,
        };
        self.pace
            .before_sample(self.s, t, inbox)
            .map_err(halt_at(t))?;
        match self.plant.as_mut() {
            Some(plant) => {
                let measured = plant.measure((self.s, t), &self.player, self.stop);
                self.player
                    .sample_measured(measured.map_err(halt_at(t))?, &self.held);
            }
            None => self.player.sample(&self.held),
        }
        let (sum, count, max) = self.held.ages_of(self.out.me, t);
        self.trace.age_sum += sum;
        self.trace.age_count += count as u64;
        self.trace.max_age = self.trace.max_age.max(max);
        if self.s.is_multiple_of(self.out.every) {
            self.out.send(t, &self.player, &mut self.trace)?;
        }
        Ok(())
    }

    /// The latest time whose grid points are known at the event at `t`: an external plant
    /// is known at samples only, where its grid points lie (within rounding).
    fn recorded_by(&self, t: f64) -> f64 {
        match self.plant {
            Some(_) => t + 1e-9 * self.clock.period.max(t),
            None => t,
        }
    }

    /// The trace of the run that ended as `stopped` says (none: finished), its counters
    /// filled in.
    pub(super) fn finish(mut self, stopped: Option<String>) -> Trace {
        self.trace.interrupted = self.stop.load(Ordering::Relaxed);
        let plant_dropped = self.plant.as_ref().map_or(0, |p| p.dropped);
        count_up(
            &mut self.trace,
            &self.player,
            self.mail.dropped(),
            plant_dropped,
        );
        self.trace.wall_seconds = self.started.elapsed().as_secs_f64();
        // the last round's messages (their senders are finishing too)
        if stopped.is_none() {
            let inbox = Inbox {
                mail: &mut self.mail,
                held: &mut self.held,
                trace: &mut self.trace,
            };
            self.pace.after_run(self.s, inbox);
        }
        self.trace.stopped = stopped;
        self.trace
    }
}

impl<G: Game, D: PlayerDynamics> Regime<()> for Sampler<'_, G, D> {
    type Stop = Halt;

    fn at_event(&mut self, t: f64, _: &mut ()) -> Result<(), Halt> {
        if self.clock.samples_at(self.s) {
            self.sample(t)?;
            self.s += 1;
        }
        let (state, by) = (self.player.state(), self.recorded_by(t));
        self.rows.through(by, state, &mut self.trace)?;
        if let Some(d) = self.rows.durable.as_mut() {
            let sent = self.out.recent.as_ref();
            d.checkpoint(t, (&self.player, &self.held, sent), &mut self.trace)?;
        }
        if let Some(plant) = self.plant.as_ref() {
            let (span, end) = ((t, self.clock.instant(self.s)), t >= self.clock.t_end);
            plant.actuate(self.s - 1, span, self.player.input(), end)?;
        }
        Ok(())
    }

    fn next_event(&self) -> f64 {
        self.clock.instant(self.s)
    }

    fn start(&self) -> f64 {
        self.begun_at
    }

    fn advance(&mut self, t: f64, t_next: f64, _: &mut ()) -> Result<(), Halt> {
        let span = (t, t_next, self.recorded_by(t) - t);
        let advanced = self
            .rows
            .advance(&mut self.player, span, self.stop, &mut self.trace)?;
        if let Err(reason) = advanced {
            let shown = self.trace.rows.len() / self.player.state().len();
            self.trace.times.truncate(shown);
            self.trace.reason = Some(reason.clone());
            return Err(Halt::Stopped(reason.to_string()));
        }
        Ok(())
    }
}
