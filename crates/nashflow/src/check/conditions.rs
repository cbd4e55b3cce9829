//! The gain conditions of the theorems: Lemma `lem.cp` (P, and R for the observer), the
//! certificates ρ1..ρ4 (Theorem `lem.con1`) and ρ̂1..ρ̂5 (Theorem `Th.con2`) with the formulas
//! of [`super::certificate`], and the guideline ε^{n−1} < α2 < α1 < εⁿ.

use super::certificate::{CertificateInputs, observer_matrix};
use super::lyapunov;
use super::monotonicity::Monotonicity;
use super::verdict::{CheckId, Evidence, Item, Verdict};
use crate::control::{Law, Observer};
use crate::dynamics::LipschitzBound;
use nalgebra::DMatrix;

/// The numbers of the gain conditions, where they could be computed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GainConditions {
    /// max |PA + AᵀP + I|.
    pub p_residual: Option<f64>,
    /// p̄.
    pub p_bar: Option<f64>,
    /// ρ1..ρ4.
    pub rho: Option<[f64; 4]>,
    /// ε^{n−1} < α2 < α1 < εⁿ.
    pub guideline: Option<bool>,
    /// max |RB + BᵀR + I| (output law).
    pub r_residual: Option<f64>,
    /// μ̄ (output law).
    pub mu_bar: Option<f64>,
    /// ρ̂1..ρ̂5 (output law).
    pub rho_hat: Option<[f64; 5]>,
    /// The verdicts, in the order of the paper.
    pub items: Vec<Item>,
}

/// Decides the gain conditions of `law` (and `observer`) on dynamics of order `order`, with
/// N = `players`, the drift's constants `lipschitz` and the game's `monotonicity`.
pub fn gain_conditions(
    law: &dyn Law,
    observer: Option<&Observer>,
    players: usize,
    lipschitz: Option<&LipschitzBound>,
    monotonicity: &Monotonicity,
) -> GainConditions {
    let order = law.order();
    let mut out = GainConditions::default();
    let law = match (law.paper(), order) {
        (Some(paper), 2..) => paper,
        (paper, _) => {
            let why = match paper {
                None => format!(
                    "not applicable: the paper's certificates are for its laws (s.al) and (o.al), not `{}`",
                    law.name()
                ),
                Some(_) => "n = 1: the proofs need n ≥ 2; no certificate applies".into(),
            };
            let item = Item::new(
                CheckId::StateCertificate,
                Verdict::unknown(why),
                Evidence::None,
            );
            out.items.push(item);
            return out;
        }
    };
    let (p, p_item) = solve_lyapunov(CheckId::LyapunovP, "P", &law.polynomial().companion());
    out.items.push(p_item);
    let Some((p, residual)) = p else { return out };
    out.p_residual = Some(residual);
    let gains = *law.gains();
    let (l_x, l_derivatives) = match lipschitz {
        Some(l) => (l.l_x, l.l_derivatives.clone()),
        None => (f64::NAN, vec![f64::NAN; order - 1]),
    };
    let inputs = CertificateInputs {
        order,
        players,
        k: law.polynomial().coefficients().to_vec(),
        alpha1: gains.alpha1,
        alpha2: gains.alpha2,
        alpha3: gains.alpha3,
        eps: gains.eps,
        omega: monotonicity.omega,
        theta: monotonicity.theta,
        l_x,
        l_derivatives,
        p,
    };
    out.p_bar = Some(inputs.p_bar());
    let rho = inputs.rho();
    out.rho = Some(rho);
    let estimated = monotonicity.estimated();
    out.items
        .push(certificate(CheckId::StateCertificate, "ρ", &rho).estimated(estimated));
    let guideline = inputs.guideline();
    out.guideline = Some(guideline);
    out.items.push(Item::new(
        CheckId::Guideline,
        Verdict::flag(guideline),
        Evidence::Guideline {
            eps_low: gains.eps.powi(order as i32 - 1),
            alpha2: gains.alpha2,
            alpha1: gains.alpha1,
            eps_high: gains.eps.powi(order as i32),
        },
    ));
    if let Some(obs) = observer {
        output_conditions(&mut out, obs, &inputs, estimated);
    }
    out
}

/// The output law's conditions of Theorem `Th.con2`, after (s.al)'s: R of the observer's
/// matrix, μ̄ and ρ̂.
fn output_conditions(
    out: &mut GainConditions,
    obs: &Observer,
    inputs: &CertificateInputs,
    estimated: bool,
) {
    // β_l is the coefficient of s^{n−l}: the polynomial stores the constant term first
    let beta: Vec<f64> = obs
        .polynomial()
        .coefficients()
        .iter()
        .rev()
        .copied()
        .collect();
    let (r, r_item) = solve_lyapunov(CheckId::LyapunovR, "R", &observer_matrix(&beta));
    out.items.push(r_item);
    if let Some((r, residual)) = r {
        out.r_residual = Some(residual);
        out.mu_bar = Some(inputs.mu_bar(obs.mu()));
        let rho_hat = inputs.rho_hat(obs.mu(), &r);
        out.rho_hat = Some(rho_hat);
        out.items
            .push(certificate(CheckId::OutputCertificate, "ρ̂", &rho_hat).estimated(estimated));
    }
}

/// Solves X A + Aᵀ X = −I and decides X > 0 as `id`; returns X with its residual when the
/// equation is solvable.
fn solve_lyapunov(
    id: CheckId,
    symbol: &'static str,
    a: &DMatrix<f64>,
) -> (Option<(DMatrix<f64>, f64)>, Item) {
    let minus_i = -DMatrix::<f64>::identity(a.nrows(), a.nrows());
    match lyapunov::solve(a, &minus_i) {
        Ok(x) => {
            let residual = lyapunov::residual(a, &x, &minus_i);
            let min_eig = x.symmetric_eigenvalues().min();
            let item = Item::new(
                id,
                Verdict::positive(min_eig),
                Evidence::Lyapunov {
                    symbol,
                    min_eig,
                    condition: None,
                    residual,
                },
            );
            (Some((x, residual)), item)
        }
        Err(e) => (
            None,
            Item::new(
                id,
                Verdict::Fails { margin: None },
                Evidence::LyapunovSingular(e.to_string()),
            ),
        ),
    }
}

/// The certificate `values` hold when every one is positive; unknown when one is not a number
/// (a missing Lipschitz constant).
fn certificate(id: CheckId, symbol: &'static str, values: &[f64]) -> Item {
    let margin = values.iter().copied().fold(f64::INFINITY, f64::min);
    let evidence = Evidence::Certificate {
        symbol,
        values: values.to_vec(),
    };
    if margin.is_nan() {
        let mut item = Item::new(id, Verdict::Fails { margin: None }, evidence);
        item.verdict = Verdict::unknown(item.reason());
        item
    } else {
        Item::new(id, Verdict::positive(margin), evidence)
    }
}
