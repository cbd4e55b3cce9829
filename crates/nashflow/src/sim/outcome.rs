//! What a run ends with: why it stopped ([`StopReason`], by [`StopKind`]) and what it recorded
//! ([`SimResult`]).

use crate::sampled::{ControllerStats, NetworkStats};
use crate::solve::{Method, SolveError, SolverStats};

/// Why a run stopped (serialisable: an agent hands its own to the launcher in its trace).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub enum StopReason {
    /// Reached t_end.
    Finished,
    /// The integrator failed (e.g. its step size collapsed).
    SolverFailed {
        /// Time reached.
        t: f64,
        /// What the integrator said.
        message: String,
    },
    /// The state grew past the divergence bound.
    Diverged {
        /// Time reached.
        t: f64,
        /// max |state entry| at that time.
        norm: f64,
    },
    /// The step size collapsed.
    StepSizeTooSmall {
        /// Time reached.
        t: f64,
        /// The last step size.
        h: f64,
    },
    /// An observer asked the run to stop (its answer `Flow::Stop`).
    Stopped {
        /// Time reached.
        t: f64,
    },
    /// The integrator took `simulation.max_steps` steps before t_end.
    StepLimit {
        /// Time reached.
        t: f64,
        /// The cap.
        steps: usize,
    },
    /// The run was interrupted (Ctrl-C, SIGTERM) at the next step after the request.
    Interrupted {
        /// Time reached.
        t: f64,
    },
    /// The state became NaN or infinite.
    NonFinite {
        /// Time reached.
        t: f64,
        /// The first non-finite entry, named.
        block: String,
    },
    /// A networked run lost one of its agents (killed for good): the run's rows end at the
    /// last sample it recorded.
    AgentLost {
        /// Time reached.
        t: f64,
        /// The player whose agent was lost (1-based).
        player: usize,
        /// What happened to it.
        why: String,
    },
}

impl StopReason {
    /// True for [`StopReason::Finished`].
    pub fn is_finished(&self) -> bool {
        matches!(self, StopReason::Finished)
    }

    /// The time the run reached before it stopped (none when it finished).
    pub fn time(&self) -> Option<f64> {
        match self {
            StopReason::Finished => None,
            StopReason::SolverFailed { t, .. }
            | StopReason::Diverged { t, .. }
            | StopReason::StepSizeTooSmall { t, .. }
            | StopReason::Stopped { t }
            | StopReason::StepLimit { t, .. }
            | StopReason::Interrupted { t }
            | StopReason::NonFinite { t, .. }
            | StopReason::AgentLost { t, .. } => Some(*t),
        }
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::Finished => f.write_str("finished"),
            StopReason::SolverFailed { t, message } => {
                write!(f, "solver failed at t = {t}: {message}")
            }
            StopReason::NonFinite { t, block } => {
                write!(f, "state became non-finite at t = {t}: {block}")
            }
            StopReason::Diverged { t, norm } => {
                write!(
                    f,
                    "diverged at t = {t}: max |state| = {norm:e} passed the divergence bound"
                )
            }
            StopReason::StepSizeTooSmall { t, h } => {
                write!(f, "step size collapsed to h = {h:e} at t = {t}")
            }
            StopReason::StepLimit { t, steps } => {
                write!(
                    f,
                    "reached the cap of {steps} steps (simulation.max_steps) at t = {t}"
                )
            }
            StopReason::Interrupted { t } => write!(f, "interrupted at t = {t}"),
            StopReason::Stopped { t } => write!(f, "stopped by its observer at t = {t}"),
            StopReason::AgentLost { t, player, why } => {
                write!(f, "lost the agent of player {player} at t = {t}: {why}")
            }
        }
    }
}

/// The kind of a [`StopReason`], without its data: what `summary.json`'s `stop_kind` holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum StopKind {
    /// Reached t_end.
    Finished,
    /// The integrator failed.
    SolverFailed,
    /// The state grew past the divergence bound.
    Diverged,
    /// The step size collapsed.
    StepSizeTooSmall,
    /// The step cap was reached.
    StepLimit,
    /// Interrupted.
    Interrupted,
    /// Stopped by an observer.
    Stopped,
    /// The state became NaN or infinite.
    NonFinite,
    /// A networked run lost an agent.
    AgentLost,
}

impl StopKind {
    /// The name scripts read: `finished`, `solver_failed`, `diverged`,
    /// `step_size_too_small`, `step_limit`, `interrupted`, `stopped`, `non_finite`,
    /// `agent_lost`.
    /// # Examples
    ///
    /// ```
    /// use nashflow::sim::{StopKind, StopReason};
    ///
    /// let stop = StopReason::Diverged { t: 1.0, norm: 1e12 };
    /// assert_eq!(stop.kind(), StopKind::Diverged);
    /// assert_eq!(stop.kind().name(), "diverged");
    /// ```
    pub fn name(self) -> &'static str {
        match self {
            StopKind::Finished => "finished",
            StopKind::SolverFailed => "solver_failed",
            StopKind::Diverged => "diverged",
            StopKind::StepSizeTooSmall => "step_size_too_small",
            StopKind::StepLimit => "step_limit",
            StopKind::Interrupted => "interrupted",
            StopKind::Stopped => "stopped",
            StopKind::NonFinite => "non_finite",
            StopKind::AgentLost => "agent_lost",
        }
    }
}

impl std::fmt::Display for StopKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl StopReason {
    /// The kind, for scripts.
    pub fn kind(&self) -> StopKind {
        match self {
            StopReason::Finished => StopKind::Finished,
            StopReason::SolverFailed { .. } => StopKind::SolverFailed,
            StopReason::Diverged { .. } => StopKind::Diverged,
            StopReason::StepSizeTooSmall { .. } => StopKind::StepSizeTooSmall,
            StopReason::StepLimit { .. } => StopKind::StepLimit,
            StopReason::Interrupted { .. } => StopKind::Interrupted,
            StopReason::Stopped { .. } => StopKind::Stopped,
            StopReason::NonFinite { .. } => StopKind::NonFinite,
            StopReason::AgentLost { .. } => StopKind::AgentLost,
        }
    }

    /// A likely cause and what to try, for failures.
    pub fn hint(&self, method: Method) -> Option<String> {
        match self {
            StopReason::Finished | StopReason::Interrupted { .. } | StopReason::Stopped { .. } => {
                None
            }
            StopReason::AgentLost { player, .. } => Some(format!(
                "agent {player} was killed for good; give its --kill a restart delay \
                 (I@T+DELAY) to see the loop recover"
            )),
            StopReason::Diverged { .. } | StopReason::NonFinite { .. } => Some(
                "the closed loop is unstable with these gains or this start: run `nashflow check` \
                 (do the sufficient conditions hold? is the spectral abscissa negative?) or `nashflow tune`"
                    .into(),
            ),
            StopReason::StepLimit { steps, .. } => Some(if method.is_stiff() {
                format!(
                    "raise simulation.max_steps (now {steps}) or shorten simulation.t_end; a rate this slow may mean loose gains: see `nashflow check`"
                )
            } else {
                format!(
                    "raise simulation.max_steps (now {steps}), or, if the steps are tiny, the problem is stiff for an explicit method: try simulation.solver = \"bdf\" (or \"auto\")"
                )
            }),
            StopReason::StepSizeTooSmall { .. } | StopReason::SolverFailed { .. } => {
                Some(if method.is_stiff() {
                    "the solution may blow up: check the gains with `nashflow check`, or loosen rtol/atol".into()
                } else {
                    "an explicit method on a stiff problem? try simulation.solver = \"bdf\" (or \"auto\")".into()
                })
            }
        }
    }
}

/// The recorded run.
#[derive(Clone, Debug, PartialEq)]
pub struct SimResult {
    /// N.
    pub players: usize,
    /// m.
    pub dim: usize,
    /// Sample times (a prefix of the grid when the run stopped early).
    pub times: Vec<f64>,
    /// Decisions x at each sample, samples × (N·m), row-major.
    pub decisions: Vec<f64>,
    /// ‖x − x*‖ at each sample.
    pub distance: Vec<f64>,
    /// ‖x̂ − 1_N ⊗ x‖ at each sample.
    pub estimate_error: Vec<f64>,
    /// With the configuration's `record_estimates`: x̂ at each sample, samples × (N·N·m), row-major
    /// by holder i, then the player j estimated, then the component.
    pub estimates: Option<Vec<f64>>,
    /// The full closed-loop state at the last sample.
    pub final_state: Vec<f64>,
    /// Why the run stopped.
    pub stop: StopReason,
    /// The method used.
    pub method: Method,
    /// Integrator counters.
    pub stats: SolverStats,
    /// Wall-clock time of the integration.
    pub wall_seconds: f64,
    /// What the network carried, for a run with messages or a digital controller.
    pub network: Option<NetworkStats>,
    /// What the digital controller did, if there is one.
    pub controller: Option<ControllerStats>,
}

impl SimResult {
    /// Decisions at sample `k` (N·m values).
    pub fn decisions_at(&self, k: usize) -> &[f64] {
        let nm = self.players * self.dim;
        &self.decisions[k * nm..(k + 1) * nm]
    }

    /// ‖x(0) − x*‖.
    pub fn initial_distance(&self) -> f64 {
        self.distance[0]
    }

    /// Distances relative to the initial one (the distances themselves when x(0) = x*).
    pub fn relative_distance(&self) -> Vec<f64> {
        let d0 = self.initial_distance();
        let scale = if d0 > 0.0 { d0 } else { 1.0 };
        self.distance.iter().map(|d| d / scale).collect()
    }
}

/// The stop reason of a solver's error.
pub(super) fn failed(e: SolveError) -> StopReason {
    match e {
        SolveError::StepSizeTooSmall { t, h, .. } => StopReason::StepSizeTooSmall { t, h },
        SolveError::StepLimit { t, steps, .. } => StopReason::StepLimit { t, steps },
        SolveError::Step { t, message, .. } => StopReason::SolverFailed { t, message },
        SolveError::Setup { message, .. } => StopReason::SolverFailed { t: 0.0, message },
    }
}
