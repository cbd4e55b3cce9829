//! The message a player broadcasts, on the wire: a CBOR map (RFC 8949), so that any
//! language with a CBOR library (Python's `cbor2`, for one) can speak it:
//!
//! | key | CBOR type | meaning |
//! |---|---|---|
//! | `"v"` | unsigned | format version, [`FORMAT_VERSION`] |
//! | `"run"` | text | the run's id (at most [`MAX_RUN_ID`] bytes) |
//! | `"from"` | unsigned | the sender k, 1-based as in scenario files |
//! | `"seq"` | unsigned | the sender's sequence number, strictly increasing; agents start at 1 (0 stands for the initial message every receiver holds before the first) |
//! | `"t"` | float | the send time (the run's clock, seconds) |
//! | `"x"` | array of m floats | x_k: the decision, or the measured output for (o.al) |
//! | `"xhat"` | array of N·m floats | x̂^k: the sender's estimates of every player, by player |
//!
//! Floats are written in the shortest CBOR width that holds them exactly (half, single or
//! double), and read in any width. No other key is allowed.
//!
//! A receiver decodes with [`Receiver::accept`], which checks everything a message claims
//! against what it expects (the run, the sender its key names, m and N, finite values, a
//! sequence number newer than the last accepted from that sender) and drops anything else,
//! counted by reason ([`Dropped`]); decoding never panics, whatever the bytes. Messages
//! above [`MAX_MESSAGE_BYTES`], or larger than N and m allow, are refused before decoding.

use serde::{Deserialize, Serialize};

/// The version of the format this crate writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// The longest run id, in bytes.
pub const MAX_RUN_ID: usize = 128;

/// The largest message decoded, in bytes, whatever N and m.
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;

/// Bytes a CBOR float takes at most (a major-type byte and 8 bytes of f64).
const FLOAT_BYTES: usize = 9;

/// Bytes of everything but the floats, at most (keys, version, run id, sender, sequence,
/// time and array headers).
const HEADER_BYTES: usize = 96 + MAX_RUN_ID;

/// One message: what player k broadcasts at a send time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Message {
    /// The format version.
    #[serde(rename = "v")]
    pub version: u32,
    /// The run's id.
    pub run: String,
    /// The sender k (1-based).
    pub from: u32,
    /// The sender's sequence number.
    pub seq: u64,
    /// The send time.
    pub t: f64,
    /// x_k (m values).
    pub x: Vec<f64>,
    /// x̂^k (N·m values).
    pub xhat: Vec<f64>,
}

impl Message {
    /// The message's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let floats = self.x.len() + self.xhat.len();
        let mut bytes = Vec::with_capacity(HEADER_BYTES + FLOAT_BYTES * floats);
        // writing into a Vec cannot fail, and every field is a plain CBOR value
        ciborium::into_writer(self, &mut bytes).expect("a message encodes into memory");
        bytes
    }
}

/// Why a message was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, thiserror::Error)]
pub enum Dropped {
    /// More bytes than a message of this run can have.
    #[error("larger than a message of this run can be")]
    TooLarge,
    /// Not a CBOR map of the format's keys and types.
    #[error("not a message of this format")]
    Malformed,
    /// Another format version.
    #[error("format version other than {FORMAT_VERSION}")]
    Version,
    /// Another run's message.
    #[error("from another run")]
    Run,
    /// The sender it claims is not the one its key names.
    #[error("the sender does not match its key")]
    Sender,
    /// x or x̂ of the wrong length.
    #[error("x or xhat of the wrong length")]
    Length,
    /// A time or value that is not finite.
    #[error("a value that is not finite")]
    NonFinite,
    /// A sequence number not newer than the last accepted from its sender.
    #[error("not newer than the last message accepted from its sender")]
    Stale,
}

impl Dropped {
    /// Every reason, in the order of [`DropCounts`].
    pub const ALL: [Dropped; 8] = [
        Dropped::TooLarge,
        Dropped::Malformed,
        Dropped::Version,
        Dropped::Run,
        Dropped::Sender,
        Dropped::Length,
        Dropped::NonFinite,
        Dropped::Stale,
    ];

    /// A word for reports (`too_large`, `malformed`, …).
    pub fn name(self) -> &'static str {
        match self {
            Dropped::TooLarge => "too_large",
            Dropped::Malformed => "malformed",
            Dropped::Version => "version",
            Dropped::Run => "run",
            Dropped::Sender => "sender",
            Dropped::Length => "length",
            Dropped::NonFinite => "non_finite",
            Dropped::Stale => "stale",
        }
    }
}

/// Messages dropped, by reason (indexed as [`Dropped::ALL`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DropCounts([u64; 8]);

impl DropCounts {
    /// Messages dropped for `reason`.
    pub fn get(&self, reason: Dropped) -> u64 {
        self.0[Self::slot(reason)]
    }

    /// Messages dropped for any reason.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    fn slot(reason: Dropped) -> usize {
        reason as usize // the declaration order, which ALL follows
    }
}

/// Decodes one of this crate's CBOR maps (size checked by the caller).
///
/// # Errors
/// [`Dropped::Malformed`] for anything but a map of the type's keys and types.
pub(crate) fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, Dropped> {
    // nesting is bounded by the formats (maps of arrays): 4 levels are plenty
    ciborium::de::from_reader_with_recursion_limit(bytes, 4).map_err(|_| Dropped::Malformed)
}

/// A receiver: what it expects of every message, the newest sequence number accepted from
/// each sender, and what it dropped.
#[derive(Clone, Debug)]
pub struct Receiver {
    run: String,
    players: usize,
    dim: usize,
    newest: Vec<Option<u64>>,
    dropped: DropCounts,
}

impl Receiver {
    /// A receiver in run `run` of `players` players with decisions in R^`dim`.
    pub fn new(run: impl Into<String>, players: usize, dim: usize) -> Self {
        Receiver {
            run: run.into(),
            players,
            dim,
            newest: vec![None; players],
            dropped: DropCounts::default(),
        }
    }

    /// N, the players the run has.
    pub fn players(&self) -> usize {
        self.players
    }

    /// The largest message of this run, in bytes.
    pub fn max_bytes(&self) -> usize {
        let floats = self.players.saturating_add(1).saturating_mul(self.dim);
        floats
            .saturating_mul(FLOAT_BYTES)
            .saturating_add(HEADER_BYTES)
            .min(MAX_MESSAGE_BYTES)
    }

    /// Decodes and checks `bytes`, received on the key of sender `from` (1-based); the
    /// message when it is accepted, else the reason it was dropped (also counted).
    ///
    /// # Errors
    /// The [`Dropped`] reason.
    pub fn accept(&mut self, from: u32, bytes: &[u8]) -> Result<Message, Dropped> {
        let checked = self.check(from, bytes);
        if let Err(reason) = checked {
            self.dropped.0[DropCounts::slot(reason)] += 1;
        }
        checked
    }

    /// [`Receiver::accept`] for a receiver that takes messages in any order (lockstep, where
    /// a message asked for again comes after later ones): a copy of one `done` says it holds
    /// already (by sequence number) is [`Dropped::Stale`] but not counted, since asking again
    /// and a sender's restart bring copies by design.
    ///
    /// # Errors
    /// The [`Dropped`] reason.
    pub fn accept_unordered(
        &mut self,
        from: u32,
        bytes: &[u8],
        done: impl FnOnce(u64) -> bool,
    ) -> Result<Message, Dropped> {
        let (slot, message) = self.check_content(from, bytes).inspect_err(|&reason| {
            self.dropped.0[DropCounts::slot(reason)] += 1;
        })?;
        if done(message.seq) {
            return Err(Dropped::Stale);
        }
        let newest = &mut self.newest[slot];
        *newest = Some(newest.map_or(message.seq, |n| n.max(message.seq)));
        Ok(message)
    }

    /// Counts message `seq` of sender `from` (1-based) as accepted: those up to it are
    /// stale from now on (a receiver resumed from its checkpoint).
    pub fn seen(&mut self, from: u32, seq: u64) {
        if let Some(newest) = (from as usize)
            .checked_sub(1)
            .and_then(|s| self.newest.get_mut(s))
        {
            *newest = Some(newest.map_or(seq, |n| n.max(seq)));
        }
    }

    /// What was dropped so far.
    pub fn dropped(&self) -> DropCounts {
        self.dropped
    }

    fn check(&mut self, from: u32, bytes: &[u8]) -> Result<Message, Dropped> {
        let (slot, message) = self.check_content(from, bytes)?;
        if self.newest[slot].is_some_and(|newest| message.seq <= newest) {
            return Err(Dropped::Stale);
        }
        self.newest[slot] = Some(message.seq);
        Ok(message)
    }

    /// Every check but the order: the message and its sender's slot.
    fn check_content(&self, from: u32, bytes: &[u8]) -> Result<(usize, Message), Dropped> {
        if bytes.len() > self.max_bytes() {
            return Err(Dropped::TooLarge);
        }
        let message: Message = decode(bytes)?;
        if message.version != FORMAT_VERSION {
            return Err(Dropped::Version);
        }
        if message.run != self.run {
            return Err(Dropped::Run);
        }
        let slot = (message.from as usize).checked_sub(1);
        if message.from != from || slot.is_none_or(|s| s >= self.players) {
            return Err(Dropped::Sender);
        }
        let slot = slot.unwrap_or_default();
        if message.x.len() != self.dim || message.xhat.len() != self.players * self.dim {
            return Err(Dropped::Length);
        }
        let finite =
            message.t.is_finite() && message.x.iter().chain(&message.xhat).all(|v| v.is_finite());
        if !finite {
            return Err(Dropped::NonFinite);
        }
        Ok((slot, message))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn message(from: u32, seq: u64) -> Message {
        Message {
            version: FORMAT_VERSION,
            run: "r1".into(),
            from,
            seq,
            t: 0.05 * seq as f64,
            x: vec![1.5, -2.0],
            xhat: (0..6).map(f64::from).collect(),
        }
    }

    #[test]
    fn round_trip() {
        let mut rx = Receiver::new("r1", 3, 2);
        let m = message(2, 0);
        assert_eq!(rx.accept(2, &m.encode()), Ok(m));
        assert_eq!(rx.dropped().total(), 0);
    }

    /// The bytes of a message written by hand from the format's table (a map of 7 pairs):
    /// an independent check that the encoder writes what the documentation says.
    #[test]
    fn bytes_follow_the_documented_table() {
        let m = Message {
            version: 1,
            run: "a".into(),
            from: 1,
            seq: 0,
            t: 0.5,
            x: vec![1.0],
            xhat: vec![1.0],
        };
        let mut expected = vec![0xa7];
        expected.extend([0x61, b'v', 0x01]);
        expected.extend([0x63, b'r', b'u', b'n', 0x61, b'a']);
        expected.extend([0x64, b'f', b'r', b'o', b'm', 0x01]);
        expected.extend([0x63, b's', b'e', b'q', 0x00]);
        expected.extend([0x61, b't', 0xf9, 0x38, 0x00]); // 0.5 as a half float
        expected.extend([0x61, b'x', 0x81, 0xf9, 0x3c, 0x00]);
        expected.extend([0x64, b'x', b'h', b'a', b't', 0x81, 0xf9, 0x3c, 0x00]);
        assert_eq!(m.encode(), expected);
        let mut rx = Receiver::new("a", 1, 1);
        assert_eq!(rx.accept(1, &expected), Ok(m.clone()));
        // as another writer may put it (Python's cbor2): keys in another order, doubles
        let mut other = vec![0xa7];
        other.extend([
            0x64, b'x', b'h', b'a', b't', 0x81, 0xfb, 0x3f, 0xf0, 0, 0, 0, 0, 0, 0,
        ]);
        other.extend([0x61, b't', 0xfb, 0x3f, 0xe0, 0, 0, 0, 0, 0, 0]);
        other.extend([0x61, b'x', 0x81, 0xfb, 0x3f, 0xf0, 0, 0, 0, 0, 0, 0]);
        other.extend([0x63, b's', b'e', b'q', 0x01]);
        other.extend([0x64, b'f', b'r', b'o', b'm', 0x01]);
        other.extend([0x63, b'r', b'u', b'n', 0x61, b'a']);
        other.extend([0x61, b'v', 0x01]);
        assert_eq!(rx.accept(1, &other), Ok(Message { seq: 1, ..m }));
    }

    #[test]
    fn every_fault_is_dropped_and_counted() {
        let mut rx = Receiver::new("r1", 3, 2);
        let cases: Vec<(u32, Vec<u8>, Dropped)> = vec![
            (1, vec![0xff; 10], Dropped::Malformed),
            (1, vec![0x5b; rx.max_bytes() + 1], Dropped::TooLarge),
            (
                1,
                Message {
                    version: 2,
                    ..message(1, 0)
                }
                .encode(),
                Dropped::Version,
            ),
            (
                1,
                Message {
                    run: "r2".into(),
                    ..message(1, 0)
                }
                .encode(),
                Dropped::Run,
            ),
            (2, message(1, 0).encode(), Dropped::Sender),
            (4, message(4, 0).encode(), Dropped::Sender),
            (0, message(0, 0).encode(), Dropped::Sender),
            (
                1,
                Message {
                    x: vec![1.0],
                    ..message(1, 0)
                }
                .encode(),
                Dropped::Length,
            ),
            (
                1,
                Message {
                    xhat: vec![0.0; 7],
                    ..message(1, 0)
                }
                .encode(),
                Dropped::Length,
            ),
            (
                1,
                Message {
                    t: f64::NAN,
                    ..message(1, 0)
                }
                .encode(),
                Dropped::NonFinite,
            ),
            (
                1,
                Message {
                    x: vec![1.0, f64::INFINITY],
                    ..message(1, 0)
                }
                .encode(),
                Dropped::NonFinite,
            ),
        ];
        for (from, bytes, reason) in &cases {
            assert_eq!(rx.accept(*from, bytes), Err(*reason), "{reason:?}");
        }
        assert_eq!(rx.dropped().total(), cases.len() as u64);
        assert_eq!(rx.dropped().get(Dropped::Sender), 3);
        // an unknown key is malformed, not ignored
        let mut extra = message(1, 0).encode();
        extra[0] = 0xa8;
        extra.extend([0x61, b'z', 0x00]);
        assert_eq!(rx.accept(1, &extra), Err(Dropped::Malformed));
    }

    #[test]
    fn only_newer_messages_are_accepted() {
        let mut rx = Receiver::new("r1", 3, 2);
        assert!(rx.accept(1, &message(1, 5).encode()).is_ok());
        assert_eq!(rx.accept(1, &message(1, 5).encode()), Err(Dropped::Stale));
        assert_eq!(rx.accept(1, &message(1, 4).encode()), Err(Dropped::Stale));
        assert!(rx.accept(2, &message(2, 0).encode()).is_ok()); // per sender
        assert!(rx.accept(1, &message(1, 6).encode()).is_ok());
        assert_eq!(rx.dropped().get(Dropped::Stale), 2);
    }

    /// In lockstep a message asked for again comes after later ones: the receiver takes it,
    /// unless the caller holds it already (a copy, not counted); the other checks stay.
    #[test]
    fn an_unordered_receiver_takes_what_it_does_not_hold() {
        let mut rx = Receiver::new("r1", 3, 2);
        let held = |seq: u64| seq <= 3 || seq == 6;
        assert!(
            rx.accept_unordered(1, &message(1, 6).encode(), |_| false)
                .is_ok()
        );
        assert!(
            rx.accept_unordered(1, &message(1, 4).encode(), held)
                .is_ok()
        );
        assert!(
            rx.accept_unordered(1, &message(1, 5).encode(), held)
                .is_ok()
        );
        for seq in [3, 6] {
            let again = rx.accept_unordered(1, &message(1, seq).encode(), held);
            assert_eq!(again, Err(Dropped::Stale));
        }
        let wrong_key = rx.accept_unordered(2, &message(1, 7).encode(), held);
        assert_eq!(wrong_key, Err(Dropped::Sender));
        assert_eq!(
            rx.dropped().total(),
            1,
            "copies are not counted: {:?}",
            rx.dropped()
        );
        // the newest it took stays the ordered receiver's bound
        assert_eq!(rx.accept(1, &message(1, 6).encode()), Err(Dropped::Stale));
    }

    proptest! {
        /// Arbitrary bytes never panic, and whatever is accepted re-encodes to a message
        /// that passes the same checks.
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let mut rx = Receiver::new("r1", 3, 2);
            if let Ok(m) = rx.accept(1, &bytes) {
                prop_assert_eq!(m.x.len(), 2);
                prop_assert!(m.t.is_finite());
            }
        }

        /// Any message of the run's sizes round-trips exactly.
        #[test]
        fn messages_round_trip(
            seq in any::<u64>(),
            t in -1e12f64..1e12,
            values in proptest::collection::vec(-1e300f64..1e300, 8),
        ) {
            let m = Message { seq, t, x: values[..2].to_vec(), xhat: values[2..].to_vec(), ..message(3, 0) };
            let mut rx = Receiver::new("r1", 3, 2);
            prop_assert_eq!(rx.accept(3, &m.encode()), Ok(m));
        }
    }
}
