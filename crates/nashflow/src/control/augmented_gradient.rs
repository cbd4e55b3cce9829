//! `augmented-gradient`, after Gadjov & Pavel, "A passivity-based approach to Nash
//! equilibrium seeking over networks", IEEE Transactions on Automatic Control, 2019: the
//! player's own estimate x̂_i^i is its decision itself, the others follow the augmented
//! estimator ([`super::EstimatorKind::Augmented`]),
//!
//! dx̂_j^i/dt = −α3 Σ_k a_ik (x̂_j^i − x̂_j^k), j ≠ i, with x̂_k^k := x_k,
//!
//! and the player moves against its gradient and towards its neighbours' estimates of it,
//!
//! v_i = −α3 Σ_k a_ik (x_i − x̂_i^k) − α1 ∇_{x_i}J_i(x_i, x̂^i_{−i}).
//!
//! The term −α3 Σ_k a_ik (x_i − x̂_i^k) is a Laplacian's, which on a weight-unbalanced digraph
//! is not positive semidefinite: the design assumes an undirected (or balanced) graph. A
//! first-order law: applied to players of order n by [`super::first_order`]. See
//! docs/maths.md, "Baseline laws".

use super::estimator::EstimatorKind;
use super::first_order::{self, Velocity, VelocityInput};
use super::keys::LawEntry;

/// v_i = −α3 Σ_k a_ik (x_i − x̂_i^k) − α1 ∇_{x_i}J_i, estimates by the augmented estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AugmentedGradient {
    /// α1, the gradient's weight.
    pub alpha1: f64,
    /// α3, the gain of the estimator and of the disagreement term.
    pub alpha3: f64,
}

impl Velocity for AugmentedGradient {
    fn name(&self) -> &'static str {
        "augmented-gradient"
    }

    fn estimator_gain(&self) -> f64 {
        self.alpha3
    }

    fn estimator(&self) -> EstimatorKind {
        EstimatorKind::Augmented
    }

    fn add_into(&self, input: VelocityInput<'_>, out: &mut [f64]) {
        first_order::descend(self.alpha1, input.gradient, out);
        for (o, d) in out.iter_mut().zip(input.disagreement) {
            *o -= self.alpha3 * d;
        }
    }
}

/// The scenario entry: keys `alpha1`, `alpha3`, `apply` and, for a cascade, `eps`.
pub const ENTRY: LawEntry = LawEntry {
    kind: "augmented-gradient",
    build: |keys, order| {
        let velocity = AugmentedGradient {
            alpha1: keys.gain("alpha1")?,
            alpha3: keys.gain("alpha3")?,
        };
        first_order::from_keys(velocity, keys, order)
    },
};
