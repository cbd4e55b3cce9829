//! Monic Hurwitz polynomials: p(s) of eq. (cp), s^{n−1} + k_{n−1} s^{n−2} + … + k_2 s + k_1,
//! whose companion matrix A (eq. (eqA)) is then Hurwitz.
//!
//! Coefficients are stored in the paper's order for p: `coefficients()[l−1]` = k_l is the
//! coefficient of s^{l−1}. The default is (s+1)^d, i.e. k_l = C(d, l−1).
//! Hurwitz-ness is checked on the roots (eigenvalues of the companion matrix): every root must
//! have a negative real part; the error lists the offending roots.

use nalgebra::{Complex, DMatrix};

/// A monic polynomial s^d + c_{d−1} s^{d−1} + … + c_0 with all roots in the open left half-plane.
#[derive(Clone, Debug, PartialEq)]
pub struct HurwitzPolynomial {
    /// c_0..c_{d−1} (constant term first): for p(s) of eq. (cp), c_{l−1} = k_l.
    coefficients: Vec<f64>,
}

/// A polynomial that is not Hurwitz.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum HurwitzError {
    /// A root with non-negative real part.
    #[error(
        "polynomial {polynomial} is not Hurwitz: roots {roots} are not in the open left half-plane"
    )]
    NotHurwitz {
        /// The polynomial, printed.
        polynomial: String,
        /// The offending roots, printed.
        roots: String,
    },
    /// A coefficient that is not finite.
    #[error("coefficient {index} is not finite ({value})")]
    NonFinite {
        /// 1-based index.
        index: usize,
        /// The value.
        value: f64,
    },
}

impl HurwitzPolynomial {
    /// The polynomial with coefficients c_0..c_{d−1} (constant term first), checked.
    /// # Errors
    /// [`HurwitzError`] for a coefficient that is not finite or a root with Re ≥ 0.
    ///
    /// # Examples
    ///
    /// ```
    /// use nashflow::control::HurwitzPolynomial;
    ///
    /// // s² + 3s + 2 = (s + 1)(s + 2), constant term first
    /// let p = HurwitzPolynomial::new(vec![2.0, 3.0])?;
    /// assert_eq!(p.degree(), 2);
    /// assert!(HurwitzPolynomial::new(vec![-1.0, 0.0]).is_err()); // s² − 1 has the root 1
    /// # Ok::<(), nashflow::control::HurwitzError>(())
    /// ```
    pub fn new(coefficients: Vec<f64>) -> Result<Self, HurwitzError> {
        for (i, &c) in coefficients.iter().enumerate() {
            if !c.is_finite() {
                return Err(HurwitzError::NonFinite {
                    index: i + 1,
                    value: c,
                });
            }
        }
        let p = HurwitzPolynomial { coefficients };
        let bad: Vec<Complex<f64>> = p.roots().into_iter().filter(|r| r.re >= 0.0).collect();
        if !bad.is_empty() {
            return Err(HurwitzError::NotHurwitz {
                polynomial: p.to_string(),
                roots: bad
                    .iter()
                    .map(|r| format!("{:.6}{:+.6}i", r.re, r.im))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        Ok(p)
    }

    /// (s + a)^degree, a > 0: coefficients C(d, j)·a^{d−j}.
    /// # Examples
    ///
    /// ```
    /// use nashflow::control::HurwitzPolynomial;
    ///
    /// // (s + 1)³ = s³ + 3s² + 3s + 1
    /// assert_eq!(HurwitzPolynomial::binomial(3, 1.0).coefficients(), [1.0, 3.0, 3.0]);
    /// ```
    pub fn binomial(degree: usize, a: f64) -> Self {
        let mut c = vec![0.0; degree];
        let mut binom = 1.0; // C(d, j)
        for (j, cj) in c.iter_mut().enumerate() {
            *cj = binom * a.powi((degree - j) as i32);
            binom = binom * (degree - j) as f64 / (j + 1) as f64;
        }
        HurwitzPolynomial { coefficients: c }
    }

    /// The degree d.
    pub fn degree(&self) -> usize {
        self.coefficients.len()
    }

    /// c_0..c_{d−1}, constant term first.
    pub fn coefficients(&self) -> &[f64] {
        &self.coefficients
    }

    /// The companion matrix of eq. (eqA): ones on the super-diagonal, last row −c_0..−c_{d−1}.
    pub fn companion(&self) -> DMatrix<f64> {
        let d = self.degree();
        let mut a = DMatrix::zeros(d, d);
        for r in 0..d.saturating_sub(1) {
            a[(r, r + 1)] = 1.0;
        }
        for (j, &c) in self.coefficients.iter().enumerate() {
            a[(d - 1, j)] = -c;
        }
        a
    }

    /// The roots (eigenvalues of the companion matrix).
    pub fn roots(&self) -> Vec<Complex<f64>> {
        if self.degree() == 0 {
            return Vec::new();
        }
        self.companion()
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect()
    }
}

impl std::fmt::Display for HurwitzPolynomial {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let d = self.degree();
        write!(f, "s^{d}")?;
        for j in (0..d).rev() {
            let c = self.coefficients[j];
            match j {
                0 => write!(f, " {} {}", if c < 0.0 { '-' } else { '+' }, c.abs())?,
                1 => write!(f, " {} {}·s", if c < 0.0 { '-' } else { '+' }, c.abs())?,
                _ => write!(f, " {} {}·s^{j}", if c < 0.0 { '-' } else { '+' }, c.abs())?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binomial_matches_pascal_and_is_hurwitz() {
        let p = HurwitzPolynomial::binomial(3, 1.0);
        assert_eq!(p.coefficients(), &[1.0, 3.0, 3.0]);
        HurwitzPolynomial::new(p.coefficients().to_vec()).unwrap();
        let p = HurwitzPolynomial::binomial(4, 2.0);
        assert_eq!(p.coefficients(), &[16.0, 32.0, 24.0, 8.0]);
        for r in p.roots() {
            assert!((r.re + 2.0).abs() < 1e-2 && r.im.abs() < 1e-2, "{r}");
        }
    }

    #[test]
    fn non_hurwitz_is_rejected_with_its_roots() {
        // s^2 - s + 1: roots 0.5 ± 0.866i
        let err = HurwitzPolynomial::new(vec![1.0, -1.0]).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("0.500000+0.866025i") || msg.contains("0.500000-0.866025i"),
            "{msg}"
        );
        // s^2 + 1: marginal, rejected
        assert!(HurwitzPolynomial::new(vec![1.0, 0.0]).is_err());
        // degree 0 (n = 1: no k) is trivially fine
        HurwitzPolynomial::new(vec![]).unwrap();
    }
}
