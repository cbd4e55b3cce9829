//! An agent's zenoh side: its session, subscribers, publisher and liveliness, and the wait
//! for its out-neighbours to listen.

use super::AgentArgs;
use crate::error::{AgentError, PATIENCE};
use crate::net::{self, NetError, Unmet};
use nashflow::graph::Player;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc;
use std::time::Instant;
use zenoh::Wait;

/// An agent's zenoh side, held for the whole run: its session, its subscribers to its
/// in-neighbours' messages (which arrive on [`Wires::messages`] as (sender index, bytes,
/// arrival)), its liveliness token, and its subscriber to the run's players' liveliness (on
/// [`Wires::live`] as (player, gone, when)).
pub(super) struct Links {
    pub(super) session: zenoh::Session,
    pub(super) subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _token: zenoh::liveliness::LivelinessToken,
    _liveliness: zenoh::pubsub::Subscriber<()>,
    /// Its clock, for peers that measure their offset from it (with a collector).
    _clock: Option<zenoh::query::Queryable<()>>,
}

/// What the sample loop reads and writes through the [`Links`]: the messages that arrive,
/// the publisher of its own, and the players' comings and goings.
pub(super) struct Wires {
    pub(super) messages: mpsc::Receiver<(usize, Vec<u8>, Instant)>,
    pub(super) publisher: zenoh::pubsub::Publisher<'static>,
    pub(super) live: mpsc::Receiver<(usize, bool, Instant)>,
}

impl Links {
    /// Opens the session `args` give, subscribes to the messages of `senders`, and declares
    /// the agent's publisher, its clock (with a collector) and its token (after the rest, so
    /// that a sender that sees the token knows it is heard).
    pub(super) fn open(args: &AgentArgs, senders: &[Player]) -> Result<(Links, Wires), AgentError> {
        let mut config = net::config(&args.listen, &args.connect, &args.secret)?;
        if let Some(tls) = &args.tls {
            config = net::with_tls(config, tls)?;
        }
        let session = net::open(config)?;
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
        // lockstep needs every message, so a full queue makes the sender wait; on the wall
        // clock the newest message is all a receiver uses, and a sender waiting on a cut link
        // would fall behind its clock and starve its other links, so a full queue drops
        let congestion = match args.clock {
            super::Clock::Lockstep => zenoh::qos::CongestionControl::Block,
            super::Clock::Wall { .. } => zenoh::qos::CongestionControl::Drop,
        };
        let publisher = session
            .declare_publisher(net::message_key(&args.run, args.player))
            .congestion_control(congestion)
            .wait()
            .map_err(zerr)?;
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
        let links = Links {
            session,
            subscribers,
            _token: token,
            _liveliness: liveliness,
            _clock: clock,
        };
        Ok((
            links,
            Wires {
                messages,
                publisher,
                live,
            },
        ))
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
    net::wait_for_tokens(session, (&query, keys), PATIENCE, stop).map_err(|unmet| match unmet {
        Unmet::Stopped => AgentError::Interrupted,
        Unmet::Missing(missing) => {
            let missing: Vec<&str> = missing
                .iter()
                .filter_map(|k| k.rsplit('/').next())
                .collect();
            AgentError::Silent {
                player: args.player,
                what: format!("players {missing:?} did not come up"),
                secs: PATIENCE.as_secs(),
            }
        }
    })
}
