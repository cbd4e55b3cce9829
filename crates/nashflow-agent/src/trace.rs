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

/// What an agent needs to resume after a kill, written after every sample: its controller
/// and plant whole, what it holds from its in-neighbours, and its counters.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The sample's time.
    pub t: f64,
    /// The controller and its plant as they were after the sample.
    pub player: nashflow::sim::PlayerSnapshot,
    /// The newest message held from each in-neighbour that has sent one.
    pub held: Vec<HeldMessage>,
    /// Lockstep: its own last messages, for out-neighbours that ask for them again.
    #[serde(default)]
    pub sent: Vec<HeldMessage>,
    /// The counters so far (times and rows are in the row log).
    pub trace: Trace,
}

/// A message an agent held (or sent) at its checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HeldMessage {
    /// Its sender (1-based).
    pub from: u32,
    /// Its sequence number.
    pub seq: u64,
    /// Its send time.
    pub t: f64,
    /// x_k, then x̂^k.
    pub content: Vec<f64>,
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

/// The largest checkpoint, in bytes: a slot size read from a file beyond it is refused as
/// not a checkpoint file (the slot a run writes is sized to its checkpoints, far below).
pub const MAX_CHECKPOINT_BYTES: u64 = 1 << 32;

/// The smallest slot (a run's checkpoints vary a little in size: the messages held, its
/// counters' lists).
const MIN_SLOT_BYTES: u64 = 1 << 16;

/// A checkpoint file: `[slot size u64]`, then two slots written in turn, each
/// `[length u32][crc32 u32][CBOR]`, so a kill in the middle of a write spoils at most the
/// slot being written; the newest intact slot is the checkpoint. One write per checkpoint,
/// no rename (cheap enough for every sample), except when a writer lays out the file anew
/// (its first checkpoint, or one that outgrew the slot): that file is written whole beside
/// it and renamed over it, so the last intact checkpoint stays readable throughout.
pub struct CheckpointFile {
    path: std::path::PathBuf,
    file: Option<std::fs::File>,
    slot_bytes: u64,
    slot: u64,
    bytes: Vec<u8>,
}

impl CheckpointFile {
    /// A writer of the checkpoint file at `path`: its first checkpoint replaces what the
    /// file held.
    pub fn open(path: &Path) -> CheckpointFile {
        CheckpointFile {
            path: path.to_path_buf(),
            file: None,
            slot_bytes: 0,
            slot: 0,
            bytes: Vec::new(),
        }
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
        let crc = crc32fast::hash(&self.bytes[8..]);
        let len = u32::try_from(payload)
            .ok()
            .filter(|_| self.bytes.len() as u64 <= MAX_CHECKPOINT_BYTES)
            .ok_or_else(|| std::io::Error::other("a checkpoint above 4 GiB"))?;
        self.bytes[..4].copy_from_slice(&len.to_le_bytes());
        self.bytes[4..8].copy_from_slice(&crc.to_le_bytes());
        match &self.file {
            Some(file) if self.bytes.len() as u64 <= self.slot_bytes => {
                let at = 8 + (self.slot % 2) * self.slot_bytes;
                file.write_all_at(&self.bytes, at)?;
            }
            _ => self.lay_out()?,
        }
        self.slot += 1;
        Ok(())
    }

    /// The file anew, its slots twice the checkpoint in `bytes`, that checkpoint in its
    /// first slot: written whole beside it, then renamed over it.
    fn lay_out(&mut self) -> std::io::Result<()> {
        use std::io::Write;
        let slot_bytes = (2 * self.bytes.len() as u64)
            .next_power_of_two()
            .clamp(MIN_SLOT_BYTES, MAX_CHECKPOINT_BYTES);
        let tmp = self.path.with_extension("ckpt-new");
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(&slot_bytes.to_le_bytes())?;
        file.write_all(&self.bytes)?;
        std::fs::rename(&tmp, &self.path)?;
        let file = std::fs::OpenOptions::new().write(true).open(&self.path)?;
        (self.file, self.slot_bytes, self.slot) = (Some(file), slot_bytes, 0);
        Ok(())
    }

    /// The newest intact checkpoint in the file at `path`.
    ///
    /// # Errors
    /// The file system's, or no intact slot.
    pub fn read(path: &Path) -> std::io::Result<Checkpoint> {
        use std::os::unix::fs::FileExt;
        let file = std::fs::File::open(path)?;
        let size = file.metadata()?.len();
        let mut head = [0u8; 8];
        file.read_exact_at(&mut head, 0)?;
        let slot_bytes = u64::from_le_bytes(head);
        if !(MIN_SLOT_BYTES..=MAX_CHECKPOINT_BYTES).contains(&slot_bytes) {
            return Err(std::io::Error::other(format!(
                "a slot size of {slot_bytes} bytes: not a checkpoint file"
            )));
        }
        let slot = |k: u64| -> Option<Checkpoint> {
            let at = 8 + k * slot_bytes;
            let mut head = [0u8; 8];
            file.read_exact_at(&mut head, at).ok()?;
            let len = u64::from(u32::from_le_bytes(head[..4].try_into().ok()?));
            let crc = u32::from_le_bytes(head[4..8].try_into().ok()?);
            // within the slot and the file: a spoilt length allocates nothing
            if len + 8 > slot_bytes || at + 8 + len > size {
                return None;
            }
            let mut body = vec![0u8; len as usize];
            file.read_exact_at(&mut body, at + 8).ok()?;
            (crc32fast::hash(&body) == crc)
                .then(|| ciborium::from_reader(body.as_slice()).ok())
                .flatten()
        };
        [slot(0), slot(1)]
            .into_iter()
            .flatten()
            .max_by_key(|ck: &Checkpoint| ck.player.samples)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn checkpoint(samples: u64, held: usize) -> Checkpoint {
        let mut ck = Checkpoint::default();
        (ck.t, ck.player.samples) = (samples as f64 * 0.01, samples);
        ck.player.state = vec![samples as f64; 7];
        ck.held = (0..held)
            .map(|k| HeldMessage {
                from: k as u32 + 1,
                seq: samples,
                t: ck.t,
                content: vec![0.1; 40], // 9 bytes each in CBOR
            })
            .collect();
        ck
    }

    /// The newest intact slot is read back whole; a spoilt one leaves the other; a
    /// checkpoint that outgrows the slot lays the file out anew, readable throughout.
    #[test]
    fn the_newest_intact_checkpoint_survives_spoilt_slots_and_growth() {
        use std::os::unix::fs::FileExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ckpt");
        let mut file = CheckpointFile::open(&path);
        for s in 1..=5 {
            file.write(&checkpoint(s, 2)).unwrap();
        }
        assert_eq!(CheckpointFile::read(&path).unwrap(), checkpoint(5, 2));
        // slot 0 holds 5 (1, 3, 5 went there): spoil a byte of it
        let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.write_all_at(&[0xff], 8 + 20).unwrap();
        assert_eq!(CheckpointFile::read(&path).unwrap(), checkpoint(4, 2));
        // a checkpoint far above the slot: the file anew, then in place again
        let big = checkpoint(6, 400);
        file.write(&big).unwrap();
        assert_eq!(CheckpointFile::read(&path).unwrap(), big);
        file.write(&checkpoint(7, 1)).unwrap();
        assert_eq!(CheckpointFile::read(&path).unwrap(), checkpoint(7, 1));
        let slot = u64::from_le_bytes(std::fs::read(&path).unwrap()[..8].try_into().unwrap());
        assert!(slot >= 2 * 400 * 40 * 9, "a slot of {slot} bytes");
        // neither slot intact, or not a checkpoint file at all (the file is a new one)
        let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.write_all_at(&[0u8; 8], 8).unwrap();
        f.write_all_at(&[0xff], 8 + slot + 20).unwrap();
        assert!(CheckpointFile::read(&path).is_err());
        std::fs::write(&path, u64::MAX.to_le_bytes()).unwrap();
        let refused = CheckpointFile::read(&path).unwrap_err().to_string();
        assert!(refused.contains("not a checkpoint file"), "{refused}");
    }
}
