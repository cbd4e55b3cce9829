//! `consensus-gradient`, after Ye & Hu, "Distributed Nash equilibrium seeking by a
//! consensus based approach", IEEE Transactions on Automatic Control, 2017: each player
//! descends its partial gradient on its own view,
//!
//! v_i = −α1 ∇_{x_i}J_i(x_i, x̂^i_{−i}),
//!
//! with the estimates x̂^i kept by the estimator (s.algc) with gain α3, all N² of them, as the
//! paper's law keeps them. A first-order law: applied to players of order n by
//! [`super::first_order`]. See docs/maths.md, "Baseline laws".

use super::first_order::{self, Velocity, VelocityInput};
use super::keys::LawEntry;

/// v_i = −α1 ∇_{x_i}J_i on the player's own view, estimates by (s.algc) with gain α3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConsensusGradient {
    /// α1, the gradient's weight.
    pub alpha1: f64,
    /// α3, the estimator's gain.
    pub alpha3: f64,
}

impl Velocity for ConsensusGradient {
    fn name(&self) -> &'static str {
        "consensus-gradient"
    }

    fn estimator_gain(&self) -> f64 {
        self.alpha3
    }

    fn add_into(&self, input: VelocityInput<'_>, out: &mut [f64]) {
        first_order::descend(self.alpha1, input.gradient, out);
    }
}

/// The scenario entry: keys `alpha1`, `alpha3`, `apply` and, for a cascade, `eps`.
pub const ENTRY: LawEntry = LawEntry {
    kind: "consensus-gradient",
    build: |keys, order| {
        let velocity = ConsensusGradient {
            alpha1: keys.gain("alpha1")?,
            alpha3: keys.gain("alpha3")?,
        };
        first_order::from_keys(velocity, keys, order)
    },
};
