//! What lets a killed agent come back: its grid rows logged as they come (`.rows` beside the
//! trace) and a checkpoint after every sample (`.ckpt`), from which a restarted agent restores
//! its plant, its controller, the messages it held and its counters, and goes on where it was.

use super::links::Recent;
use super::trace_error;
use crate::error::AgentError;
use crate::trace::{Checkpoint, CheckpointFile, HeldMessage, RowLog, Trace};
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::Game;
use nashflow::sampled::HeldInbox;
use nashflow::sim::DigitalPlayer;
use std::path::{Path, PathBuf};

/// The row log and the checkpoint file of a run, and the checkpoint written last (its
/// buffers reused sample after sample).
pub(super) struct Durable {
    log: RowLog,
    file: CheckpointFile,
    rows: PathBuf,
    checkpoint: PathBuf,
    ck: Checkpoint,
}

/// What a killed agent comes back with: its trace so far (counters from the checkpoint, rows
/// from the row log cut back to it), the checkpoint's time, the sample it resumes at, the
/// messages it held and (lockstep) its own last messages.
pub(super) struct Resumed {
    pub(super) trace: Trace,
    pub(super) t: f64,
    pub(super) samples: u64,
    pub(super) held: Vec<HeldMessage>,
    pub(super) sent: Vec<HeldMessage>,
}

/// The row log and checkpoint paths beside the trace at `trace`.
fn paths(trace: &Path) -> (PathBuf, PathBuf) {
    (trace.with_extension("rows"), trace.with_extension("ckpt"))
}

impl Durable {
    /// A fresh start beside the trace at `trace`: any old checkpoint removed, a new row log
    /// holding `first`, the row at t = 0.
    ///
    /// # Errors
    /// The file system's, naming the file.
    pub(super) fn fresh(trace: &Path, first: &[f64]) -> Result<Durable, AgentError> {
        let (rows, checkpoint) = paths(trace);
        let _ = std::fs::remove_file(&checkpoint);
        let mut log = RowLog::create(&rows).map_err(trace_error(&rows))?;
        log.push(0.0, first).map_err(trace_error(&rows))?;
        let file = CheckpointFile::open(&checkpoint);
        Ok(Durable {
            log,
            file,
            rows,
            checkpoint,
            ck: Checkpoint::default(),
        })
    }

    /// Back after a kill: reads the checkpoint and the row log beside the trace at `trace`
    /// and restores `player` from them (`down`: its controller was not running since, see
    /// [`DigitalPlayer::resume`]); `resume_at` gives the sample to resume at from the
    /// checkpoint's.
    ///
    /// # Errors
    /// The file system's, naming the file; no intact checkpoint, or one of another shape.
    pub(super) fn resume<G: Game, D: PlayerDynamics>(
        trace: &Path,
        (player, down): (&mut DigitalPlayer<'_, G, D>, bool),
        resume_at: impl FnOnce(u64) -> u64,
    ) -> Result<(Durable, Resumed), AgentError> {
        let (rows, checkpoint) = paths(trace);
        let ck = CheckpointFile::read(&checkpoint).map_err(trace_error(&checkpoint))?;
        let (log, times, rows_so_far) =
            RowLog::resume(&rows, player.state().len(), ck.t).map_err(trace_error(&rows))?;
        player
            .resume(&ck.player, down)
            .map_err(|why| AgentError::Trace {
                path: checkpoint.display().to_string(),
                why: format!("not a checkpoint of this player of this scenario: {why}"),
            })?;
        let Checkpoint {
            t,
            player: snapshot,
            held,
            sent,
            trace: mut so_far,
        } = ck;
        (so_far.times, so_far.rows) = (times, rows_so_far);
        // a fresh writer lays the file out anew at its first checkpoint
        let file = CheckpointFile::open(&checkpoint);
        let durable = Durable {
            log,
            file,
            rows,
            checkpoint,
            ck: Checkpoint::default(),
        };
        let resumed = Resumed {
            trace: so_far,
            t,
            samples: resume_at(snapshot.samples),
            held,
            sent,
        };
        Ok((durable, resumed))
    }

    /// Appends the grid row `row` at `t` to the log.
    ///
    /// # Errors
    /// The file system's, naming the log.
    pub(super) fn push(&mut self, t: f64, row: &[f64]) -> Result<(), AgentError> {
        self.log.push(t, row).map_err(trace_error(&self.rows))
    }

    /// Writes the checkpoint of the sample at `t`: `player` whole, what it holds in `held`,
    /// its last messages in `sent` (lockstep), and the counters of `trace` without its rows,
    /// which the row log keeps.
    ///
    /// # Errors
    /// The file system's, naming the checkpoint.
    pub(super) fn checkpoint<G: Game, D: PlayerDynamics>(
        &mut self,
        t: f64,
        (player, held, sent): (&DigitalPlayer<'_, G, D>, &HeldInbox, Option<&Recent>),
        trace: &mut Trace,
    ) -> Result<(), AgentError> {
        let ck = &mut self.ck;
        ck.t = t;
        player.snapshot_into(&mut ck.player);
        let mut kept = std::mem::take(&mut ck.held).into_iter();
        for (from, seq, sent, content) in held.held_by(player.player()) {
            let mut slot = kept.next().unwrap_or_default();
            (slot.from, slot.seq, slot.t) = (from.index() as u32 + 1, seq, sent);
            slot.content.clear();
            slot.content.extend_from_slice(content);
            ck.held.push(slot);
        }
        match sent {
            Some(recent) => recent.copy_into(&mut ck.sent),
            None => ck.sent.clear(),
        }
        let (times, rows) = (
            std::mem::take(&mut trace.times),
            std::mem::take(&mut trace.rows),
        );
        ck.trace = std::mem::take(trace);
        let written = self.file.write(ck);
        *trace = std::mem::take(&mut ck.trace);
        (trace.times, trace.rows) = (times, rows);
        written.map_err(trace_error(&self.checkpoint))
    }
}
