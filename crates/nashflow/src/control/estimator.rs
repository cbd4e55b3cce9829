//! The estimator (s.algc): every player i keeps an estimate x̂_j^i of every player j, itself
//! included, and
//!
//! dx̂_j^i/dt = −α3 ( Σ_k a_ik (x̂_j^i − x̂_j^k) + a_ij (x̂_j^i − x_j) ).
//!
//! Stacked over i this is dx̂/dt = −α3 ((L ⊗ I_N ⊗ I_m) x̂ + (M ⊗ I_m)(x̂ − 1_N ⊗ x)) (csys).
//! Player i needs only what its in-neighbours k send: their estimate vectors x̂^k and their own
//! decisions x_k (the pinning term a_ij (x̂_j^i − x_j) is non-zero only for in-neighbours j).
//! Cost per in-edge: 3·N·m + 3·m flops. Memory: holder i's N·m estimates are read and written
//! once per four in-neighbours (each neighbour's vector read once), so at the ring's in-degree
//! of about two one evaluation moves about four state vectors' worth of estimates.

use crate::graph::Player;

/// Which estimator a law keeps its estimates x̂^i with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum EstimatorKind {
    /// The paper's (s.algc): consensus with the in-neighbours' estimates, and each estimate of
    /// an in-neighbour j pinned to j's own decision, −α3 a_ij (x̂_j^i − x_j).
    Paper,
    /// The augmented estimator of Gadjov & Pavel (2019): x̂_k^k is x_k itself, so consensus
    /// reads x_k in place of the sender's self-estimate and nothing is pinned:
    /// dx̂_j^i/dt = −α3 Σ_k a_ik (x̂_j^i − x̂_j^k), x̂_k^k := x_k. (The holder's own entry
    /// x̂_i^i follows the same formula and is read by nobody: its law uses x_i.)
    Augmented,
    /// None: the law's gradient reads every player's true decision (gradient play, not
    /// distributed), and the closed loop keeps no estimates (nothing calls the estimator).
    FullInformation,
}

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
///
/// The messages are taken [`BATCH`] at a time and each batch is one pass over the N·m
/// entries (`own` and the batch's estimate vectors read once, `out` written once), so a
/// holder with up to four in-neighbours costs one pass instead of one per neighbour.
#[inline(always)]
pub fn estimator_rhs_into<'a>(
    alpha3: f64,
    own: &[f64],
    inbox: impl ExactSizeIterator<Item = Message<'a>>,
    out: &mut [f64],
) {
    estimator_kind_rhs_into(EstimatorKind::Paper, alpha3, own, inbox, out);
}

/// [`estimator_rhs_into`] for the estimator `kind`: (s.algc), or the augmented one, whose
/// per-message term at the sender's block k reads −α3 a_ik (x̂_k^k − x_k) (the sender's
/// self-estimate replaced by its decision) in place of the pinning term.
#[inline(always)]
pub fn estimator_kind_rhs_into<'a>(
    kind: EstimatorKind,
    alpha3: f64,
    own: &[f64],
    mut inbox: impl ExactSizeIterator<Item = Message<'a>>,
    out: &mut [f64],
) {
    let mut remaining = inbox.len();
    if remaining == 0 {
        out.fill(0.0);
        return;
    }
    let mut first = true;
    let mut next = || inbox.next().expect("an exact-size inbox");
    while remaining > 0 {
        let count = remaining.min(BATCH);
        match count {
            1 => batch_pass::<1>(
                (kind, alpha3),
                own,
                std::array::from_fn(|_| next()),
                out,
                first,
            ),
            2 => batch_pass::<2>(
                (kind, alpha3),
                own,
                std::array::from_fn(|_| next()),
                out,
                first,
            ),
            3 => batch_pass::<3>(
                (kind, alpha3),
                own,
                std::array::from_fn(|_| next()),
                out,
                first,
            ),
            _ => batch_pass::<BATCH>(
                (kind, alpha3),
                own,
                std::array::from_fn(|_| next()),
                out,
                first,
            ),
        }
        first = false;
        remaining -= count;
    }
}

/// Messages per pass of [`estimator_rhs_into`].
pub const BATCH: usize = 4;

/// out (= if `assign`, else +=) −α3·Σ_k a_ik (x̂^i − x̂^k) over the K messages in one pass,
/// then their pinning terms −α3·a_ik (x̂_k^i − x_k).
#[inline(always)]
fn batch_pass<const K: usize>(
    (kind, alpha3): (EstimatorKind, f64),
    own: &[f64],
    msgs: [Message<'_>; K],
    out: &mut [f64],
    assign: bool,
) {
    let w: [f64; K] = std::array::from_fn(|j| alpha3 * msgs[j].weight);
    let theirs: [&[f64]; K] = std::array::from_fn(|j| &msgs[j].estimates[..own.len()]);
    let term = |e: usize| -> f64 {
        let mine = own[e];
        let mut s = 0.0;
        for j in 0..K {
            s -= w[j] * (mine - theirs[j][e]);
        }
        s
    };
    let out = &mut out[..own.len()];
    if assign {
        for (e, o) in out.iter_mut().enumerate() {
            *o = term(e);
        }
    } else {
        for (e, o) in out.iter_mut().enumerate() {
            *o += term(e);
        }
    }
    for (msg, w) in msgs.iter().zip(w) {
        let m = msg.decision.len();
        let k = msg.from.index();
        // (s.algc) pins the holder's estimate of k; the augmented one swaps k's own
        let pinned = match kind {
            EstimatorKind::Paper | EstimatorKind::FullInformation => &own[k * m..(k + 1) * m],
            EstimatorKind::Augmented => &msg.estimates[k * m..(k + 1) * m],
        };
        for ((o, &mine), &truth) in out[k * m..(k + 1) * m]
            .iter_mut()
            .zip(pinned)
            .zip(msg.decision)
        {
            *o -= w * (mine - truth);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The batched passes against eq. (s.algc) written out entry by entry, for every in-degree
    /// from 0 to past two batches, m = 1 and m = 2.
    #[test]
    fn batched_passes_match_the_formula() {
        let players = 11;
        for m in [1, 2] {
            let nm = players * m;
            let value = |seed: usize, e: usize| ((seed * 31 + e * 7) as f64 * 0.37).sin() * 5.0;
            let vectors: Vec<Vec<f64>> = (0..players)
                .map(|k| (0..nm).map(|e| value(k, e)).collect())
                .collect();
            let decisions: Vec<Vec<f64>> = (0..players)
                .map(|k| (0..m).map(|c| value(100 + k, c)).collect())
                .collect();
            let own: Vec<f64> = (0..nm).map(|e| value(999, e)).collect();
            for degree in 0..=9 {
                let senders: Vec<usize> = (0..degree).map(|d| (d * 3 + 1) % players).collect();
                let weight = |d: usize| 0.5 + d as f64 * 0.25;
                let inbox = senders.iter().enumerate().map(|(d, &k)| Message {
                    from: Player::new(k),
                    weight: weight(d),
                    estimates: &vectors[k],
                    decision: &decisions[k],
                });
                let mut got = vec![f64::NAN; nm];
                estimator_rhs_into(1.7, &own, inbox, &mut got);
                for j in 0..players {
                    for (c, _) in decisions[j].iter().enumerate() {
                        let e = j * m + c;
                        let mut want = 0.0;
                        for (d, &k) in senders.iter().enumerate() {
                            want -= 1.7 * weight(d) * (own[e] - vectors[k][e]);
                            if k == j {
                                want -= 1.7 * weight(d) * (own[e] - decisions[k][c]);
                            }
                        }
                        assert!(
                            (got[e] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                            "m {m} degree {degree} entry {e}: {} vs {want}",
                            got[e]
                        );
                    }
                }
            }
        }
    }
}
