//! The progress bar of a run on stderr: simulated time over t_end, integrator steps, their
//! rate and the ETA. Drawn only when stderr is a terminal, only once the run has lasted
//! [`DELAY`] (short runs stay silent), and never with `--quiet`.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nashflow::sim::{Flow, Observe, Sample};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How long a run goes before its bar appears.
pub const DELAY: Duration = Duration::from_secs(1);

/// Ticks of the bar over [0, t_end].
const TICKS: u64 = 10_000;

/// A run's bar, hidden until [`DELAY`] has passed.
pub struct Progress {
    bar: Option<ProgressBar>,
    started: Instant,
    shown: bool,
}

impl Progress {
    /// A bar for the run `label`, or none at all when `quiet` or stderr is not a terminal.
    pub fn new(label: &str, quiet: bool) -> Progress {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::with_draw_target(Some(TICKS), ProgressDrawTarget::hidden());
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{elapsed_precise}] {bar:20} ETA {eta} {wide_msg}",
                )
                .expect("valid template"),
            );
            bar.set_prefix(label.to_owned());
            bar
        });
        Progress {
            bar,
            started: Instant::now(),
            shown: false,
        }
    }

    /// Moves the bar to `sample`, showing it once the run has lasted [`DELAY`].
    pub fn update(&mut self, sample: &Sample<'_>) {
        let Some(bar) = &self.bar else { return };
        let elapsed = self.started.elapsed();
        if !self.shown && elapsed >= DELAY {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
        let fraction = (sample.t / sample.t_end).clamp(0.0, 1.0);
        bar.set_position((fraction * TICKS as f64) as u64);
        let rate = sample.steps as f64 / elapsed.as_secs_f64().max(1e-9);
        bar.set_message(format!(
            "t = {:.4} / {}, {} steps ({rate:.0}/s)",
            sample.t, sample.t_end, sample.steps
        ));
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// A spinner on stderr for work whose end is not known in advance (`check`'s theory: the
/// dense linear algebra of its verdicts): hidden until [`DELAY`] has passed, drawn only when
/// stderr is a terminal, never with `--quiet`, and cleared when dropped.
pub struct Spinner {
    bar: Option<ProgressBar>,
    started: Instant,
    shown: bool,
}

impl Spinner {
    /// A spinner for `label` saying `what` is being done.
    pub fn new(label: &str, what: String, quiet: bool) -> Spinner {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
            bar.set_style(
                ProgressStyle::with_template("{prefix} [{elapsed_precise}] {spinner} {wide_msg}")
                    .expect("valid template"),
            );
            bar.set_prefix(label.to_owned());
            bar.set_message(what);
            bar
        });
        Spinner {
            bar,
            started: Instant::now(),
            shown: false,
        }
    }

    /// Advances it, showing it once [`DELAY`] has passed.
    pub fn tick(&mut self) {
        let Some(bar) = &self.bar else { return };
        if !self.shown && self.started.elapsed() >= DELAY {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
        bar.tick();
    }

    /// Clears it for good (the work it stood for is done).
    pub fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        self.finish();
    }
}

impl Observe for Progress {
    fn observe(&mut self, sample: &Sample<'_>) -> Flow {
        self.update(sample);
        Flow::Continue
    }
}
