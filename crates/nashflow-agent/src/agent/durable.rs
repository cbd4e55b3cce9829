//! What lets a killed agent come back (wall clock): its grid rows logged as they come
//! (`.rows` beside the trace) and a checkpoint after every sample (`.ckpt`), from which a
//! restarted agent restores its plant, its controller and its counters.

use super::trace_error;
use crate::error::AgentError;
use crate::trace::{Checkpoint, CheckpointFile, RowLog, Trace};
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::Game;
use nashflow::sim::DigitalPlayer;
use std::path::{Path, PathBuf};

/// The row log and the checkpoint file of a run.
pub(super) struct Durable {
    log: RowLog,
    file: CheckpointFile,
    rows: PathBuf,
    checkpoint: PathBuf,
}

/// What a killed agent comes back with: its trace so far (counters from the checkpoint, rows
/// from the row log cut back to it), the checkpoint's time and the sample it resumes at.
pub(super) struct Resumed {
    pub(super) trace: Trace,
    pub(super) t: f64,
    pub(super) samples: u64,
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
        let file = CheckpointFile::open(&checkpoint).map_err(trace_error(&checkpoint))?;
        Ok(Durable {
            log,
            file,
            rows,
            checkpoint,
        })
    }

    /// Back after a kill: reads the checkpoint and the row log beside the trace at `trace`
    /// and restarts `player`'s controller from them; `resume_at` gives the sample to resume
    /// at from the checkpoint's.
    ///
    /// # Errors
    /// The file system's, naming the file, or no intact checkpoint.
    pub(super) fn resume<G: Game, D: PlayerDynamics>(
        trace: &Path,
        player: &mut DigitalPlayer<'_, G, D>,
        resume_at: impl FnOnce(u64) -> u64,
    ) -> Result<(Durable, Resumed), AgentError> {
        let (rows, checkpoint) = paths(trace);
        let ck = CheckpointFile::read(&checkpoint).map_err(trace_error(&checkpoint))?;
        let (log, times, rows_so_far) =
            RowLog::resume(&rows, player.state().len(), ck.t).map_err(trace_error(&rows))?;
        let mut trace = ck.trace;
        (trace.times, trace.rows) = (times, rows_so_far);
        player.restart(ck.samples, &ck.plant, &ck.input);
        // opened after it was read: a fresh writer starts at the first slot
        let file = CheckpointFile::open(&checkpoint).map_err(trace_error(&checkpoint))?;
        let durable = Durable {
            log,
            file,
            rows,
            checkpoint,
        };
        let resumed = Resumed {
            trace,
            t: ck.t,
            samples: resume_at(ck.samples),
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

    /// Writes the checkpoint of the sample at `t`, the controller's `samples`-th: the plant's
    /// state and the input held, and the counters of `trace` without its rows, which the row
    /// log keeps.
    ///
    /// # Errors
    /// The file system's, naming the checkpoint.
    pub(super) fn checkpoint(
        &mut self,
        (t, samples): (f64, u64),
        (plant, input): (&[f64], &[f64]),
        trace: &mut Trace,
    ) -> Result<(), AgentError> {
        let (times, rows) = (
            std::mem::take(&mut trace.times),
            std::mem::take(&mut trace.rows),
        );
        let mut ck = Checkpoint {
            t,
            samples,
            plant: plant.to_vec(),
            input: input.to_vec(),
            trace: std::mem::take(trace),
        };
        let written = self.file.write(&ck);
        *trace = std::mem::take(&mut ck.trace);
        (trace.times, trace.rows) = (times, rows);
        written.map_err(trace_error(&self.checkpoint))
    }
}
