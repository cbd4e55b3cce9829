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
use faer::Par;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd;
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

/// The closed loop's equilibrium for the Nash equilibrium `x_star`: for the paper's laws,
/// exactly the state of Theorem `tm.equ1` ([`ClosedLoop::equilibrium_state`]); for any other
/// law, which may come to rest elsewhere (a first-order law applied to players with a drift),
/// Newton's method on the right-hand side with its dense Jacobian, from that state.
///
/// # Errors
/// Why no equilibrium was found near it: a singular Jacobian, or no convergence.
pub fn rest_point<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    x_star: &[f64],
) -> Result<Vec<f64>, String> {
    let mut z = cl.equilibrium_state(x_star);
    if cl.law().paper().is_some() {
        return Ok(z);
    }
    let mut f = vec![0.0; z.len()];
    let scale = |z: &[f64]| 1.0 + z.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for _ in 0..REST_NEWTON_STEPS {
        cl.rhs_into(0.0, &z, &mut f);
        let residual = f.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if !residual.is_finite() {
            return Err("the right-hand side is not finite on the way to it".into());
        }
        if residual <= REST_TOLERANCE * scale(&z) {
            return Ok(z);
        }
        let step = jacobian(cl, &z)
            .lu()
            .solve(&DMatrix::from_column_slice(f.len(), 1, &f))
            .ok_or("the Jacobian is singular: the equilibrium is not isolated")?;
        for (v, d) in z.iter_mut().zip(step.iter()) {
            *v -= d;
        }
    }
    cl.rhs_into(0.0, &z, &mut f);
    let residual = f.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    Err(format!(
        "Newton's method did not converge in {REST_NEWTON_STEPS} steps (residual {residual:.3e})"
    ))
}

/// Newton steps [`rest_point`] takes at most.
const REST_NEWTON_STEPS: usize = 50;
/// Its residual test, relative to 1 + the largest state entry.
const REST_TOLERANCE: f64 = 1e-12;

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
///
/// On one thread ([`Par::Seq`]), not faer's global default of every core: at the sizes the
/// checks reach (up to a few thousand) the threads' hand-offs cost more than they share,
/// and the callers (the limit scans, the tests) already keep the cores busy.
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let mut b = a.clone();
    balance(&mut b);
    eigenvalues_of_balanced(&b)
}

/// The eigenvalues of `b`, balanced by [`balance`] already (as [`eigenvalues`], which
/// balances a copy first).
pub fn eigenvalues_of_balanced(b: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let n = b.nrows();
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| b[(i, j)]);
    let (mut re, mut im) = (
        faer::diag::Diag::<f64>::zeros(n),
        faer::diag::Diag::<f64>::zeros(n),
    );
    let no = evd::ComputeEigenvectors::No;
    let scratch = evd::evd_scratch::<f64>(n, no, no, Par::Seq, Default::default());
    let mut buffer = MemBuffer::new(scratch);
    let stack = MemStack::new(&mut buffer);
    evd::evd_real(
        m.as_ref(),
        re.as_mut(),
        im.as_mut(),
        None,
        None,
        Par::Seq,
        stack,
        Default::default(),
    )
    .ok()?;
    let (re, im) = (re.column_vector(), im.column_vector());
    Some((0..n).map(|k| Complex::new(re[k], im[k])).collect())
}

/// The inverse of the square `a` by LU with partial pivoting (faer's, on one thread as
/// [`eigenvalues`]); `None` when a pivot is zero (`a` singular).
pub fn inverse(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    use faer::linalg::lu::partial_pivoting::{factor, inverse};
    let n = a.nrows();
    let mut lu = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    let (mut forward, mut backward) = (vec![0usize; n], vec![0usize; n]);
    let scratch = factor::lu_in_place_scratch::<usize, f64>(n, n, Par::Seq, Default::default())
        .or(inverse::inverse_scratch::<usize, f64>(n, Par::Seq));
    let mut buffer = MemBuffer::new(scratch);
    let (_, perm) = factor::lu_in_place(
        lu.as_mut(),
        &mut forward,
        &mut backward,
        Par::Seq,
        MemStack::new(&mut buffer),
        Default::default(),
    );
    if (0..n).any(|k| lu[(k, k)] == 0.0) {
        return None;
    }
    let mut out = faer::Mat::<f64>::zeros(n, n);
    // L and U share the factored matrix: each inversion reads only its own triangle
    inverse::inverse(
        out.as_mut(),
        lu.as_ref(),
        lu.as_ref(),
        perm,
        Par::Seq,
        MemStack::new(&mut buffer),
    );
    Some(DMatrix::from_fn(n, n, |i, j| out[(i, j)]))
}

/// max Re λ(J); `None` if the eigenvalue iteration does not converge.
pub fn spectral_abscissa(jac: &DMatrix<f64>) -> Option<f64> {
    eigenvalues(jac).map(|ev| ev.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max))
}
