//! The local picture: the Jacobian of the closed loop at a state, assembled densely from the
//! exact Jacobian-vector products, and its spectral abscissa max Re λ. At the closed loop's
//! equilibrium, −(spectral abscissa) is the local exponential rate of convergence.
//!
//! Eigenvalues come from faer's eigenvalue solver (Hessenberg reduction and multishift QR,
//! as LAPACK) after Parlett–Reinsch balancing (a diagonal similarity by powers of two, as
//! LAPACK's gebal): the output-law Jacobian mixes entries of order ε/μ with entries of order
//! (μ/ε)^{n−1}. (nalgebra's Schur iteration stalls on such matrices.) A failure is reported,
//! never waited out.

use crate::closed_loop::ClosedLoop;
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use nalgebra::{Complex, DMatrix};

/// The dense Jacobian of the closed loop at `state` (one JVP per column).
pub fn jacobian<G: Game, D: PlayerDynamics>(cl: &ClosedLoop<G, D>, state: &[f64]) -> DMatrix<f64> {
    let n = state.len();
    let mut jac = DMatrix::zeros(n, n);
    let mut e = vec![0.0; n];
    let mut col = vec![0.0; n];
    for c in 0..n {
        e[c] = 1.0;
        cl.jvp_into(0.0, state, &e, &mut col);
        e[c] = 0.0;
        jac.column_mut(c).copy_from_slice(&col);
    }
    jac
}

/// Balances `a` in place by a diagonal similarity D⁻¹ A D with power-of-two entries, so that
/// each row and its column have comparable norms (eigenvalues unchanged, exactly).
pub fn balance(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    let radix = 2.0f64;
    let mut converged = false;
    let mut sweeps = 0;
    while !converged && sweeps < 100 {
        converged = true;
        sweeps += 1;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += a[(j, i)].abs();
                    r += a[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / radix {
                cc *= radix;
                rr /= radix;
                f *= radix;
            }
            while cc >= rr * radix {
                cc /= radix;
                rr *= radix;
                f /= radix;
            }
            if (cc + rr) < 0.95 * s {
                converged = false;
                for j in 0..n {
                    a[(i, j)] /= f;
                    a[(j, i)] *= f;
                }
            }
        }
    }
}

/// The eigenvalues of `a` (balanced first); `None` if the QR iteration does not converge.
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let mut b = a.clone();
    balance(&mut b);
    let m = faer::Mat::<f64>::from_fn(b.nrows(), b.ncols(), |i, j| b[(i, j)]);
    m.eigenvalues()
        .ok()
        .map(|ev| ev.iter().map(|z| Complex::new(z.re, z.im)).collect())
}

/// max Re λ(J); `None` if the eigenvalue iteration does not converge.
pub fn spectral_abscissa(jac: &DMatrix<f64>) -> Option<f64> {
    eigenvalues(jac).map(|ev| ev.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max))
}
