//! Continuous Lyapunov equations Aᵀ X + X A = C for real A and symmetric C.
//!
//! Used for P (PA + AᵀP = −I, Lemma `lem.cp`), Q (Q H + Hᵀ Q = I with H = L ⊗ I_N + M, Lemma
//! `lem.M`) and R (RB + BᵀR = −I). No maintained Rust crate solves these, so they are written
//! here, twice, and tested against each other:
//! - [`solve_kronecker`]: the vectorised form (I ⊗ Aᵀ + Aᵀ ⊗ I) vec X = vec C, dense LU;
//!   O(n⁶), for n up to a few tens;
//! - [`solve_bartels_stewart`]: Bartels–Stewart on the complex Schur form A = U T Uᴴ:
//!   Tᴴ Y + Y T = Uᴴ C U is solved entry by entry (T upper triangular), X = U Y Uᴴ; O(n³).
//!
//! Both need λ_i(A) + λ_j(A) ≠ 0 for all i, j (true when A is Hurwitz or anti-Hurwitz).

use nalgebra::{Complex, DMatrix};

/// Why a Lyapunov equation could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the Lyapunov equation is singular: A has eigenvalues λ_i, λ_j with λ_i + λ_j ≈ 0")]
pub struct Singular;

/// Solves Aᵀ X + X A = C by the Kronecker (vectorised) form.
pub fn solve_kronecker(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<DMatrix<f64>, Singular> {
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    // column-major vec: vec(Aᵀ X) = (I ⊗ Aᵀ) vec X, vec(X A) = (Aᵀ ⊗ I) vec X
    let big = eye.kronecker(&a.transpose()) + a.transpose().kronecker(&eye);
    let rhs = nalgebra::DVector::from_column_slice(c.as_slice());
    let x = big.lu().solve(&rhs).ok_or(Singular)?;
    let x = DMatrix::from_column_slice(n, n, x.as_slice());
    Ok((&x + x.transpose()) * 0.5)
}

/// Solves Aᵀ X + X A = C by Bartels–Stewart on the complex Schur form.
pub fn solve_bartels_stewart(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<DMatrix<f64>, Singular> {
    let n = a.nrows();
    let ac: DMatrix<Complex<f64>> = a.map(|v| Complex::new(v, 0.0));
    let (u, t) = nalgebra::linalg::Schur::new(ac).unpack();
    let cc: DMatrix<Complex<f64>> = c.map(|v| Complex::new(v, 0.0));
    let ct = u.adjoint() * cc * &u;
    let mut y = DMatrix::<Complex<f64>>::zeros(n, n);
    let scale = a.amax().max(1.0);
    for j in 0..n {
        for i in 0..n {
            let mut s = ct[(i, j)];
            for k in 0..i {
                s -= t[(k, i)].conj() * y[(k, j)];
            }
            for k in 0..j {
                s -= y[(i, k)] * t[(k, j)];
            }
            let d = t[(i, i)].conj() + t[(j, j)];
            if d.norm() <= 1e-14 * scale {
                return Err(Singular);
            }
            y[(i, j)] = s / d;
        }
    }
    let x = &u * y * u.adjoint();
    let x = x.map(|v| v.re);
    Ok((&x + x.transpose()) * 0.5)
}

/// Solves Aᵀ X + X A = C, choosing the method by size (Kronecker up to n = 12).
pub fn solve(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<DMatrix<f64>, Singular> {
    if a.nrows() <= 12 {
        solve_kronecker(a, c)
    } else {
        solve_bartels_stewart(a, c)
    }
}

/// max |Aᵀ X + X A − C|, the residual of a solution.
pub fn residual(a: &DMatrix<f64>, x: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
    (a.transpose() * x + x * a - c).amax()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_methods_agree_and_solve_the_equation() {
        for n in [1usize, 2, 3, 5, 9, 14] {
            // a Hurwitz, non-normal matrix: −(n+1) I + a strictly upper part + a small lower part
            let a = DMatrix::from_fn(n, n, |i, j| {
                if i == j {
                    -(n as f64) - 1.0 + 0.1 * i as f64
                } else if j > i {
                    ((i * 7 + j * 3) % 5) as f64 - 2.0
                } else {
                    0.3 * (((i + 2 * j) % 3) as f64 - 1.0)
                }
            });
            let c = -DMatrix::<f64>::identity(n, n);
            let xk = solve_kronecker(&a, &c).unwrap();
            let xb = solve_bartels_stewart(&a, &c).unwrap();
            assert!(residual(&a, &xk, &c) < 1e-11, "n = {n}: Kronecker residual");
            assert!(
                residual(&a, &xb, &c) < 1e-11,
                "n = {n}: Bartels–Stewart residual"
            );
            assert!(
                (&xk - &xb).amax() < 1e-11 * xk.amax().max(1.0),
                "n = {n}: methods differ"
            );
            // A Hurwitz and C = −I: X must be positive definite
            assert!(xk.symmetric_eigenvalues().min() > 0.0);
        }
    }

    #[test]
    fn scalar_closed_form() {
        // 2 a x = c
        let x = solve(
            &DMatrix::from_element(1, 1, -2.0),
            &DMatrix::from_element(1, 1, -1.0),
        )
        .unwrap();
        assert!((x[(0, 0)] - 0.25).abs() < 1e-15);
        assert!(solve_kronecker(&DMatrix::zeros(1, 1), &DMatrix::identity(1, 1)).is_err());
    }
}
