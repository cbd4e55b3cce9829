//! Assumption 1 (`ass.G`) and Lemma `lem.M` on the communication digraph.
//!
//! Lemma `lem.M`: H = L ⊗ I_N + M has its spectrum in the open right half-plane and
//! Q H + Hᵀ Q = I has a solution Q > 0. In the estimator's about-major order H decouples into
//! N blocks H_j = L + diag(a_1j, …, a_Nj), one per estimated player j, so Q is block-diagonal
//! there and only N×N problems are solved. (The printed "L + M positive definite" is false as
//! a quadratic form on unbalanced digraphs; we test the spectrum.)

use super::verdict::{CheckId, Evidence, Item, Verdict};
use super::{local, lyapunov};
use crate::graph::Digraph;
use nalgebra::DMatrix;

/// Assumption 1, decided on the graph itself.
pub fn strong_connectivity(graph: &Digraph) -> Item {
    let error = graph.check_strongly_connected().err();
    Item::new(
        CheckId::StronglyConnected,
        Verdict::flag(error.is_none()),
        Evidence::Connectivity(error),
    )
}

/// The numbers of Lemma `lem.M`.
#[derive(Clone, Debug, PartialEq)]
pub struct LemmaM {
    /// min Re λ(L ⊗ I_N + M) (NaN when an eigenvalue iteration failed).
    pub min_real_eig: f64,
    /// (λ_min(Q), λ_max(Q), max residual) over the blocks; `None` when one is singular.
    pub q: Option<(f64, f64, f64)>,
    /// Why the blocks were not solved (too many players), if they were not.
    pub skipped: Option<String>,
}

/// The most players whose N blocks of N×N eigenvalue and Lyapunov problems (about 30·N⁴ flops
/// in all) Lemma `lem.M` solves; above it the lemma is reported unknown, saying so.
pub const MAX_LEMMA_M_PLAYERS: usize = 120;

impl LemmaM {
    /// Solves the N blocks of `graph`.
    /// # Examples
    ///
    /// The paper's Example 2 graph, a weight-unbalanced digraph: Q > 0 exists.
    ///
    /// ```
    /// use nashflow::check::LemmaM;
    /// use nashflow::graph::Digraph;
    ///
    /// let arrows = [(1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 1), (1, 5), (4, 2)];
    /// let lemma = LemmaM::of(&Digraph::from_arrows(6, &arrows)?);
    /// assert!(lemma.min_real_eig > 0.0 && lemma.q.is_some_and(|(lo, _, res)| lo > 0.0 && res < 1e-10));
    /// # Ok::<(), nashflow::graph::GraphError>(())
    /// ```
    pub fn of(graph: &Digraph) -> Self {
        let n = graph.players();
        if n > MAX_LEMMA_M_PLAYERS {
            let why = format!(
                "not evaluated: {n} players would take {n} blocks of {n}×{n} eigenvalue and Lyapunov problems (about {:.1e} flops), above the {MAX_LEMMA_M_PLAYERS} players checked",
                30.0 * (n as f64).powi(4)
            );
            return LemmaM {
                min_real_eig: f64::NAN,
                q: None,
                skipped: Some(why),
            };
        }
        let (lap, adj) = (graph.laplacian(), graph.adjacency());
        let eye = DMatrix::identity(n, n);
        let mut min_real_eig = f64::INFINITY;
        let mut q = Some((f64::INFINITY, 0.0f64, 0.0f64));
        for j in 0..n {
            let mut h = lap.clone();
            for i in 0..n {
                h[(i, i)] += adj[(i, j)];
            }
            match local::eigenvalues(&h) {
                Some(ev) => ev
                    .iter()
                    .for_each(|l| min_real_eig = min_real_eig.min(l.re)),
                None => min_real_eig = f64::NAN,
            }
            q = match (q, lyapunov::solve(&h, &eye)) {
                (Some((lo, hi, res)), Ok(qj)) => {
                    let ev = qj.symmetric_eigenvalues();
                    Some((
                        lo.min(ev.min()),
                        hi.max(ev.max()),
                        res.max(lyapunov::residual(&h, &qj, &eye)),
                    ))
                }
                _ => None,
            };
        }
        LemmaM {
            min_real_eig,
            q,
            skipped: None,
        }
    }

    /// λ_max(Q)/λ_min(Q).
    pub fn q_condition(&self) -> Option<f64> {
        self.q.map(|(lo, hi, _)| hi / lo)
    }

    /// The verdicts of parts (i) and (ii).
    pub fn items(&self) -> [Item; 2] {
        if let Some(why) = &self.skipped {
            let unknown = |id| Item::new(id, Verdict::unknown(why.clone()), Evidence::None);
            return [
                unknown(CheckId::LemmaMSpectrum),
                unknown(CheckId::LemmaMLyapunov),
            ];
        }
        let spectrum = Item::new(
            CheckId::LemmaMSpectrum,
            Verdict::positive(self.min_real_eig),
            Evidence::Spectrum {
                min_real: self.min_real_eig,
            },
        );
        let lyapunov = match self.q {
            Some((lo, _, residual)) => Item::new(
                CheckId::LemmaMLyapunov,
                Verdict::positive(lo),
                Evidence::Lyapunov {
                    symbol: "Q",
                    min_eig: lo,
                    condition: self.q_condition(),
                    residual,
                },
            ),
            None => Item::new(
                CheckId::LemmaMLyapunov,
                Verdict::Fails { margin: None },
                Evidence::LyapunovSingular("the Lyapunov equation is singular".into()),
            ),
        };
        [spectrum, lyapunov]
    }
}
