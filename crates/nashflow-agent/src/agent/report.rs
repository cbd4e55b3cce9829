//! An agent's side of the run's collector ([`crate::collect`]), in a run on separate
//! machines: its clock's offsets from its out-neighbours and the collector, the wall clock's
//! start the collector announces (read off the collector's clock, [`crate::offset`]), and its
//! trace handed over when it is done.

use super::AgentArgs;
use super::clock::now_ms;
use crate::deploy::certs::{COLLECTOR_NAME, player_name};
use crate::error::AgentError;
use crate::net::{self, NetError, Unmet};
use crate::offset::{self, ClockOffset};
use crate::trace::Trace;
use nashflow::graph::Player;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// How long an agent waits for the collector's receipt of its trace before it sends it again.
const RECEIPT_WAIT: Duration = Duration::from_secs(10);

/// How often an agent sends its trace before it gives up.
const DELIVERIES: usize = 3;

/// Waits for the collector's token, for at most the agent's patience.
fn collector_up(
    session: &zenoh::Session,
    args: &AgentArgs,
    stop: &AtomicBool,
) -> Result<(), AgentError> {
    let (key, patience) = (net::collector_key(&args.run), args.patience.own());
    net::wait_for_tokens(session, (&key, vec![key.clone()]), patience, stop).map_err(|unmet| {
        match unmet {
            Unmet::Stopped => AgentError::Interrupted,
            Unmet::Missing(_) => AgentError::Silent {
                player: args.player,
                what: "the collector did not come up".into(),
                secs: patience.as_secs(),
            },
        }
    })
}

/// The clocks of `receivers` (which are up) and of the collector, as offsets from this one;
/// a peer that answers no probe is left out.
pub(super) fn offsets(
    session: &zenoh::Session,
    args: &AgentArgs,
    receivers: &[Player],
    stop: &AtomicBool,
) -> Result<Vec<ClockOffset>, AgentError> {
    collector_up(session, args, stop)?;
    let names = receivers
        .iter()
        .map(|p| player_name(p.index() + 1))
        .chain(std::iter::once(COLLECTOR_NAME.to_owned()));
    Ok(names
        .filter_map(|name| offset::measure(session, &net::clock_key(&args.run, &name), &name))
        .collect())
}

/// The wall clock's start on this machine's clock, in ms since the Unix epoch: the start the
/// collector announces once every player is up, on its clock, less the collector's offset
/// from this one (`collector`, measured by [`offsets`]). An answer further ahead than the
/// agent's patience is not taken (it would park the agent; u64::MAX once did for good); one
/// in the past is checked against the run's length by the caller.
///
/// # Errors
/// No start within the agent's patience (the collector waits for every player), naming the
/// answers not taken, or told to stop.
pub(super) fn agreed_start(
    session: &zenoh::Session,
    args: &AgentArgs,
    collector: Option<&ClockOffset>,
    stop: &AtomicBool,
) -> Result<u64, AgentError> {
    let key = net::start_key(&args.run);
    let patience = args.patience.own();
    let deadline = Instant::now() + patience;
    let mut refused = None;
    while Instant::now() < deadline {
        if stop.load(Ordering::Relaxed) {
            return Err(AgentError::Interrupted);
        }
        let replies = session
            .get(&key)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(|e| AgentError::Net(NetError::Zenoh(e.to_string())))?;
        let shift = collector.map_or(0.0, |c| c.offset * 1e3).round() as i64;
        while let Ok(reply) = replies.recv() {
            let Some(announced) = reply.result().ok().and_then(|sample| {
                let bytes = sample.payload().to_bytes();
                Some(u64::from_le_bytes(bytes.as_ref().try_into().ok()?))
            }) else {
                continue;
            };
            let start = announced.saturating_add_signed(-shift);
            if start.saturating_sub(now_ms()) as u128 <= patience.as_millis() {
                return Ok(start);
            }
            refused = Some(announced);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let not_taken = refused.map_or(String::new(), |s| {
        format!("; a start at {s} ms, beyond the patience from now, was not taken")
    });
    Err(AgentError::Silent {
        player: args.player,
        what: format!("the collector announced no start (it waits for every player){not_taken}"),
        secs: patience.as_secs(),
    })
}

/// Hands `trace` to the collector and waits for its receipt, sending it again when none
/// comes within [`RECEIPT_WAIT`], [`DELIVERIES`] times at most.
///
/// # Errors
/// What stood in the way, for a warning: the trace stays in the agent's own file.
pub(super) fn deliver(
    session: &zenoh::Session,
    args: &AgentArgs,
    trace: &Trace,
    stop: &AtomicBool,
) -> Result<(), String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let _receipt = session
        .declare_subscriber(net::receipt_key(&args.run, args.player))
        .callback(move |s| {
            let _ = tx.send(String::from_utf8_lossy(&s.payload().to_bytes()).into_owned());
        })
        .wait()
        .map_err(|e| e.to_string())?;
    collector_up(session, args, stop).map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    ciborium::into_writer(trace, &mut bytes).map_err(|e| e.to_string())?;
    for _ in 0..DELIVERIES {
        session
            .put(net::trace_key(&args.run, args.player), bytes.clone())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| e.to_string())?;
        match rx.recv_timeout(RECEIPT_WAIT) {
            Ok(why) if why.is_empty() => return Ok(()),
            Ok(why) => return Err(format!("the collector refused it: {why}")),
            Err(_) if stop.load(Ordering::Relaxed) => return Err("interrupted".into()),
            Err(_) => {}
        }
    }
    Err(format!(
        "no receipt from the collector after {DELIVERIES} deliveries, {} s apart",
        RECEIPT_WAIT.as_secs()
    ))
}
