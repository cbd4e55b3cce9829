//! An agent's zenoh side: its session, subscribers, publisher and liveliness, and the wait
//! for its out-neighbours to listen.

use super::AgentArgs;
use crate::error::AgentError;
use crate::mailbox::Recovery;
use crate::net::{self, NetError, Unmet};
use crate::trace::HeldMessage;
use crate::wire::{FORMAT_VERSION, Message};
use nashflow::graph::Player;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;
use zenoh::Wait;

/// An agent's zenoh side, held for the whole run: its session, its subscribers to its
/// in-neighbours' messages (which arrive on [`Wires::messages`] as (sender index, bytes,
/// arrival)), its liveliness token, and its subscriber to the run's players' liveliness (on
/// [`Wires::live`] as (player, gone, when)).
pub(super) struct Links {
    pub(super) session: zenoh::Session,
    subscribers: Subscribers,
    _token: zenoh::liveliness::LivelinessToken,
    _liveliness: zenoh::pubsub::Subscriber<()>,
    /// Its clock, for peers that measure their offset from it (with a collector).
    _clock: Option<zenoh::query::Queryable<()>>,
    /// Lockstep: its last messages, for receivers that ask again.
    _answers: Option<zenoh::query::Queryable<()>>,
}

/// How an agent's messages go out, with the congestion control its clock wants.
///
/// Across machines (a run with a collector) each message is a plain put on the agent's key:
/// after a link was cut and opened again, a declared publisher whose session had lost every
/// peer was seen to put nothing more on the new link (zenoh 1.10.2 over TLS, the namespace
/// test of a cut link; its TLS link is unsound when a link fails, eclipse-zenoh/zenoh#2557,
/// which may be the cause), while a plain put is routed afresh. On one machine, where no link
/// is cut, the declared publisher is kept: it is about a fifth faster in lockstep.
pub(super) enum Publishing {
    /// A declared publisher (one machine).
    Declared(zenoh::pubsub::Publisher<'static>),
    /// A plain put per message (across machines).
    Plain {
        /// The session.
        session: zenoh::Session,
        /// The agent's key.
        key: zenoh::key_expr::KeyExpr<'static>,
        /// What a full queue does.
        congestion: zenoh::qos::CongestionControl,
    },
}

impl Publishing {
    /// Puts `bytes` on the agent's key.
    pub(super) fn put(&self, bytes: Vec<u8>) -> zenoh::Result<()> {
        match self {
            Publishing::Declared(publisher) => publisher.put(bytes).wait(),
            Publishing::Plain {
                session,
                key,
                congestion,
            } => session
                .put(key, bytes)
                .congestion_control(*congestion)
                .wait(),
        }
    }
}

/// Lockstep: the agent's last messages, answered to an out-neighbour that asks for them
/// ([`net::recent_key`]), and kept in its checkpoint. A restarted agent resumes from its
/// checkpoint and needs what was sent while it was down; a killed agent's last puts may die
/// in its process before they reach the wire, and its messages put before a neighbour's link
/// to it came back are lost on the way. No sender can be further ahead of a receiver than its
/// distance to the sender plus the sample it was in (each sample waits for the messages
/// due), which bounds how many are kept.
#[derive(Clone)]
pub(super) struct Recent {
    sent: Arc<Mutex<std::collections::VecDeque<HeldMessage>>>,
    keep: usize,
}

impl Recent {
    /// Keeps the last `keep` messages.
    fn new(keep: usize) -> Recent {
        let sent = std::collections::VecDeque::with_capacity(keep);
        Recent {
            sent: Arc::new(Mutex::new(sent)),
            keep,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, std::collections::VecDeque<HeldMessage>> {
        self.sent.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Keeps message `seq` of `from`, sent at `t` with `content`, as the newest (the oldest
    /// one's buffer reused).
    pub(super) fn record(&self, (from, seq, t): (u32, u64, f64), content: &[f64]) {
        let mut sent = self.lock();
        let mut slot = match sent.len() >= self.keep {
            true => sent.pop_front().unwrap_or_default(),
            false => HeldMessage::default(),
        };
        (slot.from, slot.seq, slot.t) = (from, seq, t);
        slot.content.clear();
        slot.content.extend_from_slice(content);
        sent.push_back(slot);
    }

    /// The messages kept, oldest first, into `out` (its buffers reused).
    pub(super) fn copy_into(&self, out: &mut Vec<HeldMessage>) {
        let sent = self.lock();
        out.resize_with(sent.len(), HeldMessage::default);
        for (to, from) in out.iter_mut().zip(sent.iter()) {
            (to.from, to.seq, to.t) = (from.from, from.seq, from.t);
            to.content.clear();
            to.content.extend_from_slice(&from.content);
        }
    }

    /// Answers queries on `key` with the messages kept from the one asked for on (`from=S`),
    /// each as run `run` with decisions in R^`m` puts it on the wire.
    fn serve(
        &self,
        session: &zenoh::Session,
        key: String,
        (run, m): (String, usize),
    ) -> zenoh::Result<zenoh::query::Queryable<()>> {
        let sent = self.sent.clone();
        session
            .declare_queryable(key)
            .callback(move |query| {
                let from = query.parameters().get("from");
                let Some(from) = from.and_then(|v| v.parse::<u64>().ok()) else {
                    return;
                };
                let again: Vec<Vec<u8>> = {
                    let sent = sent.lock().unwrap_or_else(|e| e.into_inner());
                    let kept = sent.iter().filter(|msg| msg.seq >= from);
                    kept.map(|msg| wire_message(&run, m, msg).encode())
                        .collect()
                };
                for bytes in again {
                    let _ = query.reply(query.key_expr().clone(), bytes).wait();
                }
            })
            .wait()
    }
}

/// `msg` as the wire carries it in run `run`, decisions in R^`m`.
pub(super) fn wire_message(run: &str, m: usize, msg: &HeldMessage) -> Message {
    Message {
        version: FORMAT_VERSION,
        run: run.to_owned(),
        from: msg.from,
        seq: msg.seq,
        t: msg.t,
        x: msg.content[..m.min(msg.content.len())].to_vec(),
        xhat: msg.content[m.min(msg.content.len())..].to_vec(),
    }
}

/// How many messages a sender `me` keeps for its `receivers` (lockstep): the longest of
/// their shortest paths to it in `graph`, plus the samples a receiver may be in or behind.
fn messages_to_keep(graph: &nashflow::graph::Digraph, me: Player, receivers: &[Player]) -> usize {
    // breadth first from `me` against the arrows: how far each player is from `me`
    let mut far = vec![usize::MAX; graph.players()];
    let mut queue = std::collections::VecDeque::from([me]);
    far[me.index()] = 0;
    while let Some(p) = queue.pop_front() {
        for (k, _) in graph.in_neighbours(p) {
            if far[k.index()] == usize::MAX {
                far[k.index()] = far[p.index()] + 1;
                queue.push_back(k);
            }
        }
    }
    let longest = receivers
        .iter()
        .map(|r| far[r.index()])
        .filter(|&d| d != usize::MAX);
    longest.max().unwrap_or(0) + 4
}

/// The subscribers to the in-neighbours' messages, by sender.
type Subscribers = Arc<Mutex<Vec<(Player, zenoh::pubsub::Subscriber<()>)>>>;

/// The players' comings and goings, as (player, gone, when).
type Comings = mpsc::Receiver<(usize, bool, Instant)>;

/// Where a subscriber puts the messages it receives: (sender index, bytes, arrival).
type Inbound = mpsc::Sender<(usize, Vec<u8>, Instant)>;

/// Subscribes to sender `k`'s messages, into `tx`.
fn subscribe(
    session: &zenoh::Session,
    run: &str,
    k: Player,
    tx: Inbound,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    session
        .declare_subscriber(net::message_key(run, k.index() + 1))
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes().into_owned();
            let _ = tx.send((k.index(), bytes, Instant::now()));
        })
        .wait()
}

/// A thread that subscribes afresh to a sender that comes back after falling silent (its
/// token gone, then declared again): told of the players' comings and goings, as (player,
/// gone), on the returned channel, and ending with it. After a link is cut and opened again,
/// zenoh was seen to carry the sender's token again but not always its messages (over TLS,
/// whose link is unsound when it fails: eclipse-zenoh/zenoh#2557); a new declaration of the
/// subscriber restored them in some of those runs.
fn resubscriber(
    session: &zenoh::Session,
    run: &str,
    subscribers: &Subscribers,
    tx: Inbound,
) -> mpsc::Sender<(usize, bool)> {
    let (heal, events) = mpsc::channel::<(usize, bool)>();
    let (session, run, subscribers) = (session.clone(), run.to_owned(), subscribers.clone());
    std::thread::spawn(move || {
        let mut silent = std::collections::BTreeSet::new();
        for (k, gone) in events {
            if gone {
                silent.insert(k);
                continue;
            }
            if !silent.remove(&k) {
                continue;
            }
            let mut subs = subscribers.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(at) = subs.iter().position(|(p, _)| p.index() + 1 == k) {
                // the old one first: while the session holds a subscriber on a key, a second
                // one on it is not declared to the peers
                let (sender, old) = subs.swap_remove(at);
                drop(old);
                if let Ok(fresh) = subscribe(&session, &run, sender, tx.clone()) {
                    subs.push((sender, fresh));
                }
            }
        }
    });
    heal
}

/// Subscribes to the run's players' liveliness: their comings and goings arrive on the
/// returned channel as (player, gone, when) and, on the wall clock, go to `heal` too (a
/// [`resubscriber`]).
fn watch_liveliness(
    session: &zenoh::Session,
    run: &str,
    heal: Option<mpsc::Sender<(usize, bool)>>,
) -> zenoh::Result<(zenoh::pubsub::Subscriber<()>, Comings)> {
    let (live_tx, live) = mpsc::channel();
    let liveliness = session
        .liveliness()
        .declare_subscriber(net::ready_keys(run))
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            if let Some(k) = key.rsplit('/').next().and_then(|k| k.parse::<usize>().ok()) {
                let gone = sample.kind() == zenoh::sample::SampleKind::Delete;
                let _ = live_tx.send((k, gone, Instant::now()));
                if let Some(heal) = &heal {
                    let _ = heal.send((k, gone));
                }
            }
        })
        .wait()?;
    Ok((liveliness, live))
}

/// What the sample loop reads and writes through the [`Links`]: the messages that arrive,
/// the publisher of its own, and the players' comings and goings.
pub(super) struct Wires {
    pub(super) messages: mpsc::Receiver<(usize, Vec<u8>, Instant)>,
    pub(super) publisher: Publishing,
    pub(super) live: Comings,
    /// Lockstep: the messages kept for an out-neighbour that asks again.
    pub(super) recent: Option<Recent>,
    /// Lockstep: how to ask an in-neighbour again.
    pub(super) recovery: Option<Recovery>,
}

impl Links {
    /// Stops taking messages: every subscriber goes.
    pub(super) fn unsubscribe(&self) {
        self.subscribers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
    }

    /// Opens the session `args` give, subscribes to the messages of the in-neighbours of
    /// `me` in `graph` (decisions in R^`dim`), and declares the agent's publisher, what it
    /// keeps and asks for again (lockstep) or how it heals a link (wall clock), its clock
    /// (with a collector) and its token (after the rest, so that a sender that sees the token
    /// knows it is heard).
    pub(super) fn open(
        args: &AgentArgs,
        (graph, dim): (&nashflow::graph::Digraph, usize),
        me: Player,
    ) -> Result<(Links, Wires), AgentError> {
        let senders: Vec<Player> = graph.in_neighbours(me).map(|(k, _)| k).collect();
        let mut config = net::config(&args.listen, &args.connect, &args.secret)?;
        if let Some(tls) = &args.tls {
            config = net::with_tls(config, tls)?;
        }
        if args.collector && matches!(args.clock, super::Clock::Wall { .. }) {
            config = net::with_lease(config, net::LINK_LEASE_MS)?;
        }
        let session = net::open(config)?;
        let (tx, messages) = mpsc::channel();
        let mut subscribers = Vec::new();
        for &k in &senders {
            subscribers.push((
                k,
                subscribe(&session, &args.run, k, tx.clone()).map_err(zerr)?,
            ));
        }
        let subscribers = Arc::new(Mutex::new(subscribers));
        let again = Again::declare(&session, args, (graph, dim, me), (&subscribers, tx))?;
        let publisher = publisher(&session, args)?;
        let clock = match args.collector {
            true => {
                let name = crate::deploy::certs::player_name(args.player);
                Some(
                    crate::offset::serve(&session, net::clock_key(&args.run, &name))
                        .map_err(zerr)?,
                )
            }
            false => None,
        };
        let token = session
            .liveliness()
            .declare_token(net::ready_key(&args.run, args.player))
            .wait()
            .map_err(zerr)?;
        let (liveliness, live) = watch_liveliness(&session, &args.run, again.heal).map_err(zerr)?;
        let links = Links {
            session,
            subscribers,
            _token: token,
            _liveliness: liveliness,
            _clock: clock,
            _answers: again.answers,
        };
        let wires = Wires {
            messages,
            publisher,
            live,
            recent: again.recent,
            recovery: again.recovery,
        };
        Ok((links, wires))
    }
}

fn zerr(e: zenoh::Error) -> AgentError {
    AgentError::Net(NetError::Zenoh(e.to_string()))
}

/// The agent's publisher, with the congestion control its clock wants: lockstep needs every
/// message, so a full queue makes the sender wait; on the wall clock the newest message is
/// all a receiver uses, and a sender waiting on a cut link would fall behind its clock and
/// starve its other links, so a full queue drops.
fn publisher(session: &zenoh::Session, args: &AgentArgs) -> Result<Publishing, AgentError> {
    let congestion = match args.clock {
        super::Clock::Lockstep => zenoh::qos::CongestionControl::Block,
        super::Clock::Wall { .. } => zenoh::qos::CongestionControl::Drop,
    };
    let key = zenoh::key_expr::KeyExpr::try_from(net::message_key(&args.run, args.player))
        .map_err(zerr)?;
    Ok(match args.collector {
        true => Publishing::Plain {
            session: session.clone(),
            key,
            congestion,
        },
        false => Publishing::Declared(
            session
                .declare_publisher(key)
                .congestion_control(congestion)
                .wait()
                .map_err(zerr)?,
        ),
    })
}

/// How an agent gets a message again: in lockstep it keeps its last ones and answers for
/// them, and asks its in-neighbours for theirs; on the wall clock it subscribes afresh to a
/// sender that comes back.
struct Again {
    recent: Option<Recent>,
    recovery: Option<Recovery>,
    answers: Option<zenoh::query::Queryable<()>>,
    heal: Option<mpsc::Sender<(usize, bool)>>,
}

impl Again {
    /// Player `me`'s in `graph` (decisions in R^`dim`), its answers declared on `session`;
    /// on the wall clock resubscribing `subscribers`; either way into `tx`.
    fn declare(
        session: &zenoh::Session,
        args: &AgentArgs,
        (graph, dim, me): (&nashflow::graph::Digraph, usize, Player),
        (subscribers, tx): (&Subscribers, Inbound),
    ) -> Result<Again, AgentError> {
        if let super::Clock::Wall { .. } = args.clock {
            let heal = resubscriber(session, &args.run, subscribers, tx);
            return Ok(Again {
                recent: None,
                recovery: None,
                answers: None,
                heal: Some(heal),
            });
        }
        let receivers = super::receivers_of(graph, me);
        let recent = Recent::new(messages_to_keep(graph, me, &receivers));
        let key = net::recent_key(&args.run, args.player);
        let answers = recent.serve(session, key, (args.run.clone(), dim));
        let (session, run) = (session.clone(), args.run.clone());
        Ok(Again {
            answers: Some(answers.map_err(zerr)?),
            recent: Some(recent),
            recovery: Some(Recovery::new(session, run, tx)),
            heal: None,
        })
    }
}

/// Waits until every out-neighbour has declared its subscribers (its liveliness token).
pub(super) fn wait_for_receivers(
    session: &zenoh::Session,
    args: &AgentArgs,
    receivers: &[Player],
    stop: &AtomicBool,
) -> Result<(), AgentError> {
    let keys = receivers
        .iter()
        .map(|p| net::ready_key(&args.run, p.index() + 1))
        .collect();
    let query = net::ready_keys(&args.run);
    let patience = args.patience.own();
    net::wait_for_tokens(session, (&query, keys), patience, stop).map_err(|unmet| match unmet {
        Unmet::Stopped => AgentError::Interrupted,
        Unmet::Missing(missing) => {
            let missing: Vec<&str> = missing
                .iter()
                .filter_map(|k| k.rsplit('/').next())
                .collect();
            AgentError::Silent {
                player: args.player,
                what: format!("players {missing:?} did not come up"),
                secs: patience.as_secs(),
            }
        }
    })
}
