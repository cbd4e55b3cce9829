//! What an agent receives: messages checked on the wire ([`crate::wire::Receiver`]), then
//! held in its row of the network's [`HeldInbox`] when their time comes: in lockstep, in
//! order of sequence number up to what the next sample needs (those that run ahead wait in
//! a queue, and one waited for too long is asked for again: [`Recovery`]); on the wall clock,
//! once their injected delay has passed, unless the injected loss drops them.

use crate::error::{AgentError, MAX_QUEUED, Patience, next_or_stop};
use crate::trace::Trace;
use crate::wire::{DropCounts, Message, Receiver};
use nashflow::graph::Player;
use nashflow::sampled::{Channel, HeldInbox};
use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc;
use std::time::Instant;

/// A message's bytes as a subscriber got them: sender (0-based), bytes, arrival.
pub(crate) type Arrival = (usize, Vec<u8>, Instant);

/// Lockstep: asks an in-neighbour again for the messages a receiver has waited for, its
/// answers delivered as if they had come on the wire.
pub(crate) struct Recovery {
    session: zenoh::Session,
    run: String,
    tx: mpsc::Sender<Arrival>,
}

impl Recovery {
    /// Asks over `session`, in run `run`, the answers into `tx` (the mailbox's channel).
    pub(crate) fn new(session: zenoh::Session, run: String, tx: mpsc::Sender<Arrival>) -> Self {
        Recovery { session, run, tx }
    }

    /// Asks sender `k` for its messages from number `from` on (the answers come later, on
    /// the mailbox's channel; copies of messages already held are dropped).
    pub(crate) fn ask(&self, k: Player, from: u64) {
        use zenoh::Wait;
        let tx = self.tx.clone();
        let key = crate::net::recent_key(&self.run, k.index() + 1);
        let _ = self
            .session
            .get(format!("{key}?from={from}"))
            // every reply, not the newest on the key only (zenoh's default consolidation)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(std::time::Duration::from_millis(500))
            .callback(move |reply| {
                if let Ok(sample) = reply.result() {
                    let bytes = sample.payload().to_bytes().into_owned();
                    let _ = tx.send((k.index(), bytes, Instant::now()));
                }
            })
            .wait();
    }
}

/// One agent's incoming messages.
pub(crate) struct Mailbox {
    rx: mpsc::Receiver<Arrival>,
    receiver: Receiver,
    /// Lockstep: per sender, messages ahead of the next sample's need, by sequence number.
    queues: Vec<BTreeMap<u64, Message>>,
    /// Lockstep: per sender, the last sequence number held.
    newest: Vec<u64>,
    /// Wall clock: messages waiting out their injected delay, with the logical time they
    /// become usable.
    pending: Vec<(f64, Message)>,
    /// The loss and delay `[network]` injects at this receiver (wall clock), one link per
    /// sender, its streams offset by the receiver's 1-based index.
    injected: Channel,
    me: Player,
    /// Per sender, the latest send time seen (wall clock).
    last_sent: Vec<f64>,
    /// How long it waits for a message.
    patience: Patience,
    /// Lockstep: how it asks a sender again for a message it has waited for.
    recovery: Option<Recovery>,
}

/// Lockstep: how long a receiver waits for a message before it asks its sender again (and
/// again after as long, until its patience runs out).
const ASK_AGAIN: std::time::Duration = std::time::Duration::from_millis(500);

impl Mailbox {
    pub fn new(
        (rx, receiver): (mpsc::Receiver<Arrival>, Receiver),
        (injected, recovery): (Channel, Option<Recovery>),
        me: Player,
        patience: Patience,
    ) -> Self {
        let players = receiver.players();
        Mailbox {
            rx,
            receiver,
            queues: vec![BTreeMap::new(); players],
            newest: vec![0; players],
            pending: Vec::new(),
            injected,
            me,
            last_sent: vec![f64::NEG_INFINITY; players],
            patience,
            recovery,
        }
    }

    /// The latest send time seen from sender `k` (1-based), −∞ before any.
    pub fn last_sent(&self, k: usize) -> f64 {
        self.last_sent
            .get(k.wrapping_sub(1))
            .copied()
            .unwrap_or(f64::NEG_INFINITY)
    }

    /// Resumed from a checkpoint that held message `seq` of sender `k`: the messages before
    /// it are done with (dropped as stale if they come again), the next one awaited.
    pub fn resume_after(&mut self, k: Player, seq: u64) {
        self.newest[k.index()] = seq;
        self.receiver.seen(k.index() as u32 + 1, seq);
    }

    /// What the wire checks dropped.
    pub fn dropped(&self) -> DropCounts {
        self.receiver.dropped()
    }

    /// Lockstep: holds, from each of `senders`, every message up to number `needed`, waiting
    /// for them at most the peer patience ([`Patience::peer`]) each, or until `stop` is set.
    pub fn lockstep(
        &mut self,
        needed: u64,
        senders: &[Player],
        held: &mut HeldInbox,
        trace: &mut Trace,
        stop: &AtomicBool,
    ) -> Result<(), AgentError> {
        for &k in senders {
            let i = k.index();
            while self.newest[i] < needed {
                let Some(msg) = self.queues[i].remove(&(self.newest[i] + 1)) else {
                    let silent = || AgentError::Silent {
                        player: self.me.index() + 1,
                        what: format!("no message {} from player {}", self.newest[i] + 1, i + 1),
                        secs: self.patience.peer().as_secs(),
                    };
                    let got = self.next_from(k, stop)?.ok_or_else(silent)?;
                    self.queue(got)?;
                    continue;
                };
                self.newest[i] = msg.seq;
                hold(held, k, self.me, &msg, trace);
            }
        }
        Ok(())
    }

    /// Lockstep: the next arrival, within the peer patience; after each [`ASK_AGAIN`] of
    /// silence sender `k` is asked again for the message awaited from it (lost on the way,
    /// or sent while this agent was down).
    fn next_from(&self, k: Player, stop: &AtomicBool) -> Result<Option<Arrival>, AgentError> {
        let deadline = Instant::now() + self.patience.peer();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let slice = match &self.recovery {
                Some(_) => left.min(ASK_AGAIN),
                None => left,
            };
            if let Some(got) = next_or_stop(&self.rx, slice, stop)? {
                return Ok(Some(got));
            }
            match &self.recovery {
                Some(recovery) if !left.is_zero() => {
                    recovery.ask(k, self.newest[k.index()] + 1);
                }
                _ => return Ok(None),
            }
        }
    }

    /// Lockstep, after the last sample: counts the last messages of `senders` (up to number
    /// `last`) as they come, so that every message sent is accounted for at a receiver.
    pub fn drain(&mut self, last: u64, senders: &[Player], trace: &mut Trace) {
        for &k in senders {
            let i = k.index();
            while self.newest[i] < last {
                if let Some(msg) = self.queues[i].remove(&(self.newest[i] + 1)) {
                    self.newest[i] = msg.seq;
                    trace.received += 1;
                    continue;
                }
                let Ok(got) = self.rx.recv_timeout(self.patience.own()) else {
                    return;
                };
                if self.queue(got).is_err() {
                    return;
                }
            }
        }
    }

    /// Wall clock, at logical time `t` of a run that started at `start` at `speed`: takes
    /// what arrived (dropping the injected losses, delaying the rest) and holds what is due.
    pub fn wall(
        &mut self,
        t: f64,
        start: Instant,
        speed: f64,
        held: &mut HeldInbox,
        trace: &mut Trace,
    ) {
        while let Ok((k, bytes, when)) = self.rx.try_recv() {
            let Ok(msg) = self.receiver.accept(k as u32 + 1, &bytes) else {
                continue; // dropped and counted by the receiver
            };
            trace.arrived += 1;
            self.last_sent[k] = self.last_sent[k].max(msg.t);
            if self.injected.lost(k) {
                trace.lost += 1;
                continue;
            }
            let logical = when.saturating_duration_since(start).as_secs_f64() * speed;
            self.pending.push((logical + self.injected.delay(), msg));
        }
        let due = t + 64.0 * f64::EPSILON * t.abs().max(1.0);
        let me = self.me;
        self.pending.retain(|(usable, msg)| {
            if *usable > due {
                return true;
            }
            hold(held, Player::new(msg.from as usize - 1), me, msg, trace);
            false
        });
    }

    /// Checks a message and queues it by sequence number (lockstep).
    fn queue(&mut self, (k, bytes, _): Arrival) -> Result<(), AgentError> {
        // a message asked for again may come after later ones
        let (newest, queued) = (self.newest[k], &self.queues[k]);
        let done = |seq: u64| seq <= newest || queued.contains_key(&seq);
        let Ok(msg) = self.receiver.accept_unordered(k as u32 + 1, &bytes, done) else {
            return Ok(()); // dropped and counted by the receiver
        };
        if self.queues[k].len() >= MAX_QUEUED {
            return Err(AgentError::Silent {
                player: self.me.index() + 1,
                what: format!("player {} ran more than {MAX_QUEUED} messages ahead", k + 1),
                secs: self.patience.peer().as_secs(),
            });
        }
        self.queues[k].insert(msg.seq, msg);
        Ok(())
    }
}

/// Holds `msg` from `k` in `me`'s row of `held`, counted as received or stale.
fn hold(held: &mut HeldInbox, k: Player, me: Player, msg: &Message, trace: &mut Trace) {
    let mut values = Vec::with_capacity(msg.x.len() + msg.xhat.len());
    values.extend_from_slice(&msg.x);
    values.extend_from_slice(&msg.xhat);
    if held.receive(k, me, msg.seq, msg.t, &values) {
        trace.received += 1;
    } else {
        trace.stale += 1;
    }
}
