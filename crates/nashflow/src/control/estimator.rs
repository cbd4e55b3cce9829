//! The estimator (s.algc): every player i keeps an estimate x̂_j^i of every player j, itself
//! included, and
//!
//! dx̂_j^i/dt = −α3 ( Σ_k a_ik (x̂_j^i − x̂_j^k) + a_ij (x̂_j^i − x_j) ).
//!
//! Stacked over i this is dx̂/dt = −α3 ((L ⊗ I_N ⊗ I_m) x̂ + (M ⊗ I_m)(x̂ − 1_N ⊗ x)) (csys).
//! Player i needs only what its in-neighbours k send: their estimate vectors x̂^k and their own
//! decisions x_k (the pinning term a_ij (x̂_j^i − x_j) is non-zero only for in-neighbours j).
//! Cost per in-edge: 3·N·m + 3·m flops.

use crate::graph::Player;

/// What player i receives from in-neighbour k.
#[derive(Clone, Copy, Debug)]
pub struct Message<'a> {
    /// The sender k.
    pub from: Player,
    /// a_ik.
    pub weight: f64,
    /// x̂^k, the sender's N·m estimates.
    pub estimates: &'a [f64],
    /// x_k, the sender's own decision (m values).
    pub decision: &'a [f64],
}

/// dx̂^i/dt of eq. (s.algc) for holder i with estimates `own` (N·m values) from its `inbox`,
/// written into `out` (N·m values). The map is linear in (x̂, x), so applied to directions it
/// gives the Jacobian-vector product.
pub fn estimator_rhs_into<'a>(
    alpha3: f64,
    own: &[f64],
    inbox: impl Iterator<Item = Message<'a>>,
    out: &mut [f64],
) {
    out.fill(0.0);
    for msg in inbox {
        let w = alpha3 * msg.weight;
        for ((o, &mine), &theirs) in out.iter_mut().zip(own).zip(msg.estimates) {
            *o -= w * (mine - theirs);
        }
        let m = msg.decision.len();
        let k = msg.from.index();
        for ((o, &mine), &truth) in out[k * m..(k + 1) * m]
            .iter_mut()
            .zip(&own[k * m..(k + 1) * m])
            .zip(msg.decision)
        {
            *o -= w * (mine - truth);
        }
    }
}
