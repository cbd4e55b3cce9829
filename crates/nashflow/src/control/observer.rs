//! The high-gain observer of the output-based law (o.al), for one player of order n:
//!
//! dz^(l−1)/dt = z^(l) + (ε^l β_l / μ^l)(x − z),  l = 1..n−1,
//! dz^(n−1)/dt = (ε^n β_n / μ^n)(x − z),
//!
//! with β_1..β_n the coefficients of s^n + β_1 s^{n−1} + … + β_n (Hurwitz). The observer reads
//! only the measured x; it gets neither u nor f (as written in the paper).
//!
//! **Integrated in scaled error coordinates.** With r = ε/μ the raw gains grow like r^n (about
//! 10¹³ for Example 2), which ruins adaptive error control. We integrate instead
//! ẽ^(l) = (z^(l) − x^(l)) / r^l, l = 0..n−1 (the proof's z̃ up to constant factors), whose
//! dynamics are uniformly scaled:
//!
//! dẽ^(l−1)/dt = r (ẽ^(l) − β_l ẽ^(0)),  dẽ^(n−1)/dt = −r β_n ẽ^(0) − x^(n)/r^{n−1}.
//!
//! This is an exact change of variables of the closed loop (it uses the plant's x^(l) and
//! x^(n) = f + u, which the simulator has); the controller still only uses
//! z^(l) = x^(l) + r^l ẽ^(l), which is what the printed observer would hold.

use super::hurwitz::HurwitzPolynomial;

/// The observer's constants; see the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct Observer {
    /// r = ε/μ.
    ratio: f64,
    /// β_1..β_n.
    beta: Vec<f64>,
    /// r^l for l = 0..n−1.
    powers: Vec<f64>,
    /// μ.
    mu: f64,
    polynomial: HurwitzPolynomial,
}

impl Observer {
    /// The observer for order n = `beta.degree()` with gains ε and μ (> 0, finite), none
    /// when they are not, or the powers (ε/μ)^l of its scaled coordinates overflow or vanish.
    /// # Examples
    ///
    /// ```
    /// use nashflow::control::{HurwitzPolynomial, Observer};
    ///
    /// let obs = Observer::new(20.0, 0.01, HurwitzPolynomial::binomial(4, 1.0)).unwrap();
    /// assert_eq!((obs.order(), obs.mu()), (4, 0.01));
    /// assert!(Observer::new(20.0, 0.0, HurwitzPolynomial::binomial(4, 1.0)).is_none());
    /// ```
    pub fn new(eps: f64, mu: f64, beta: HurwitzPolynomial) -> Option<Self> {
        if !(mu.is_finite() && mu > 0.0 && eps.is_finite() && eps > 0.0) {
            return None;
        }
        let n = beta.degree();
        let ratio = eps / mu;
        // the scaled coordinates' powers (ε/μ)^l, l < n, must be finite and nonzero
        let powers_fit = (0..n).all(|l| {
            let p = ratio.powi(l as i32);
            p.is_finite() && p > 0.0
        });
        if !powers_fit {
            return None;
        }
        Some(Observer {
            ratio,
            beta: (1..=n).map(|l| beta.coefficients()[n - l]).collect(),
            powers: (0..n).map(|l| ratio.powi(l as i32)).collect(),
            mu,
            polynomial: beta,
        })
    }

    /// The order n.
    pub fn order(&self) -> usize {
        self.beta.len()
    }

    /// μ.
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// The observer polynomial s^n + β_1 s^{n−1} + … + β_n.
    pub fn polynomial(&self) -> &HurwitzPolynomial {
        &self.polynomial
    }

    /// z^(l) from the plant's x^(l) and the scaled error ẽ^(l).
    #[inline]
    pub fn estimate(&self, l: usize, x_l: f64, e_l: f64) -> f64 {
        x_l + self.powers[l] * e_l
    }

    /// r = ε/μ, the observer's rate scale.
    pub fn ratio(&self) -> f64 {
        self.ratio
    }

    /// r^l, the scale of level l: z^(l) = r^l ζ^(l) in scaled observer coordinates.
    pub fn scale(&self, l: usize) -> f64 {
        self.powers[l]
    }

    /// dζ/dt of the observer in scaled coordinates ζ^(l) = z^(l)/r^l, reading the measured
    /// decision `x` (m values) as a sampled controller holds it:
    /// dζ^(l−1)/dt = r (ζ^(l) + β_l (x − ζ^(0))), dζ^(n−1)/dt = r β_n (x − ζ^(0)).
    /// Affine in (ζ, x): with `x` zero it is the JVP in ζ.
    pub fn scaled_rhs_into(&self, zeta: &[f64], x: &[f64], out: &mut [f64]) {
        let n = self.order();
        let m = x.len();
        let r = self.ratio;
        for c in 0..m {
            let gap = x[c] - zeta[c];
            for l in 1..n {
                out[(l - 1) * m + c] = r * (zeta[l * m + c] + self.beta[l - 1] * gap);
            }
            out[(n - 1) * m + c] = r * self.beta[n - 1] * gap;
        }
    }

    /// The scaled error ẽ^(l) of an observer value z^(l) given the plant's x^(l).
    pub fn scaled_error(&self, l: usize, z_l: f64, x_l: f64) -> f64 {
        (z_l - x_l) / self.powers[l]
    }

    /// dẽ/dt for one player: `e` holds ẽ^(0..n−1) (n·m values), `accel` the plant's x^(n)
    /// (m values). Linear in (ẽ, x^(n)), so applied to directions it is the JVP.
    pub fn rhs_into(&self, e: &[f64], accel: &[f64], out: &mut [f64]) {
        let n = self.order();
        let m = accel.len();
        let r = self.ratio;
        for c in 0..m {
            let e0 = e[c];
            for l in 1..n {
                out[(l - 1) * m + c] = r * (e[l * m + c] - self.beta[l - 1] * e0);
            }
            out[(n - 1) * m + c] = -r * self.beta[n - 1] * e0 - accel[c] / self.powers[n - 1];
        }
    }
}
