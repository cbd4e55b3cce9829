//! What an agent leaves behind for its launcher: its own states on the run's output grid and
//! its counters, in one CBOR file written whole (to a temporary name, then renamed).

use serde::{Deserialize, Serialize};
use std::path::Path;

/// One agent's record of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// The player (1-based).
    pub player: u32,
    /// Times of the output grid reached.
    pub times: Vec<f64>,
    /// The player's own state at each time (plant, y_i, x̂^i, observer as ζ), concatenated.
    pub rows: Vec<f64>,
    /// Controller samples taken.
    pub samples: u64,
    /// Integrator counters: steps, rejected, right-hand sides, Jacobians, JVPs.
    pub solver: [u64; 5],
    /// Messages published.
    pub sent: u64,
    /// Messages accepted from in-neighbours.
    pub received: u64,
    /// Messages accepted but older than the one held.
    pub stale: u64,
    /// Messages that arrived and passed the wire checks (wall clock).
    pub arrived: u64,
    /// Of those, dropped by the injected loss (wall clock).
    pub lost: u64,
    /// Samples that started more than a period late (wall clock: the agent fell behind).
    pub overruns: u64,
    /// Messages dropped by the wire checks, by reason (name, count).
    pub dropped: Vec<(String, u64)>,
    /// Σ over samples and active in-edges of the age of the held message, and the count.
    pub age_sum: f64,
    /// The number of terms of `age_sum`.
    pub age_count: u64,
    /// The largest age.
    pub max_age: f64,
    /// Why the agent stopped before the end, if it did.
    pub stopped: Option<String>,
    /// Wall-clock seconds of the loop.
    pub wall_seconds: f64,
    /// Lockstep rounds completed.
    pub rounds: u64,
    /// Resident memory at the end (kB, from /proc/self/status), 0 if unknown.
    pub rss_kb: u64,
    /// In-neighbours that fell silent (their liveliness token went away), with the logical
    /// times it went and came back (none: not back by the end).
    pub silences: Vec<Silence>,
    /// Logical times at which this agent resumed after being killed.
    pub restarts: Vec<f64>,
    /// It stopped because it was told to (SIGINT or SIGTERM).
    #[serde(default)]
    pub interrupted: bool,
    /// Why its own run stopped before the end (diverged, …), typed, when it did.
    #[serde(default)]
    pub reason: Option<nashflow::sim::StopReason>,
    /// The clocks of its out-neighbours and the collector, as it measured them before the
    /// start (a run on separate machines).
    #[serde(default)]
    pub offsets: Vec<crate::offset::ClockOffset>,
}

/// An in-neighbour's silence, as a receiver saw it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Silence {
    /// The silent player (1-based).
    pub player: u32,
    /// When its token went away.
    pub from: f64,
    /// When it came back, if it did.
    pub to: Option<f64>,
}

/// What an agent needs to resume after a kill, written after every sample.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The sample's time.
    pub t: f64,
    /// Samples taken.
    pub samples: u64,
    /// The plant at `t`: x_i, …, x_i^(n−1).
    pub plant: Vec<f64>,
    /// u_i as the actuator holds it from `t`.
    pub input: Vec<f64>,
    /// The counters so far (times and rows are in the row log).
    pub trace: Trace,
}

/// Writes `value` as CBOR to `path` whole: to `path.tmp`, then renamed over `path`.
fn write_whole<T: Serialize>(value: &T, path: &Path) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    let mut bytes = Vec::new();
    ciborium::into_writer(value, &mut bytes).map_err(std::io::Error::other)?;
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Reads what [`write_whole`] wrote.
fn read_whole<T: for<'de> Deserialize<'de>>(path: &Path) -> std::io::Result<T> {
    let bytes = std::fs::read(path)?;
    ciborium::from_reader(bytes.as_slice()).map_err(std::io::Error::other)
}

/// The largest checkpoint, in bytes (a slot of the file).
pub const MAX_CHECKPOINT_BYTES: usize = 1 << 20;

/// A checkpoint file: two slots, written in turn, each `[length u32][crc32 u32][CBOR]`, so a
/// kill in the middle of a write spoils at most the slot being written; the newest intact
/// slot is the checkpoint. One write per checkpoint, no rename (cheap enough for every
/// sample).
pub struct CheckpointFile {
    file: std::fs::File,
    slot: u64,
    bytes: Vec<u8>,
}

impl CheckpointFile {
    /// Opens (creating) the checkpoint file at `path`.
    ///
    /// # Errors
    /// The file system's.
    pub fn open(path: &Path) -> std::io::Result<CheckpointFile> {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)?;
        Ok(CheckpointFile {
            file,
            slot: 0,
            bytes: Vec::new(),
        })
    }

    /// Writes `ck` into the next slot.
    ///
    /// # Errors
    /// The file system's, or a checkpoint above [`MAX_CHECKPOINT_BYTES`].
    pub fn write(&mut self, ck: &Checkpoint) -> std::io::Result<()> {
        use std::os::unix::fs::FileExt;
        self.bytes.clear();
        self.bytes.extend([0u8; 8]);
        ciborium::into_writer(ck, &mut self.bytes).map_err(std::io::Error::other)?;
        let payload = self.bytes.len() - 8;
        if self.bytes.len() > MAX_CHECKPOINT_BYTES {
            return Err(std::io::Error::other("checkpoint above its slot"));
        }
        let crc = crc32fast::hash(&self.bytes[8..]);
        self.bytes[..4].copy_from_slice(&(payload as u32).to_le_bytes());
        self.bytes[4..8].copy_from_slice(&crc.to_le_bytes());
        let at = (self.slot % 2) * MAX_CHECKPOINT_BYTES as u64;
        self.file.write_all_at(&self.bytes, at)?;
        self.slot += 1;
        Ok(())
    }

    /// The newest intact checkpoint in the file at `path`.
    ///
    /// # Errors
    /// The file system's, or no intact slot.
    pub fn read(path: &Path) -> std::io::Result<Checkpoint> {
        let bytes = std::fs::read(path)?;
        let slot = |k: usize| -> Option<Checkpoint> {
            let at = k * MAX_CHECKPOINT_BYTES;
            let head = bytes.get(at..at + 8)?;
            let len = u32::from_le_bytes(head[..4].try_into().ok()?) as usize;
            let crc = u32::from_le_bytes(head[4..8].try_into().ok()?);
            let body = bytes.get(at + 8..at + 8 + len)?;
            (crc32fast::hash(body) == crc)
                .then(|| ciborium::from_reader(body).ok())
                .flatten()
        };
        [slot(0), slot(1)]
            .into_iter()
            .flatten()
            .max_by_key(|ck: &Checkpoint| ck.samples)
            .ok_or_else(|| std::io::Error::other("no intact checkpoint"))
    }
}

/// The grid rows an agent has recorded, appended one write per row so that a kill loses at
/// most the row being written: each row is its time then the player's own state, f64 in
/// little-endian order.
pub struct RowLog {
    file: std::fs::File,
    bytes: Vec<u8>,
}

impl RowLog {
    /// A new, empty log at `path`.
    ///
    /// # Errors
    /// The file system's.
    pub fn create(path: &Path) -> std::io::Result<RowLog> {
        let file = std::fs::File::create(path)?;
        Ok(RowLog {
            file,
            bytes: Vec::new(),
        })
    }

    /// The log at `path` kept up to time `t` (rows of `len` values after the time): the rows
    /// read back as (times, rows), the rest cut off, and the log open to append.
    ///
    /// # Errors
    /// The file system's.
    pub fn resume(
        path: &Path,
        len: usize,
        t: f64,
    ) -> std::io::Result<(RowLog, Vec<f64>, Vec<f64>)> {
        let bytes = std::fs::read(path)?;
        let record = 8 * (len + 1);
        let (mut times, mut rows) = (Vec::new(), Vec::new());
        for chunk in bytes.chunks_exact(record) {
            let mut values = chunk
                .chunks_exact(8)
                .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")));
            let at = values.next().unwrap_or(f64::NAN);
            if at.is_nan() || at > t {
                break;
            }
            times.push(at);
            rows.extend(values);
        }
        let file = std::fs::OpenOptions::new().write(true).open(path)?;
        file.set_len((times.len() * record) as u64)?;
        let mut log = RowLog {
            file,
            bytes: Vec::new(),
        };
        std::io::Seek::seek(&mut log.file, std::io::SeekFrom::End(0))?;
        Ok((log, times, rows))
    }

    /// Appends the row `row` at `t`.
    ///
    /// # Errors
    /// The file system's.
    pub fn push(&mut self, t: f64, row: &[f64]) -> std::io::Result<()> {
        self.bytes.clear();
        self.bytes.extend(t.to_le_bytes());
        for v in row {
            self.bytes.extend(v.to_le_bytes());
        }
        std::io::Write::write_all(&mut self.file, &self.bytes)
    }
}

impl Trace {
    /// Writes the trace to `path` whole: to `path.tmp`, then renamed over `path`.
    ///
    /// # Errors
    /// The file system's.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        write_whole(self, path)
    }

    /// Reads a trace written by [`Trace::write`].
    ///
    /// # Errors
    /// The file system's, or a file that is not a trace.
    pub fn read(path: &Path) -> std::io::Result<Trace> {
        read_whole(path)
    }
}

/// This process's resident memory in kB (Linux), 0 where unknown.
pub fn resident_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        })
        .unwrap_or(0)
}
