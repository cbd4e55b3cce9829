//! How a first-order NE-seeking law drives players of order n (`algorithm.apply`).
//!
//! A first-order law ([`Velocity`]) commands v_i, the velocity ẋ_i it would give a player that
//! is a pure integrator. Applied to players x_i^(n) = f_i + u_i of order n:
//! - `direct` (dynamics-blind): u_i = v_i on x_i^(n);
//! - `cascade`: the law runs on a virtual first-order decision r_i, ṙ_i = v_i, which is what
//!   the player's gradient reads as its own decision and what its messages carry; the plant
//!   tracks r_i by u_i = −Σ_{l=0}^{n−1} C(n,l) ε^{n−l} (x_i^(l) − [l = 0] r_i), which puts
//!   all n poles of the tracking loop at −ε (its characteristic polynomial is (s + ε)^n).
//!
//! For n = 1 the two are the same law, and only `direct` is accepted. Neither compensates the
//! drift f_i, so where f_i ≠ 0 at the Nash equilibrium the closed loop comes to rest
//! elsewhere (`check` says where). See docs/maths.md, "Baseline laws".

use super::estimator::EstimatorKind;
use super::keys::{LawKeyError, LawKeys};
use super::law::{Law, LawInput};
use std::fmt::Debug;
use std::sync::Arc;

/// A first-order law: v_i from what the player reads ([`VelocityInput`]).
pub trait Velocity: Debug + Send + Sync + 'static {
    /// Its name, as scenario files and reports give it.
    fn name(&self) -> &'static str;

    /// The gain α3 of the estimator that keeps its estimates.
    fn estimator_gain(&self) -> f64;

    /// Which estimator that is: the paper's (s.algc) by default.
    fn estimator(&self) -> EstimatorKind {
        EstimatorKind::Paper
    }

    /// v_i *added* to `out` (m values). Linear in what it reads, so the same code gives its
    /// Jacobian-vector product.
    fn add_into(&self, input: VelocityInput<'_>, out: &mut [f64]);
}

/// −α1 ∇_{x_i}J_i added to `out`: the gradient step every baseline takes.
#[inline]
pub fn descend(alpha1: f64, gradient: &[f64], out: &mut [f64]) {
    for (o, g) in out.iter_mut().zip(gradient) {
        *o -= alpha1 * g;
    }
}

/// What a first-order law reads (see [`LawInput`]).
#[derive(Clone, Copy, Debug)]
pub struct VelocityInput<'a> {
    /// ∇_{x_i}J_i on the player's own view (d_i, x̂^i_{−i}).
    pub gradient: &'a [f64],
    /// Σ_k a_ik (d_i − x̂_i^k) under the augmented estimator, else empty (read as 0).
    pub disagreement: &'a [f64],
}

impl<'a> From<&LawInput<'a>> for VelocityInput<'a> {
    fn from(input: &LawInput<'a>) -> Self {
        VelocityInput {
            gradient: input.gradient,
            disagreement: input.disagreement,
        }
    }
}

/// How v_i becomes the input of a player of order n.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Apply {
    /// u_i = v_i.
    Direct,
    /// ṙ_i = v_i, and the plant tracks r_i with all poles at −ε.
    Cascade {
        /// ε, the tracking loop's pole.
        eps: f64,
    },
}

/// A first-order law applied to players of order n, as a [`Law`].
#[derive(Clone, Debug)]
pub struct FirstOrder<V> {
    velocity: V,
    order: usize,
    apply: Apply,
    /// C(n,l) ε^{n−l}, l = 0..n−1 (cascade only).
    tracking: Vec<f64>,
}

/// Why a first-order law cannot be applied as asked.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ApplyError {
    /// ε not finite and positive.
    #[error("eps = {0}: must be finite and > 0")]
    Eps(f64),
    /// A cascade on first-order players.
    #[error(
        "players of order 1 are first-order already: \"cascade\" and \"direct\" are the same law there; use \"direct\""
    )]
    CascadeOfOrderOne,
    /// Order 0.
    #[error("the order must be at least 1")]
    Order,
}

impl<V: Velocity> FirstOrder<V> {
    /// `velocity` applied by `apply` to players of order `order`.
    ///
    /// # Errors
    /// [`ApplyError`] for an order of 0, a cascade at order 1 or an ε that is not positive.
    pub fn new(velocity: V, order: usize, apply: Apply) -> Result<Self, ApplyError> {
        if order == 0 {
            return Err(ApplyError::Order);
        }
        let tracking = match apply {
            Apply::Direct => Vec::new(),
            Apply::Cascade { eps } => {
                if !(eps.is_finite() && eps > 0.0) {
                    return Err(ApplyError::Eps(eps));
                }
                if order == 1 {
                    return Err(ApplyError::CascadeOfOrderOne);
                }
                (0..order)
                    .map(|l| binomial(order, l) * eps.powi((order - l) as i32))
                    .collect()
            }
        };
        Ok(FirstOrder {
            velocity,
            order,
            apply,
            tracking,
        })
    }

    /// The first-order law.
    pub fn velocity(&self) -> &V {
        &self.velocity
    }

    /// How it is applied.
    pub fn apply(&self) -> &Apply {
        &self.apply
    }

    fn is_cascade(&self) -> bool {
        !self.tracking.is_empty()
    }
}

/// C(n, l), exactly for the orders a scenario allows.
fn binomial(n: usize, l: usize) -> f64 {
    (0..l).fold(1.0, |c, j| c * (n - j) as f64 / (j + 1) as f64)
}

impl<V: Velocity> Law for FirstOrder<V> {
    fn name(&self) -> &'static str {
        self.velocity.name()
    }

    fn order(&self) -> usize {
        self.order
    }

    fn own_len(&self, dim: usize) -> usize {
        if self.is_cascade() { dim } else { 0 }
    }

    fn estimator_gain(&self) -> f64 {
        self.velocity.estimator_gain()
    }

    fn estimator(&self) -> EstimatorKind {
        self.velocity.estimator()
    }

    fn announces_own(&self) -> bool {
        self.is_cascade()
    }

    fn control(&self, input: LawInput<'_>, own_rate: &mut [f64], accel: &mut [f64]) {
        if !self.is_cascade() {
            self.velocity.add_into((&input).into(), accel);
            return;
        }
        self.own_rates(input, own_rate);
        let (d, r) = (input.derivatives, input.own);
        for (c, u) in accel.iter_mut().enumerate() {
            let mut s = self.tracking[0] * (d.get(0, c) - r[c]);
            for (l, k) in self.tracking.iter().enumerate().skip(1) {
                s += k * d.get(l, c);
            }
            *u -= s;
        }
    }

    fn own_rates(&self, input: LawInput<'_>, own_rate: &mut [f64]) {
        own_rate.fill(0.0);
        self.velocity.add_into((&input).into(), own_rate);
    }

    /// Cascade: r_i = x_i − f_i/ε^n, where the tracking input cancels the drift.
    fn own_at_rest(&self, decision: &[f64], drift: &[f64], own: &mut [f64]) {
        if let Some(k0) = self.tracking.first() {
            for ((r, x), f) in own.iter_mut().zip(decision).zip(drift) {
                *r = x - f / k0;
            }
        }
    }
}

/// Reads `apply` (default `direct`) and, for a cascade, `eps`, and applies `velocity` to
/// players of order `order`: what every first-order law's scenario entry does.
///
/// # Errors
/// A key that is missing or wrong, named.
pub fn from_keys<V: Velocity>(
    velocity: V,
    keys: &mut dyn LawKeys,
    order: usize,
) -> Result<Arc<dyn Law>, LawKeyError> {
    let apply = match keys.choice("apply", &["direct", "cascade"], "direct")? {
        "cascade" => Apply::Cascade {
            eps: keys.gain("eps")?,
        },
        _ => Apply::Direct,
    };
    FirstOrder::new(velocity, order, apply)
        .map(|law| Arc::new(law) as Arc<dyn Law>)
        .map_err(|e| LawKeyError::new("apply", e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tracking_polynomial_is_s_plus_eps_to_the_n() {
        // (s + 2)^3 = s^3 + 6 s^2 + 12 s + 8: u = −(8 (x − r) + 12 ẋ + 6 ẍ)
        #[derive(Debug)]
        struct Still;
        impl Velocity for Still {
            fn name(&self) -> &'static str {
                "still"
            }
            fn estimator_gain(&self) -> f64 {
                1.0
            }
            fn add_into(&self, _: VelocityInput<'_>, _: &mut [f64]) {}
        }
        let law = FirstOrder::new(Still, 3, Apply::Cascade { eps: 2.0 }).unwrap();
        assert_eq!(law.tracking, [8.0, 12.0, 6.0]);
        assert_eq!(
            FirstOrder::new(Still, 1, Apply::Cascade { eps: 2.0 }).unwrap_err(),
            ApplyError::CascadeOfOrderOne
        );
        assert_eq!(binomial(5, 2), 10.0);
    }
}
