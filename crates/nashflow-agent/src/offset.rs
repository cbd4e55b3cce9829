//! The offset of a peer's clock from this one, by a ping exchange over the mesh.
//!
//! Every peer of a run on separate machines answers queries on its clock key
//! ([`crate::net::clock_key`]) with its wall-clock time, microseconds since the Unix epoch
//! (8 bytes, little-endian). A probe sent at local time t₀ whose answer t₁ comes back at t₂
//! estimates the offset θ = t₁ − (t₀ + t₂)/2 (the peer's clock minus this one), with an
//! error of at most half the round trip t₂ − t₀ (exact when the two ways take equally long);
//! of several probes the one with the shortest round trip is kept. Lockstep needs none of
//! it; the wall clock needs a shared start, which each agent reads off the collector's clock
//! through this offset.

use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Probes per measurement.
pub const PROBES: usize = 8;

/// How long one probe waits for its answer.
const PROBE_TIMEOUT: Duration = Duration::from_millis(500);

/// One peer's clock as seen from here.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClockOffset {
    /// The peer (`player-I`, `collector`).
    pub peer: String,
    /// Its clock minus this one, in seconds.
    pub offset: f64,
    /// The round trip of the probe it was measured by, in seconds (twice the error bound).
    pub rtt: f64,
}

/// Microseconds since the Unix epoch, now.
pub fn now_us() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as i64)
}

/// Answers queries on `key` with this machine's clock ([`now_us`]) for as long as the
/// returned queryable is held.
///
/// # Errors
/// zenoh's.
pub fn serve(session: &zenoh::Session, key: String) -> zenoh::Result<zenoh::query::Queryable<()>> {
    session
        .declare_queryable(key)
        .callback(|query| {
            let _ = query
                .reply(query.key_expr().clone(), now_us().to_le_bytes().to_vec())
                .wait();
        })
        .wait()
}

/// The offset of the clock served on `key` (by [`serve`]) from this one, named `peer`:
/// [`PROBES`] probes, the shortest round trip kept; `None` when no probe was answered.
pub fn measure(session: &zenoh::Session, key: &str, peer: &str) -> Option<ClockOffset> {
    let mut best: Option<ClockOffset> = None;
    for _ in 0..PROBES {
        let (sent, t0) = (Instant::now(), now_us());
        let Ok(replies) = session.get(key).timeout(PROBE_TIMEOUT).wait() else {
            continue;
        };
        let Some(t1) = replies.recv().ok().and_then(|r| {
            let bytes = r.result().ok()?.payload().to_bytes();
            Some(i64::from_le_bytes(bytes.as_ref().try_into().ok()?))
        }) else {
            continue;
        };
        let (rtt, t2) = (sent.elapsed().as_secs_f64(), now_us());
        let offset = (t1 as f64 - (t0 as f64 + t2 as f64) / 2.0) * 1e-6;
        if best.as_ref().is_none_or(|b| rtt < b.rtt) {
            best = Some(ClockOffset {
                peer: peer.to_owned(),
                offset,
                rtt,
            });
        }
    }
    best
}

/// The offsets among `offsets` certainly larger than `bound` seconds (by more than their
/// error, half the round trip: a probe slowed one way only looks like an offset), as
/// warnings.
pub fn beyond(offsets: &[ClockOffset], bound: f64, whose: &str) -> Vec<String> {
    offsets
        .iter()
        .filter(|o| o.offset.abs() - o.rtt / 2.0 > bound)
        .map(|o| {
            format!(
                "{whose}: the clock of {} is {:+.3} ms off (±{:.3} ms), more than a tenth of the controller period ({:.3} ms): its messages' ages and the shared start are off by as much; synchronise the hosts' clocks (NTP, PTP)",
                o.peer,
                o.offset * 1e3,
                o.rtt * 0.5e3,
                bound * 1e3
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An offset is warned of only when it exceeds the bound by more than its error.
    #[test]
    fn only_offsets_beyond_their_error_are_warned_of() {
        let at = |offset: f64, rtt: f64| ClockOffset {
            peer: "player-2".into(),
            offset,
            rtt,
        };
        let bound = 1e-3;
        assert!(beyond(&[at(2e-3, 4e-3)], bound, "player 1").is_empty());
        assert!(beyond(&[at(-2e-3, 1e-3)], bound, "player 1")[0].contains("-2.000 ms off"));
        assert!(beyond(&[at(0.9e-3, 0.0)], bound, "player 1").is_empty());
    }
}
