//! What a check returns: which condition ([`CheckId`]), its [`Verdict`] and the numbers behind
//! it ([`Evidence`]). Data only; [`super::wording`] turns it into sentences.

use crate::dynamics::LipschitzBound;
use crate::graph::GraphError;
use serde::Serialize;

/// The outcome of one check. A margin, where the condition has a size, is > 0 (or ≥ 0 for
/// convexity) when it holds and below that when it fails; the constructors keep it so.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Verdict {
    /// The condition holds, by `margin` where it has a size.
    Holds {
        /// How far inside the condition (≥ 0).
        margin: Option<f64>,
    },
    /// The condition fails, by `margin` where it has a size.
    Fails {
        /// How far outside the condition (≤ 0; `None` when not a number).
        margin: Option<f64>,
    },
    /// The condition cannot be decided.
    Unknown {
        /// Why not.
        reason: String,
    },
}

impl Verdict {
    /// Holds when `margin > 0`, fails otherwise (a NaN margin fails with no margin).
    /// # Examples
    ///
    /// ```
    /// use nashflow::check::Verdict;
    ///
    /// assert!(Verdict::positive(0.5).holds() && Verdict::positive(-0.5).fails());
    /// assert_eq!(Verdict::positive(f64::NAN).margin(), None);
    /// ```
    pub fn positive(margin: f64) -> Verdict {
        Verdict::by_margin(margin, margin > 0.0)
    }

    /// Holds when `margin ≥ 0`, fails otherwise.
    pub fn non_negative(margin: f64) -> Verdict {
        Verdict::by_margin(margin, margin >= 0.0)
    }

    /// Holds with `margin` when `holds`, else fails with it (a NaN margin is dropped).
    fn by_margin(margin: f64, holds: bool) -> Verdict {
        let margin = Some(margin).filter(|m| !m.is_nan());
        if holds {
            Verdict::Holds { margin }
        } else {
            Verdict::Fails { margin }
        }
    }

    /// Holds or fails with no size.
    pub fn flag(holds: bool) -> Verdict {
        if holds {
            Verdict::Holds { margin: None }
        } else {
            Verdict::Fails { margin: None }
        }
    }

    /// Unknown, for `reason`.
    pub fn unknown(reason: impl Into<String>) -> Verdict {
        Verdict::Unknown {
            reason: reason.into(),
        }
    }

    /// The margin, if the verdict has one.
    pub fn margin(&self) -> Option<f64> {
        match self {
            Verdict::Holds { margin } | Verdict::Fails { margin } => *margin,
            Verdict::Unknown { .. } => None,
        }
    }

    /// `holds`, `fails` or `unknown`.
    pub fn name(&self) -> &'static str {
        match self {
            Verdict::Holds { .. } => "holds",
            Verdict::Fails { .. } => "fails",
            Verdict::Unknown { .. } => "unknown",
        }
    }

    /// True for [`Verdict::Holds`].
    pub fn holds(&self) -> bool {
        matches!(self, Verdict::Holds { .. })
    }

    /// True for [`Verdict::Fails`].
    pub fn fails(&self) -> bool {
        matches!(self, Verdict::Fails { .. })
    }
}

/// Every condition the checker decides, with the paper's labels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum CheckId {
    /// Assumption 1 (`ass.G`): the digraph is strongly connected.
    StronglyConnected,
    /// Lemma `lem.M` (i): the spectrum of L ⊗ I_N + M is in the open right half-plane.
    LemmaMSpectrum,
    /// Lemma `lem.M` (ii): Q > 0 with Q(L ⊗ I_N + M) + (…)ᵀQ = I.
    LemmaMLyapunov,
    /// Assumption 2 (`ass.non`): the drift is Lipschitz-like.
    DriftLipschitz,
    /// Assumption 3 (`ass.fun`): J_i is convex in x_i.
    Convexity,
    /// Assumption 4 (`ass.func`): F is ω-strongly monotone.
    StrongMonotonicity,
    /// Assumption 4 (`ass.func`): F is θ-Lipschitz.
    GradientLipschitz,
    /// The reference equilibrium could be computed (listed only when it could not).
    ReferenceEquilibrium,
    /// Lemma `lem.cp`: P > 0 with PA + AᵀP = −I.
    LyapunovP,
    /// Theorem `lem.con1`: ρ1..ρ4 > 0.
    StateCertificate,
    /// The guideline ε^{n−1} < α2 < α1 < εⁿ.
    Guideline,
    /// Lemma `lem.cp`: R > 0 with RB + BᵀR = −I (observer).
    LyapunovR,
    /// Theorem `Th.con2`: ρ̂1..ρ̂5 > 0.
    OutputCertificate,
    /// Local exponential stability of the closed loop at its equilibrium.
    LocalStability,
}

/// How ω, θ and convexity were obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    /// At one point: the Jacobian of F is constant, so exact.
    Exact,
    /// Over this many points of a box around x* (an estimate).
    Box {
        /// Points sampled.
        points: usize,
    },
}

/// A pair of points showing that F is not monotone: (x − y)ᵀ(F(x) − F(y)) < 0.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Witness {
    /// x.
    pub x: Vec<f64>,
    /// y.
    pub y: Vec<f64>,
    /// (x − y)ᵀ(F(x) − F(y)).
    pub inner_product: f64,
}

/// The numbers behind a verdict.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Evidence {
    /// No numbers (the verdict says it all, or is unknown with its reason).
    None,
    /// Strong connectivity: the error when the graph is not strongly connected.
    Connectivity(Option<GraphError>),
    /// min Re λ of a matrix that should be Hurwitz-negated.
    Spectrum {
        /// min Re λ.
        min_real: f64,
    },
    /// A solved Lyapunov equation X A + Aᵀ X = C.
    Lyapunov {
        /// X's name: `Q`, `P` or `R`.
        symbol: &'static str,
        /// λ_min(X).
        min_eig: f64,
        /// λ_max(X)/λ_min(X), where reported.
        condition: Option<f64>,
        /// max |X A + Aᵀ X − C|.
        residual: f64,
    },
    /// A Lyapunov equation without a solution, with the solver's message.
    LyapunovSingular(String),
    /// The drift's constants of Assumption 2.
    Lipschitz(LipschitzBound),
    /// Constants that hold in a region, and the largest |x^(l)| component (l ≥ 1) a run
    /// reached, inside that region.
    LipschitzOnRun {
        /// The constants and their region.
        bound: LipschitzBound,
        /// The largest |x^(l)| component, l = 1..n−1, over the run.
        reached: f64,
    },
    /// A property of the Jacobian of F (convexity, ω or θ) and how it was obtained.
    Gradient {
        /// The value: min λ of the own-blocks, ω or θ.
        value: f64,
        /// Exact or sampled.
        sampling: Basis,
        /// For ω < 0: a pair of points proving it.
        witness: Option<Witness>,
    },
    /// The values of a certificate (ρ or ρ̂).
    Certificate {
        /// `ρ` or `ρ̂`.
        symbol: &'static str,
        /// ρ1.. or ρ̂1...
        values: Vec<f64>,
    },
    /// The guideline's four numbers.
    Guideline {
        /// ε^{n−1}.
        eps_low: f64,
        /// α2.
        alpha2: f64,
        /// α1.
        alpha1: f64,
        /// εⁿ.
        eps_high: f64,
    },
    /// The spectral abscissa of the closed loop's Jacobian at its equilibrium.
    Local {
        /// max Re λ.
        abscissa: f64,
    },
}

/// One decided condition.
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    /// Which condition.
    pub id: CheckId,
    /// Its verdict.
    pub verdict: Verdict,
    /// The numbers behind it.
    pub evidence: Evidence,
    /// True when the numbers come from sampling or hold only in a region, not everywhere.
    pub estimated: bool,
}

impl Item {
    /// An exact item.
    pub(crate) fn new(id: CheckId, verdict: Verdict, evidence: Evidence) -> Self {
        Item {
            id,
            verdict,
            evidence,
            estimated: false,
        }
    }

    /// Marks the item as estimated when `estimated` is set.
    pub(crate) fn estimated(mut self, estimated: bool) -> Self {
        self.estimated = estimated;
        self
    }
}

impl Serialize for Item {
    /// `{ item, verdict, margin, reason, estimated }`, the `check --json` form.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("Item", 5)?;
        st.serialize_field("item", self.id.title())?;
        st.serialize_field("verdict", self.verdict.name())?;
        st.serialize_field("margin", &self.verdict.margin())?;
        st.serialize_field("reason", &self.reason())?;
        st.serialize_field("estimated", &self.estimated)?;
        st.end()
    }
}
