//! The controller as it runs on real hardware: messages sent at a rate, late, lost, noisy and
//! quantised (`[network]`), and a digital controller loop at a period (`[controller]`).
//!
//! **Messages.** Player k broadcasts (x_k, x̂^k) at t = φ_k + j·T_s (its decision, its
//! measured output for (o.al), and its whole estimate vector). A message sent at t arrives at
//! t + τ (τ constant or drawn per message) unless it is lost (drawn per message and link:
//! Bernoulli, or a Gilbert–Elliott chain per link); Gaussian noise and quantisation apply to
//! the transmitted values. A receiver holds the newest delivered message by send time (an
//! older one arriving late never replaces it), and k's initial message before the first.
//! Only what player i reads from an in-neighbour k is held: x̂^k in the consensus term of
//! (s.algc) and x_k in its pinning term.
//!
//! **The controller.** With a period T_c, at t_k = k·T_c each player samples what it measures
//! (x_i, …, x_i^(n−1) for (s.al); x_i for (o.al)) and the newest messages it holds, computes u_i
//! of (s.alga) from its states at t_k, holds it over [t_k, t_{k+1}), and advances its own
//! states (y_i, x̂^i and the observer) to t_{k+1}: `euler`, one forward-Euler step of their ODE
//! at the sampled values; `exact`, their ODE integrated over the period with the sampled
//! inputs held. The plant flows continuously under the held u_i. A controller sends at its
//! samples: every sample without `[network]` (no delay, no loss: used from the next sample
//! on), every T_s/T_c-th one with it.
//!
//! **A switching topology** (`network.schedule`, module [`Schedule`]): the estimator weighs
//! each held message by its edge's weight in the graph active at the instant (0 off it), and
//! nothing is sent on an edge outside it.
//!
//! Without either section the loop is the paper's continuous one (csys)/(csys1). See
//! `docs/maths.md` for the coordinates (the sampled observer is integrated in
//! ζ^(l) = z^(l)/(ε/μ)^l).

mod channel;
mod post;
mod schedule;
mod system;

pub use channel::Channel;
pub use post::HeldInbox;
pub use schedule::{Schedule, ScheduleError};

pub(crate) use post::Post;
pub(crate) use system::SampledLoop;

/// When each player sends within the message period.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Phase {
    /// Every player at j·T_s.
    Aligned,
    /// Player k (1-based) at (k − 1)·T_s/N + j·T_s.
    Staggered,
    /// φ_k given per player, in [0, T_s] (a scenario's drawn phases resolve to these).
    Given(Vec<f64>),
}

/// The transport delay of a message.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Delay {
    /// τ for every message.
    Constant(f64),
    /// τ drawn uniformly in [lo, hi] per message.
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
        /// Seed of the draws.
        seed: u64,
    },
}

impl Delay {
    /// The longest delay a message can have.
    pub fn longest(&self) -> f64 {
        match self {
            Delay::Constant(tau) => *tau,
            Delay::Uniform { hi, .. } => *hi,
        }
    }
}

/// How messages are lost, per message and link.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Loss {
    /// Nothing is lost.
    None,
    /// Each transmission is lost with probability p.
    Bernoulli {
        /// Loss probability.
        p: f64,
        /// Seed of the draws.
        seed: u64,
    },
    /// A Gilbert–Elliott chain per link, stepped at each transmission: good → bad with
    /// probability `p_bad`, bad → good with `p_good`; lost with probability `loss_bad` in the
    /// bad state, never in the good one (every link starts good).
    Gilbert {
        /// P(good → bad).
        p_bad: f64,
        /// P(bad → good).
        p_good: f64,
        /// Loss probability in the bad state.
        loss_bad: f64,
        /// Seed of the draws.
        seed: u64,
    },
}

/// The message model of `[network]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    /// T_s > 0.
    pub period: f64,
    /// φ_k.
    pub phase: Phase,
    /// τ.
    pub delay: Delay,
    /// Loss.
    pub loss: Loss,
    /// Gaussian noise on every transmitted value: (standard deviation, seed).
    pub noise: Option<(f64, u64)>,
    /// Transmitted values rounded to the nearest multiple of q.
    pub quantise: Option<f64>,
    /// A switching topology; the closed loop then runs on its union graph.
    pub schedule: Option<Schedule>,
}

impl Network {
    /// Whether every player sends at the same instants and every message takes the same
    /// time: then the network's events fall on one instant per period for all players.
    pub fn is_synchronous(&self) -> bool {
        let aligned = match &self.phase {
            Phase::Aligned => true,
            Phase::Staggered => false,
            Phase::Given(phases) => phases.windows(2).all(|w| w[0] == w[1]),
        };
        aligned && matches!(self.delay, Delay::Constant(_))
    }

    /// Messages every `period`, aligned, instant, never lost, exact.
    pub fn every(period: f64) -> Network {
        Network {
            period,
            phase: Phase::Aligned,
            delay: Delay::Constant(0.0),
            loss: Loss::None,
            noise: None,
            quantise: None,
            schedule: None,
        }
    }
}

/// How a digital controller advances its own states over a period.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ControlMethod {
    /// One forward-Euler step at the sampled values (what an embedded loop runs).
    Euler,
    /// The controller's ODE integrated over the period with its sampled inputs held.
    Exact,
}

impl ControlMethod {
    /// The name in scenario files: `euler` or `exact`.
    pub fn name(self) -> &'static str {
        match self {
            ControlMethod::Euler => "euler",
            ControlMethod::Exact => "exact",
        }
    }
}

/// The digital controller of `[controller]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Controller {
    /// T_c > 0.
    pub period: f64,
    /// How the controller's states advance.
    pub method: ControlMethod,
}

/// What makes a run hybrid: messages, a digital controller, or both (at least one).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Sampling {
    /// `[network]`.
    pub network: Option<Network>,
    /// `[controller]`.
    pub controller: Option<Controller>,
}

impl Sampling {
    /// True when neither section is given: the continuous loop.
    pub fn is_continuous(&self) -> bool {
        self.network.is_none() && self.controller.is_none()
    }

    /// The union graph of a switching topology, if the network has one.
    pub fn union(&self) -> Option<&crate::graph::Digraph> {
        self.network
            .as_ref()?
            .schedule
            .as_ref()
            .map(Schedule::union)
    }
}

impl Sampling {
    /// The send plan of a digital controller (none without `[controller]`): what every
    /// regime that runs one (in process, in the agents) takes from here.
    pub fn send_plan(&self) -> Option<SendPlan> {
        let controller = self.controller?;
        let network = (self.network.clone()).unwrap_or_else(|| Network::every(controller.period));
        let every = samples_per_message(network.period, controller.period);
        Some(SendPlan { network, every })
    }

    /// The shortest time between two events, as far as known before the run: the controller
    /// period, and the message period (divided by N when the players send at their own
    /// phases).
    pub fn event_spacing(&self, players: usize) -> f64 {
        let messages = self
            .network
            .as_ref()
            .map_or(f64::INFINITY, |net| match net.phase {
                Phase::Aligned => net.period,
                Phase::Staggered | Phase::Given(_) => net.period / players.max(1) as f64,
            });
        let samples = self.controller.map_or(f64::INFINITY, |c| c.period);
        messages.min(samples)
    }
}

/// How a digital controller's messages go, resolved once from `[network]` and
/// `[controller]`: a controller sends at its samples, every `every`-th one.
#[derive(Clone, Debug, PartialEq)]
pub struct SendPlan {
    /// The network the messages go over: `[network]`, or by default one message per sample,
    /// aligned, instant and exact ([`Network::every`] T_c).
    pub network: Network,
    /// The message period in samples, r = round(T_s/T_c) ≥ 1 (the scenario refuses a T_s
    /// that is not a multiple of T_c).
    pub every: u64,
}

/// r = round(T_s/T_c), at least 1: a message period in controller samples.
pub fn samples_per_message(message_period: f64, control_period: f64) -> u64 {
    (message_period / control_period).round().max(1.0) as u64
}

/// What the network carried in a run (per transmission: a message on one link).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct NetworkStats {
    /// Transmissions: messages broadcast times the sender's out-links.
    pub messages_sent: u64,
    /// Transmissions that arrived (including those older than the one held, which are
    /// dropped on arrival: `stale`).
    pub delivered: u64,
    /// Transmissions lost.
    pub lost: u64,
    /// Transmissions still on their way at the end of the run.
    pub in_flight: u64,
    /// Transmissions that never arrived and cannot still be on their way: agents only, whose
    /// transport dropped them or delivered them after the receiver had stopped (absent when
    /// 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub undelivered: u64,
    /// Arrivals older than the message held, dropped.
    pub stale: u64,
    /// Mean age t − (send time) of the held information when used: over time and links for
    /// a continuous controller, over samples and links for a digital one.
    pub mean_age: f64,
    /// The largest such age.
    pub max_age: f64,
    /// Event instants at which the integration stopped (sends, deliveries, samples).
    pub events: u64,
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

/// What a digital controller did in a run.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ControllerStats {
    /// T_c.
    pub period: f64,
    /// `euler` or `exact`.
    pub method: &'static str,
    /// Samples taken.
    pub samples: u64,
}
