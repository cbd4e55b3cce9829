//! Long computations off the GIL, stoppable by Ctrl-C: the work runs on a worker thread while
//! the calling thread waits without the GIL for [`POLL`] at a time, then takes it to run
//! Python's signal handlers. A `KeyboardInterrupt` (or any exception a handler raises) sets
//! the work's stop flag, waits for the worker to stop at its next step, and is raised;
//! whatever the work computed is dropped, so nothing half-done reaches Python.

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// How long the caller waits between two looks at the signals (half the 0.1 s the API
/// promises from Ctrl-C to `KeyboardInterrupt`).
const POLL: Duration = Duration::from_millis(50);

/// What the work and the waiting thread share.
pub struct Shared {
    /// Set to ask the work to stop at its next step.
    pub stop: AtomicBool,
    /// The simulated time reached, as `f64` bits (for the progress line).
    pub t: AtomicU64,
    done: Mutex<bool>,
    finished: Condvar,
}

impl Shared {
    /// Records the simulated time reached.
    pub fn reached(&self, t: f64) {
        self.t.store(t.to_bits(), Ordering::Relaxed);
    }
}

/// A progress line on `sys.stderr`: `label: t = … / t_end (…%)`, redrawn at every poll.
pub struct Progress {
    /// What runs.
    pub label: String,
    /// The end of the simulated time.
    pub t_end: f64,
}

/// Runs `work` on a worker thread, polling for signals; with `progress`, redraws a line on
/// `sys.stderr` at every poll.
///
/// # Errors
/// The exception a signal handler raised (the work stopped and its result dropped), or a
/// `RuntimeError` when the work panicked.
pub fn interruptible<T: Send>(
    py: Python<'_>,
    progress: Option<&Progress>,
    work: impl FnOnce(&Shared) -> T + Send,
) -> PyResult<T> {
    let shared = Shared {
        stop: AtomicBool::new(false),
        t: AtomicU64::new(0.0f64.to_bits()),
        done: Mutex::new(false),
        finished: Condvar::new(),
    };
    std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            // the flag is set even when the work panics, so that the waiter never hangs
            struct Done<'a>(&'a Shared);
            impl Drop for Done<'_> {
                fn drop(&mut self) {
                    *self.0.done.lock().unwrap_or_else(|e| e.into_inner()) = true;
                    self.0.finished.notify_all();
                }
            }
            let _done = Done(&shared);
            work(&shared)
        });
        let mut raised = None;
        loop {
            let finished = py.detach(|| {
                let done = shared.done.lock().unwrap_or_else(|e| e.into_inner());
                let (done, _) = shared
                    .finished
                    .wait_timeout_while(done, POLL, |done| !*done)
                    .unwrap_or_else(|e| e.into_inner());
                *done
            });
            if finished {
                break;
            }
            if let Err(e) = py.check_signals() {
                shared.stop.store(true, Ordering::Relaxed);
                raised = Some(e);
                break;
            }
            if let Some(p) = progress {
                draw(
                    py,
                    p,
                    f64::from_bits(shared.t.load(Ordering::Relaxed)),
                    false,
                );
            }
        }
        let outcome = py.detach(|| worker.join());
        if let Some(p) = progress {
            draw(
                py,
                p,
                f64::from_bits(shared.t.load(Ordering::Relaxed)),
                true,
            );
        }
        match (raised, outcome) {
            (Some(e), _) => Err(e),
            (None, Ok(value)) => Ok(value),
            (None, Err(_)) => Err(PyRuntimeError::new_err(
                "nashflow: the computation panicked (a bug: please report it with the scenario)",
            )),
        }
    })
}

/// Redraws the progress line; `last` ends it with a newline.
fn draw(py: Python<'_>, p: &Progress, t: f64, last: bool) {
    let percent = if p.t_end > 0.0 {
        (100.0 * t / p.t_end).clamp(0.0, 100.0)
    } else {
        100.0
    };
    let line = format!(
        "\r{}: t = {t:.4} / {} ({percent:.1} %){}",
        p.label,
        p.t_end,
        if last { "\n" } else { "" }
    );
    // a closed or replaced stderr is no reason to fail the run
    if let Ok(stderr) = py.import("sys").and_then(|sys| sys.getattr("stderr")) {
        let _ = stderr.call_method1("write", (line,));
        let _ = stderr.call_method0("flush");
    }
}
