//! The sufficient gain conditions of Theorems `lem.con1` (ρ1..ρ4, state law) and `Th.con2`
//! (ρ̂1..ρ̂5, output law), exactly as printed. With S = Σ_{l=1}^{n−1} l_{x^(l)} ε^{2l+1−n}:
//!
//! ρ1 = (k1ωα1 − k1²α2 − l_x(2k1+n) − k1 S) / (2ε^{n−1})
//! ρ2 = (2εⁿ − 2Nε^{n−1} − l_x^max ε^{n−1}(n+k1) − p̄(l_x + S + θα1 + nα2)) / (2ε^{n−1})
//! ρ3 = (α2/n − l_x − S) / (2ε^{n−1})
//! ρ4 = α3 − ε² − θα1/(2ε^{n−1}) · (n − 1 + k1θ/ω)
//!
//! ρ̂1 = (k1ωα1 − 2k1²α2 − 2l_x(n+k1) − k1 S − n k1 μ̄ ε^{n−1}) / (2ε^{n−1})
//! ρ̂2 = (εⁿ − ε^{n−1}(p̄/16 + 2N + (k1+2n) l_x^max) − p̄(θα1 + 2nα2 + l_x + S)) / (2ε^{n−1})
//! ρ̂3 = ((n+1)/(2n)·α2 − l_x − S) / (2ε^{n−1})
//! ρ̂4 = α3 − ε² − θα1/(2ε^{n−1}) · (2n − 1 + k1θ/ω)
//! ρ̂5 = ε/μ − (ε²μ̄/2)(k1 + n r̄/ε + 8n(n−1)μ̄) − r̄/(2ε^{n−1}) · (θα1 + 2nα2 + Σ_l 2nεⁿk_l² + l_x + S)
//!
//! with p̄ = max{(2p_{1,n−1} + k_2)², …, (2p_{n−2,n−1} + k_{n−1})², (2p_{n−1,n−1} + 2)²} from P
//! (PA + AᵀP = −I), r̄ = max_i (4r_{in}² + 1) from R (RB + BᵀR = −I),
//! μ̄ = max{0, k_1μ^{n−2}, …, k_{n−2}μ, k_{n−1}} and l_x^max = max{l_x, l_{x^(l)}}.
//!
//! Readings where the print is loose: ρ4 and ρ̂4 continue on the line after "α3" (the line
//! break falls inside the expression); "Σ_{l=1}^{n−1} 2nεⁿk_l²" in ρ̂5 is a sum over l of
//! 2nεⁿk_l²; the proofs take m = 1 "without loss of generality", so the ρ's do not depend on m.
//! They need n ≥ 2 (k_1 exists).

use nalgebra::DMatrix;

/// The inputs of the certificates.
#[derive(Clone, Debug, PartialEq)]
pub struct CertificateInputs {
    /// n ≥ 2.
    pub order: usize,
    /// N.
    pub players: usize,
    /// k_1..k_{n−1}.
    pub k: Vec<f64>,
    /// α1, α2, α3, ε.
    pub alpha1: f64,
    /// α2.
    pub alpha2: f64,
    /// α3.
    pub alpha3: f64,
    /// ε.
    pub eps: f64,
    /// ω (Assumption 4).
    pub omega: f64,
    /// θ (Assumption 4).
    pub theta: f64,
    /// l_x (Assumption 2).
    pub l_x: f64,
    /// l_{x^(1)}..l_{x^(n−1)}.
    pub l_derivatives: Vec<f64>,
    /// P of Lemma `lem.cp`, (n−1)×(n−1).
    pub p: DMatrix<f64>,
}

impl CertificateInputs {
    /// p̄.
    pub fn p_bar(&self) -> f64 {
        let d = self.order - 1;
        let mut best: f64 = (2.0 * self.p[(d - 1, d - 1)] + 2.0).powi(2);
        for i in 0..d.saturating_sub(1) {
            best = best.max((2.0 * self.p[(i, d - 1)] + self.k[i + 1]).powi(2));
        }
        best
    }

    /// S = Σ_l l_{x^(l)} ε^{2l+1−n}.
    fn s(&self) -> f64 {
        let n = self.order as i32;
        self.l_derivatives
            .iter()
            .enumerate()
            .map(|(i, l)| l * self.eps.powi(2 * (i as i32 + 1) + 1 - n))
            .sum()
    }

    /// The quantities both theorems use, named as in the formulas.
    fn terms(&self) -> Terms {
        Terms {
            n: self.order as f64,
            nn: self.players as f64,
            a1: self.alpha1,
            a2: self.alpha2,
            a3: self.alpha3,
            e: self.eps,
            w: self.omega,
            th: self.theta,
            lx: self.l_x,
            k1: self.k[0],
            en1: self.eps.powi(self.order as i32 - 1),
            en: self.eps.powi(self.order as i32),
            s: self.s(),
            pb: self.p_bar(),
        }
    }

    fn l_max(&self) -> f64 {
        self.l_derivatives.iter().copied().fold(self.l_x, f64::max)
    }

    /// ρ1..ρ4 of Theorem `lem.con1`.
    pub fn rho(&self) -> [f64; 4] {
        let Terms {
            n,
            nn,
            a1,
            a2,
            a3,
            e,
            w,
            th,
            lx,
            k1,
            en1,
            en,
            s,
            pb,
        } = self.terms();
        [
            (k1 * w * a1 - k1 * k1 * a2 - lx * (2.0 * k1 + n) - k1 * s) / (2.0 * en1),
            (2.0 * en
                - 2.0 * nn * en1
                - self.l_max() * en1 * (n + k1)
                - pb * (lx + s + th * a1 + n * a2))
                / (2.0 * en1),
            (a2 / n - lx - s) / (2.0 * en1),
            a3 - e * e - th * a1 / (2.0 * en1) * (n - 1.0 + k1 * th / w),
        ]
    }

    /// μ̄ for observer gain μ.
    pub fn mu_bar(&self, mu: f64) -> f64 {
        let n = self.order;
        (1..n)
            .map(|l| self.k[l - 1] * mu.powi((n - 1 - l) as i32))
            .fold(0.0, f64::max)
    }

    /// ρ̂1..ρ̂5 of Theorem `Th.con2` for observer gain μ and R of the observer.
    pub fn rho_hat(&self, mu: f64, r: &DMatrix<f64>) -> [f64; 5] {
        let Terms {
            n,
            nn,
            a1,
            a2,
            a3,
            e,
            w,
            th,
            lx,
            k1,
            en1,
            en,
            s,
            pb,
        } = self.terms();
        let mb = self.mu_bar(mu);
        let last = r.ncols() - 1;
        let r_bar = (0..r.nrows())
            .map(|i| 4.0 * r[(i, last)].powi(2) + 1.0)
            .fold(0.0, f64::max);
        let sum_k2: f64 = self.k.iter().map(|k| 2.0 * n * en * k * k).sum();
        [
            (k1 * w * a1 - 2.0 * k1 * k1 * a2 - 2.0 * lx * (n + k1) - k1 * s - n * k1 * mb * en1)
                / (2.0 * en1),
            (en - en1 * (pb / 16.0 + 2.0 * nn + (k1 + 2.0 * n) * self.l_max())
                - pb * (th * a1 + 2.0 * n * a2 + lx + s))
                / (2.0 * en1),
            ((n + 1.0) / (2.0 * n) * a2 - lx - s) / (2.0 * en1),
            a3 - e * e - th * a1 / (2.0 * en1) * (2.0 * n - 1.0 + k1 * th / w),
            e / mu
                - e * e * mb / 2.0 * (k1 + n * r_bar / e + 8.0 * n * (n - 1.0) * mb)
                - r_bar / (2.0 * en1) * (th * a1 + 2.0 * n * a2 + sum_k2 + lx + s),
        ]
    }

    /// The guideline ε^{n−1} < α2 < α1 < εⁿ of the proof of Theorem `lem.con1`.
    pub fn guideline(&self) -> bool {
        let en1 = self.eps.powi(self.order as i32 - 1);
        let en = self.eps.powi(self.order as i32);
        en1 < self.alpha2 && self.alpha2 < self.alpha1 && self.alpha1 < en
    }
}

/// n, N, α1, α2, α3, ε, ω, θ, l_x, k_1, ε^{n−1}, εⁿ, S and p̄.
struct Terms {
    n: f64,
    nn: f64,
    a1: f64,
    a2: f64,
    a3: f64,
    e: f64,
    w: f64,
    th: f64,
    lx: f64,
    k1: f64,
    en1: f64,
    en: f64,
    s: f64,
    pb: f64,
}

/// B of the observer proof (ct.sys): first column −β_1..−β_n, I_{n−1} on the super-diagonal.
pub fn observer_matrix(beta: &[f64]) -> DMatrix<f64> {
    let n = beta.len();
    let mut b = DMatrix::zeros(n, n);
    for i in 0..n {
        b[(i, 0)] = -beta[i];
        if i + 1 < n {
            b[(i, i + 1)] = 1.0;
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n2_by_hand() {
        // n = 2: A = [−k1], P = 1/(2k1); p̄ = (2P + 2)²
        let k1 = 2.0;
        let c = CertificateInputs {
            order: 2,
            players: 3,
            k: vec![k1],
            alpha1: 3.0,
            alpha2: 2.0,
            alpha3: 20.0,
            eps: 4.0,
            omega: 0.5,
            theta: 1.5,
            l_x: 0.0,
            l_derivatives: vec![0.1],
            p: DMatrix::from_element(1, 1, 1.0 / (2.0 * k1)),
        };
        let pb = (2.0 * 0.25 + 2.0f64).powi(2);
        assert_eq!(c.p_bar(), pb);
        let s = 0.1 * 4.0f64.powi(1); // l·ε^{2+1−2}
        let rho = c.rho();
        assert!((rho[0] - (k1 * 0.5 * 3.0 - 4.0 * 2.0 - 2.0 * s) / 8.0).abs() < 1e-12);
        let r2 =
            (2.0 * 16.0 - 2.0 * 3.0 * 4.0 - 0.1 * 4.0 * 4.0 - pb * (s + 1.5 * 3.0 + 2.0 * 2.0))
                / 8.0;
        assert!((rho[1] - r2).abs() < 1e-12);
        assert!((rho[2] - (1.0 - s) / 8.0).abs() < 1e-12);
        assert!((rho[3] - (20.0 - 16.0 - 1.5 * 3.0 / 8.0 * (1.0 + 2.0 * 1.5 / 0.5))).abs() < 1e-12);
        assert!(c.guideline() == (4.0 < 2.0));
        assert_eq!(c.mu_bar(0.1), 2.0); // n = 2: μ̄ = max{0, k_1}
    }
}
