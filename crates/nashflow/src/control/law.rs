//! What a player's controller is, as one trait: the seam every control law plugs into.
//!
//! A law of player i keeps its own states (y_i for the paper's (s.al), none for a plain
//! gradient law) beside the estimates x̂^i that the estimator (s.algc) keeps for it. At each
//! instant it reads
//! - the derivatives x_i^(l), l = 1..n−1, as measured (the state-based law) or as the
//!   high-gain observer estimates them, z_i^(l) (the output-based law (o.al) is the state law
//!   fed with z): a [`Derivatives`];
//! - its own states;
//! - the partial gradient ∇_{x_i}J_i on its own view (x_i, x̂^i_{−i});
//!
//! and gives the input u_i, added to x_i^(n) = f_i + u_i, and the rates of its own states.
//! The closed loop ([`crate::closed_loop::ClosedLoop`]), the player integrated apart between
//! held messages, the digital controller and the agent all call a law through this trait
//! alone, so a new law runs in every regime. `docs/extending.md` writes one out.

use super::estimator::EstimatorKind;
use super::observer::Observer;
use super::state_law::{Gains, GainsError, StateLaw};
use std::fmt::Debug;
use std::sync::Arc;

/// The derivatives x_i^(l) a law reads, for l = 0..n−1 (component c of x_i^(l) is
/// [`Derivatives::get`]`(l, c)`): measured, or the observer's estimates.
#[derive(Clone, Copy, Debug)]
pub struct Derivatives<'a> {
    dim: usize,
    source: Source<'a>,
}

#[derive(Clone, Copy, Debug)]
enum Source<'a> {
    Measured(&'a [f64]),
    Observed {
        plant: &'a [f64],
        error: &'a [f64],
        observer: &'a Observer,
    },
    Scaled {
        zeta: &'a [f64],
        observer: &'a Observer,
    },
    Zero,
}

impl<'a> Derivatives<'a> {
    /// Measured derivatives: `plant` = (x_i, x_i^(1), …, x_i^(n−1)), m values each.
    pub fn measured(dim: usize, plant: &'a [f64]) -> Self {
        Derivatives {
            dim,
            source: Source::Measured(plant),
        }
    }

    /// The observer's z_i^(l) = x_i^(l) + r^l·ẽ_i^(l) from the plant and the observer's
    /// scaled errors ẽ_i (both n·m values), as the closed loop (csys1) integrates them.
    pub fn observed(
        dim: usize,
        plant: &'a [f64],
        error: &'a [f64],
        observer: &'a Observer,
    ) -> Self {
        Derivatives {
            dim,
            source: Source::Observed {
                plant,
                error,
                observer,
            },
        }
    }

    /// The observer's z_i^(l) = r^l·ζ^(l) from the observer held in scaled coordinates ζ
    /// (n·m values), as a sampled controller integrates it.
    pub fn scaled(dim: usize, zeta: &'a [f64], observer: &'a Observer) -> Self {
        Derivatives {
            dim,
            source: Source::Scaled { zeta, observer },
        }
    }

    /// All zero: sampled measurements, constant over a period, in a Jacobian-vector product.
    pub fn zero(dim: usize) -> Self {
        Derivatives {
            dim,
            source: Source::Zero,
        }
    }

    /// m.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Component `c` of x_i^(l) (or of z_i^(l)).
    #[inline]
    pub fn get(&self, l: usize, c: usize) -> f64 {
        let at = l * self.dim + c;
        match self.source {
            Source::Measured(plant) => plant[at],
            Source::Observed {
                plant,
                error,
                observer,
            } => observer.estimate(l, plant[at], error[at]),
            Source::Scaled { zeta, observer } => observer.scale(l) * zeta[at],
            Source::Zero => 0.0,
        }
    }
}

/// Calls `$body` with the derivatives as a closure `|l, c| …` specialised to their source:
/// the source is matched once per call of a law, not once per value (the right-hand side's
/// inner loop).
macro_rules! on_derivatives {
    ($derivatives:expr, |$d:ident| $body:expr) => {{
        let m = $derivatives.dim;
        match $derivatives.source {
            Source::Measured(plant) => {
                let $d = |l: usize, c: usize| plant[l * m + c];
                $body
            }
            Source::Observed {
                plant,
                error,
                observer,
            } => {
                let $d =
                    |l: usize, c: usize| observer.estimate(l, plant[l * m + c], error[l * m + c]);
                $body
            }
            Source::Scaled { zeta, observer } => {
                let $d = |l: usize, c: usize| observer.scale(l) * zeta[l * m + c];
                $body
            }
            Source::Zero => {
                let $d = |_: usize, _: usize| 0.0;
                $body
            }
        }
    }};
}

/// What a law reads for one player at one instant (see the module documentation).
#[derive(Clone, Copy, Debug)]
pub struct LawInput<'a> {
    /// x_i^(l) or z_i^(l), l = 0..n−1 (l = 0: the measured output, or its estimate z_i).
    pub derivatives: Derivatives<'a>,
    /// The law's own states ([`Law::own_len`] values).
    pub own: &'a [f64],
    /// ∇_{x_i}J_i on the player's own view (m values).
    pub gradient: &'a [f64],
    /// Σ_k a_ik (d_i − x̂_i^k), how far the in-neighbours' estimates of player i are from its
    /// announced decision d_i (m values), for a law with the augmented estimator; empty (read
    /// as 0) for any other law and for a player with no in-neighbours.
    pub disagreement: &'a [f64],
}

/// A player's control law: its own states, their rates, its input u_i, and what it reads.
///
/// A law is linear in what it reads (its derivatives, its own states, the gradient), as (s.al)
/// and the first-order laws it is compared with are; what is nonlinear in the closed loop is
/// the game and the dynamics, whose Jacobian-vector products they give. The closed loop's
/// Jacobian-vector product therefore applies the law to the direction, and is exact.
pub trait Law: Debug + Send + Sync {
    /// Its name, as reports print it.
    fn name(&self) -> &'static str;

    /// The order n of the players it drives.
    fn order(&self) -> usize;

    /// How many states of its own it keeps per player, for decisions in R^`dim`.
    fn own_len(&self, dim: usize) -> usize;

    /// The gain α3 of the estimator run on its in-neighbours' messages.
    fn estimator_gain(&self) -> f64;

    /// Which estimator keeps its estimates: the paper's (s.algc) by default.
    fn estimator(&self) -> EstimatorKind {
        EstimatorKind::Paper
    }

    /// u_i *added* to `accel` (which holds the drift f_i) and the rates of its own states
    /// written into `own_rate`.
    fn control(&self, input: LawInput<'_>, own_rate: &mut [f64], accel: &mut [f64]);

    /// The rates of its own states alone, u_i held: what a sampled controller integrates
    /// between its samples.
    fn own_rates(&self, input: LawInput<'_>, own_rate: &mut [f64]);

    /// Whether the first m of its own states are the decision it plays and sends, a virtual
    /// decision r_i that the plant tracks (a cascade), rather than the plant's x_i: the
    /// gradient then reads r_i as the player's own decision, and messages carry r_i.
    fn announces_own(&self) -> bool {
        false
    }

    /// Its own states where the plant is at rest at the decision `decision` (every derivative
    /// and every gradient 0) with drift `drift`: the equilibrium of the closed loop at a Nash
    /// equilibrium for the paper's law, a first guess of it for laws whose equilibrium is
    /// elsewhere (`check` refines it).
    fn own_at_rest(&self, decision: &[f64], drift: &[f64], own: &mut [f64]);

    /// The same law with `gains` in place of its own, its structure (k) kept, for sweeps and
    /// tuning: `None` (the default) for a law whose gains are not the paper's four, else
    /// [`GainsError`] for a gain that is not finite and positive.
    fn retuned(&self, gains: &Gains) -> Option<Result<Arc<dyn Law>, GainsError>> {
        let _ = gains;
        None
    }

    /// The paper's law (s.al), when this is it: the paper's certificates and gain
    /// conditions apply to it alone.
    fn paper(&self) -> Option<&StateLaw> {
        None
    }
}

/// The paper's state-based law (s.al), eqs. (s.alga)–(s.algb), as a [`Law`]: its own state
/// is y_i (m values).
impl Law for StateLaw {
    fn name(&self) -> &'static str {
        "state"
    }

    fn order(&self) -> usize {
        StateLaw::order(self)
    }

    fn own_len(&self, dim: usize) -> usize {
        dim
    }

    fn estimator_gain(&self) -> f64 {
        self.gains().alpha3
    }

    fn control(&self, input: LawInput<'_>, own_rate: &mut [f64], accel: &mut [f64]) {
        let (y, g) = (input.own, input.gradient);
        on_derivatives!(input.derivatives, |d| self.apply(d, y, g, own_rate, accel));
    }

    fn own_rates(&self, input: LawInput<'_>, own_rate: &mut [f64]) {
        let g = input.gradient;
        on_derivatives!(input.derivatives, |d| self.integral_rate(d, g, own_rate));
    }

    /// y* = f(x*, 0, …)/α2 (Theorem `tm.equ1`).
    fn own_at_rest(&self, _decision: &[f64], drift: &[f64], own: &mut [f64]) {
        for (y, f) in own.iter_mut().zip(drift) {
            *y = f / self.gains().alpha2;
        }
    }

    fn retuned(&self, gains: &Gains) -> Option<Result<Arc<dyn Law>, GainsError>> {
        let law = StateLaw::new(*gains, self.polynomial().clone());
        Some(law.map(|l| Arc::new(l) as Arc<dyn Law>))
    }

    fn paper(&self) -> Option<&StateLaw> {
        Some(self)
    }
}
