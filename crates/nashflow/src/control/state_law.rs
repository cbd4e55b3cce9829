//! The state-based law (s.al), eqs. (s.alga)–(s.algb), for player i of order n:
//!
//! u_i = −Σ_{l=1}^{n−1} ε^{n−l} k_l x_i^(l) − α1 ∇_{x_i}J_i(x_i, x̂_{−i}) − α2 y_i,
//! dy_i/dt = Σ_{l=1}^{n−1} ε^{1−l} k_l x_i^(l) + (α1/ε^{n−1}) ∇_{x_i}J_i(x_i, x̂_{−i}).
//!
//! With n = 1 there are no derivative terms: u = −α1 g − α2 y, ẏ = α1 g (the degenerate law;
//! the paper's proofs need n ≥ 2). The output-based law (o.al) is the same map fed with observer
//! states z_i^(l) instead of x_i^(l). The law is linear in (x^(l), y, ∇J), so the same code gives
//! its Jacobian-vector product.

use super::hurwitz::HurwitzPolynomial;

/// The scalar gains of (s.al).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// α1: weight of the gradient.
    pub alpha1: f64,
    /// α2: weight of the integral state y.
    pub alpha2: f64,
    /// α3: estimator gain in (s.algc).
    pub alpha3: f64,
    /// ε: time-scale of the derivative feedback.
    pub eps: f64,
}

impl Gains {
    /// The gains α1, α2, α3 and ε of (s.al) (checked by [`StateLaw::new`]).
    pub fn new(alpha1: f64, alpha2: f64, alpha3: f64, eps: f64) -> Self {
        Gains {
            alpha1,
            alpha2,
            alpha3,
            eps,
        }
    }
}

/// A gain that is not a finite positive number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("gain `{name}` = {}: {why}", shown(*.value))]
pub struct GainsError {
    /// The gain's name (`alpha1`, …).
    pub name: &'static str,
    /// Its value.
    pub value: f64,
    /// What is wrong with it.
    pub why: String,
}

/// `v` as written in a scenario: plain, or in exponent form far from 1.
fn shown(v: f64) -> String {
    match v.abs() {
        a if a == 0.0 || (1e-4..1e15).contains(&a) || !a.is_finite() => v.to_string(),
        _ => format!("{v:e}"),
    }
}

impl Gains {
    /// Checks every gain is finite and positive.
    pub fn validate(&self) -> Result<(), GainsError> {
        for (name, value) in [
            ("alpha1", self.alpha1),
            ("alpha2", self.alpha2),
            ("alpha3", self.alpha3),
            ("eps", self.eps),
        ] {
            if !(value.is_finite() && value > 0.0) {
                let why = "must be finite and > 0".into();
                return Err(GainsError { name, value, why });
            }
        }
        Ok(())
    }
}

/// The law (s.alga)–(s.algb) with its coefficients precomputed.
#[derive(Clone, Debug, PartialEq)]
pub struct StateLaw {
    gains: Gains,
    k: HurwitzPolynomial,
    /// ε^{n−l} k_l for l = 1..n−1 (index l−1).
    u_coeff: Vec<f64>,
    /// ε^{1−l} k_l for l = 1..n−1.
    y_coeff: Vec<f64>,
    /// α1/ε^{n−1}.
    y_grad: f64,
}

impl StateLaw {
    /// The law for order n = `k.degree() + 1`.
    /// # Errors
    /// [`GainsError`] naming a gain that is not finite and positive, or an ε whose powers
    /// in the derived gains ε^{n−l} k_l, ε^{1−l} k_l and α1/ε^{n−1} overflow or vanish.
    ///
    /// # Examples
    ///
    /// ```
    /// use nashflow::control::{Gains, HurwitzPolynomial, StateLaw};
    ///
    /// let k = HurwitzPolynomial::binomial(3, 1.0); // n = 4
    /// let law = StateLaw::new(Gains::new(500.0, 400.0, 400.0, 20.0), k.clone())?;
    /// assert_eq!(law.order(), 4);
    /// let bad = StateLaw::new(Gains::new(500.0, -1.0, 400.0, 20.0), k).unwrap_err();
    /// assert_eq!(bad.name, "alpha2");
    /// # Ok::<(), nashflow::control::GainsError>(())
    /// ```
    pub fn new(gains: Gains, k: HurwitzPolynomial) -> Result<Self, GainsError> {
        gains.validate()?;
        let n = k.degree() + 1;
        let eps = gains.eps;
        let u_coeff = (1..n)
            .map(|l| eps.powi((n - l) as i32) * k.coefficients()[l - 1])
            .collect();
        let y_coeff = (1..n)
            .map(|l| eps.powi(1 - l as i32) * k.coefficients()[l - 1])
            .collect();
        let law = StateLaw {
            gains,
            y_grad: gains.alpha1 / eps.powi(n as i32 - 1),
            k,
            u_coeff,
            y_coeff,
        };
        let derived = law.u_coeff.iter().chain(&law.y_coeff).chain([&law.y_grad]);
        if derived.into_iter().any(|c| !c.is_finite() || *c == 0.0) {
            return Err(GainsError {
                name: "eps",
                value: eps,
                why: format!(
                    "at order {n} its powers in the derived gains (ε^(n−l)·k_l, ε^(1−l)·k_l, \
                     alpha1/ε^(n−1)) overflow or vanish in floating point"
                ),
            });
        }
        Ok(law)
    }

    /// The gains.
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// The polynomial p(s) of eq. (cp).
    pub fn polynomial(&self) -> &HurwitzPolynomial {
        &self.k
    }

    /// The order n.
    pub fn order(&self) -> usize {
        self.k.degree() + 1
    }

    /// dy_i/dt of (s.algb) alone into `ydot`, from ∇_{x_i}J_i in `grad` and `derivative` as
    /// in [`StateLaw::apply`]: what a sampled controller integrates between its samples,
    /// where u_i is held.
    #[inline]
    pub fn integral_rate(
        &self,
        derivative: impl Fn(usize, usize) -> f64,
        grad: &[f64],
        ydot: &mut [f64],
    ) {
        for (c, (g, out)) in grad.iter().zip(ydot.iter_mut()).enumerate() {
            let mut rate = self.y_grad * *g;
            for (l, cy) in self.y_coeff.iter().enumerate() {
                rate += cy * derivative(l + 1, c);
            }
            *out = rate;
        }
    }

    /// Applies the law for one player with decisions in R^m.
    ///
    /// - `derivative(l, c)`: component c of x_i^(l) (state law) or of the observer's z_i^(l)
    ///   (output law), l = 1..n−1;
    /// - `y`: y_i (m values);
    /// - `grad`: ∇_{x_i}J_i on the player's view (m values);
    /// - `ydot`: dy_i/dt is written into it (m values);
    /// - `accel`: u_i is *added* to it (it typically holds the drift f_i already).
    #[inline]
    pub fn apply(
        &self,
        derivative: impl Fn(usize, usize) -> f64,
        y: &[f64],
        grad: &[f64],
        ydot_out: &mut [f64],
        accel: &mut [f64],
    ) {
        let Gains { alpha1, alpha2, .. } = self.gains;
        for c in 0..y.len() {
            let g = grad[c];
            let mut u = -alpha1 * g - alpha2 * y[c];
            let mut ydot = self.y_grad * g;
            for (l, (cu, cy)) in self.u_coeff.iter().zip(&self.y_coeff).enumerate() {
                let d = derivative(l + 1, c);
                u -= cu * d;
                ydot += cy * d;
            }
            accel[c] += u;
            ydot_out[c] = ydot;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn law_matches_the_printed_formula() {
        // n = 3, eps = 2: u = -(4 k1 x1 + 2 k2 x2) - a1 g - a2 y ; ydot = k1 x1 + k2 x2 / 2 + a1 g / 4
        let gains = Gains {
            alpha1: 3.0,
            alpha2: 5.0,
            alpha3: 1.0,
            eps: 2.0,
        };
        let k = HurwitzPolynomial::new(vec![2.0, 3.0]).unwrap();
        let law = StateLaw::new(gains, k).unwrap();
        let (x1, x2, y, g) = (0.7, -1.1, 0.3, 2.5);
        let mut gy = [0.0];
        let mut acc = [10.0];
        let d = [x1, x2];
        law.apply(|l, _| d[l - 1], &[y], &[g], &mut gy, &mut acc);
        let u = -(4.0 * 2.0 * x1 + 2.0 * 3.0 * x2) - 3.0 * g - 5.0 * y;
        let ydot = 2.0 * x1 + 3.0 * x2 / 2.0 + 3.0 * g / 4.0;
        assert!((acc[0] - 10.0 - u).abs() < 1e-14);
        assert!((gy[0] - ydot).abs() < 1e-14);
    }

    #[test]
    fn non_positive_gain_is_rejected() {
        let gains = Gains {
            alpha1: 3.0,
            alpha2: -1.0,
            alpha3: 1.0,
            eps: 2.0,
        };
        let err = StateLaw::new(gains, HurwitzPolynomial::binomial(1, 1.0)).unwrap_err();
        assert_eq!(err.name, "alpha2");
    }
}
