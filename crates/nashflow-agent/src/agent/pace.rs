//! How an agent's samples are paced: the clock trait, in lockstep and on the wall clock.
//!
//! **Lockstep** waits, before sample s, for every message its in-neighbours sent at a sample
//! before s (⌈s/every⌉ of them, every the samples per message), and after the last sample for
//! the last round, so that every message sent is counted at a receiver. **Wall clock** sleeps
//! until sample s's real instant, start + s·T_c/R, counts a sample it reaches more than a
//! period late as an overrun, and holds what arrived by then; it has a logical "now", so a
//! killed agent can resume there.

use super::{Clock, instant_of, note_liveliness, real_time};
use crate::error::AgentError;
use crate::mailbox::Mailbox;
use crate::trace::Trace;
use nashflow::graph::Player;
use nashflow::sampled::HeldInbox;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc;
use std::time::Instant;

/// What a pace reads and fills at a sample: the mailbox, the held messages, the trace.
pub(super) struct Inbox<'a> {
    pub(super) mail: &'a mut Mailbox,
    pub(super) held: &'a mut HeldInbox,
    pub(super) trace: &'a mut Trace,
}

/// How an agent keeps time.
pub(super) trait Pace {
    /// Waits until sample `s` at logical time `t` may be taken, holding what has come.
    ///
    /// # Errors
    /// A sender silent for too long, or [`AgentError::Interrupted`].
    fn before_sample(&mut self, s: u64, t: f64, inbox: Inbox<'_>) -> Result<(), AgentError>;

    /// After a run that finished with `s` samples taken.
    fn after_run(&mut self, s: u64, inbox: Inbox<'_>);

    /// The logical time now, for a clock that has one (where a killed agent resumes).
    fn logical_now(&self) -> Option<f64>;
}

/// Sample by sample, waiting for every message due.
struct Lockstep<'a> {
    /// Samples per message.
    every: u64,
    /// The in-neighbours.
    senders: Vec<Player>,
    /// The interrupt flag, looked at while waiting.
    stop: &'a AtomicBool,
}

impl Pace for Lockstep<'_> {
    fn before_sample(&mut self, s: u64, _: f64, inbox: Inbox<'_>) -> Result<(), AgentError> {
        // every message sent at samples 0..s−1: ⌈s/every⌉ of them
        let needed = s.div_ceil(self.every);
        let Inbox { mail, held, trace } = inbox;
        mail.lockstep(needed, &self.senders, held, trace, self.stop)
    }

    fn after_run(&mut self, s: u64, inbox: Inbox<'_>) {
        inbox
            .mail
            .drain(s.div_ceil(self.every), &self.senders, inbox.trace);
    }

    fn logical_now(&self) -> Option<f64> {
        None
    }
}

/// Real time: sample s at `start` + s·T_c/`speed`.
struct Wall<'a> {
    /// The run's start.
    start: Instant,
    /// Logical seconds per real second.
    speed: f64,
    /// The controller period T_c.
    period: f64,
    /// A sender whose last message was sent at or after this time finished, not failed.
    last_round: f64,
    /// The in-neighbours.
    senders: Vec<Player>,
    /// The players' comings and goings, as (player, gone, when).
    live: mpsc::Receiver<(usize, bool, Instant)>,
    /// Set when the agent is told to stop.
    stop: &'a AtomicBool,
}

impl Pace for Wall<'_> {
    fn before_sample(&mut self, _: u64, t: f64, inbox: Inbox<'_>) -> Result<(), AgentError> {
        let at = self.start + real_time(t, self.speed);
        // in slices, so that a stop is heard however long the wait
        while let Some(wait) = at
            .checked_duration_since(Instant::now())
            .filter(|w| !w.is_zero())
        {
            if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Err(AgentError::Interrupted);
            }
            std::thread::sleep(wait.min(std::time::Duration::from_millis(100)));
        }
        if Instant::now().saturating_duration_since(at) > real_time(self.period, self.speed) {
            inbox.trace.overruns += 1;
        }
        let Inbox { mail, held, trace } = inbox;
        mail.wall(t, self.start, self.speed, held, trace);
        while let Ok((k, gone, _)) = self.live.try_recv() {
            let finished = mail.last_sent(k) >= self.last_round;
            if !(gone && finished) {
                note_liveliness(trace, &self.senders, k, gone, t);
            }
        }
        Ok(())
    }

    fn after_run(&mut self, _: u64, _: Inbox<'_>) {}

    fn logical_now(&self) -> Option<f64> {
        Some(self.start.elapsed().as_secs_f64() * self.speed)
    }
}

/// The pace of `clock` for a controller of period T_c whose senders' last round is sent at or
/// after `last_round`, sending every `every` samples; `senders` are the in-neighbours, `live`
/// their comings and goings.
pub(super) fn pace_for<'a>(
    clock: Clock,
    (period, last_round, every): (f64, f64, u64),
    (senders, live): (Vec<Player>, mpsc::Receiver<(usize, bool, Instant)>),
    stop: &'a AtomicBool,
) -> Box<dyn Pace + 'a> {
    match clock {
        Clock::Lockstep => Box::new(Lockstep {
            every,
            senders,
            stop,
        }),
        Clock::Wall { start_ms, speed } => Box::new(Wall {
            start: instant_of(start_ms),
            speed,
            period,
            last_round,
            senders,
            live,
            stop,
        }),
    }
}
