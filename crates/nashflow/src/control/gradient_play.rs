//! `gradient-play`, the full-information reference: every player descends its partial
//! gradient at the true profile,
//!
//! v_i = −α1 ∇_{x_i}J_i(x),
//!
//! reading every other player's decision as it is, with no graph and no estimates. It is not
//! distributed: it is what the distributed laws would do if each player saw everyone, the
//! yardstick they are measured against. A first-order law: applied to players of order n by
//! [`super::first_order`] (under a cascade, x is the profile of virtual decisions r). See
//! docs/maths.md, "Baseline laws".

use super::estimator::EstimatorKind;
use super::first_order::{self, Velocity, VelocityInput};
use super::keys::LawEntry;

/// v_i = −α1 ∇_{x_i}J_i(x) at the true profile.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradientPlay {
    /// α1, the gradient's weight.
    pub alpha1: f64,
}

impl Velocity for GradientPlay {
    fn name(&self) -> &'static str {
        "gradient-play"
    }

    /// No estimator runs: 0.
    fn estimator_gain(&self) -> f64 {
        0.0
    }

    fn estimator(&self) -> EstimatorKind {
        EstimatorKind::FullInformation
    }

    fn add_into(&self, input: VelocityInput<'_>, out: &mut [f64]) {
        first_order::descend(self.alpha1, input.gradient, out);
    }
}

/// The scenario entry: keys `alpha1`, `apply` and, for a cascade, `eps`.
pub const ENTRY: LawEntry = LawEntry {
    kind: "gradient-play",
    build: |keys, order| {
        let velocity = GradientPlay {
            alpha1: keys.gain("alpha1")?,
        };
        first_order::from_keys(velocity, keys, order)
    },
};
