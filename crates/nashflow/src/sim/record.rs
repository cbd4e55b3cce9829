//! The output grid's samples: what an observer sees ([`Sample`], [`Observe`]) and what the
//! [`Recorder`] keeps of each (decisions, ‖x − x*‖, ‖x̂ − 1_N ⊗ x‖, the estimates if asked).

use super::outcome::{SimResult, StopReason};
use crate::closed_loop::StateLayout;
use crate::graph::Player;
use crate::solve::{Method, SolverStats};

/// What an observer of a run sees at each recorded sample.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    /// The sample's time.
    pub t: f64,
    /// The run's final time.
    pub t_end: f64,
    /// The full closed-loop state at `t`.
    pub state: &'a [f64],
    /// ‖x(t) − x*‖.
    pub distance: f64,
    /// Integrator steps so far.
    pub steps: usize,
}

/// An observer's answer: go on, or stop the run here ([`StopReason::Stopped`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// Stop, keeping what was recorded.
    Stop,
}

/// Watches a run sample by sample (progress, logging, early stop); it reads the sample and
/// cannot change the run otherwise. Closures `FnMut(&Sample) -> Flow` are observers.
pub trait Observe: Send {
    /// Called at every recorded sample after the first.
    fn observe(&mut self, sample: &Sample<'_>) -> Flow;
}

impl<F: FnMut(&Sample<'_>) -> Flow + Send> Observe for F {
    fn observe(&mut self, sample: &Sample<'_>) -> Flow {
        self(sample)
    }
}

/// Keeps decisions and metrics of each sample, and the estimates when asked (N²·m per sample:
/// too much at scale to keep by default): what a run records on its output grid, also for a
/// run assembled from separate processes' traces.
pub struct Recorder<'a> {
    layout: StateLayout,
    x_star: &'a [f64],
    times: Vec<f64>,
    decisions: Vec<f64>,
    distance: Vec<f64>,
    estimate_error: Vec<f64>,
    estimates: Option<Vec<f64>>,
}

impl<'a> Recorder<'a> {
    /// A recorder for states of `layout` measured against `x_star`, with room for `samples`
    /// samples, keeping the estimates if `estimates`.
    pub fn new(layout: StateLayout, x_star: &'a [f64], samples: usize, estimates: bool) -> Self {
        let nm = layout.players() * layout.dim();
        Recorder {
            layout,
            x_star,
            times: Vec::with_capacity(samples),
            decisions: Vec::with_capacity(samples * nm),
            distance: Vec::with_capacity(samples),
            estimate_error: Vec::with_capacity(samples),
            estimates: estimates.then(|| Vec::with_capacity(samples * layout.players() * nm)),
        }
    }

    /// Records the closed-loop state `state` at `t`.
    pub fn record(&mut self, t: f64, state: &[f64]) {
        let l = &self.layout;
        let mut dist2 = 0.0;
        let mut est2 = 0.0;
        for i in Player::all(l.players()) {
            let xi = &state[l.decision(i)];
            self.decisions.extend_from_slice(xi);
            let m = l.dim();
            for (k, &v) in xi.iter().enumerate() {
                dist2 += (v - self.x_star[i.index() * m + k]).powi(2);
            }
            // under full information there are no estimates: every view is the truth
            for j in Player::all(if l.full_information() { 0 } else { l.players() }) {
                let xj = &state[l.decision(j)];
                for (e, x) in state[l.estimate(i, j)].iter().zip(xj) {
                    est2 += (e - x).powi(2);
                }
            }
        }
        self.times.push(t);
        self.distance.push(dist2.sqrt());
        self.estimate_error.push(est2.sqrt());
        if let Some(estimates) = &mut self.estimates {
            let start = l.estimates_offset();
            let len = l.players() * l.held();
            estimates.extend_from_slice(&state[start..start + len]);
        }
    }

    /// The time and ‖x − x*‖ of the last sample recorded (none before the first).
    pub(super) fn last(&self) -> Option<(f64, f64)> {
        Some((*self.times.last()?, *self.distance.last()?))
    }

    /// The recorded run, ending at `final_state` for `stop`.
    pub fn finish(
        self,
        final_state: Vec<f64>,
        stop: StopReason,
        method: Method,
        stats: SolverStats,
        wall_seconds: f64,
    ) -> SimResult {
        SimResult {
            players: self.layout.players(),
            dim: self.layout.dim(),
            times: self.times,
            decisions: self.decisions,
            distance: self.distance,
            estimate_error: self.estimate_error,
            estimates: self.estimates,
            final_state,
            stop,
            method,
            stats,
            wall_seconds,
            network: None,
            controller: None,
        }
    }
}

/// max_i |v_i|, or NaN when an entry is not finite, in one pass with four lanes.
pub(super) fn max_abs(v: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 4];
    let mut finite = true;
    let mut quads = v.chunks_exact(4);
    for q in &mut quads {
        for (m, x) in lanes.iter_mut().zip(q) {
            let a = x.abs();
            finite &= a <= f64::MAX;
            *m = if a > *m { a } else { *m };
        }
    }
    for x in quads.remainder() {
        let a = x.abs();
        finite &= a <= f64::MAX;
        lanes[0] = if a > lanes[0] { a } else { lanes[0] };
    }
    if finite {
        lanes.into_iter().fold(0.0, f64::max)
    } else {
        f64::NAN
    }
}
