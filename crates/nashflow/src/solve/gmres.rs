//! Restarted GMRES (Saad & Schultz 1986) with right preconditioning, matrix-free: the
//! operator is any closure v ↦ A·v (here the exact Jacobian-vector product of the closed
//! loop), so no matrix is ever formed.
//!
//! Solves A·x = b for x starting from x = 0 by solving (A·M⁻¹)·u = b and setting x = M⁻¹·u.
//! The caller supplies the right-preconditioned operator v ↦ A·M⁻¹·v as one closure (so it
//! can fuse the two, e.g. skip a scaling that one applies and the other undoes) and M⁻¹ for
//! the final x; u accumulates across restarts, so M⁻¹ is applied once per solve. The Arnoldi
//! basis is orthogonalised by modified Gram–Schmidt and the least-squares problem is kept
//! triangular by Givens rotations, so the residual norm is known at every iteration without
//! forming x. Storage: `restart + 1` basis vectors, allocated once in [`Gmres::new`] and
//! reused by every solve.
//!
//! Written by hand: the Rust Krylov crates either form sparse matrices or tie to one linear
//! algebra type; this loop is forty lines over plain slices.

/// Reusable GMRES workspace.
pub struct Gmres {
    restart: usize,
    basis: Vec<Vec<f64>>,
    /// Hessenberg matrix, column-major, (restart + 1) × restart.
    hess: Vec<f64>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
}

/// The outcome of one solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmresOutcome {
    /// Operator applications.
    pub iterations: usize,
    /// Final residual norm ‖b − A·x‖ (as tracked by the rotations).
    pub residual: f64,
    /// Whether `residual ≤ tol` was reached.
    pub converged: bool,
}

/// a·b with four partial sums over exact chunks (vectorises; no bounds checks).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

impl Gmres {
    /// A workspace for vectors of length `n` and Krylov subspaces of dimension `restart`.
    pub fn new(n: usize, restart: usize) -> Self {
        let restart = restart.max(1);
        Gmres {
            restart,
            basis: (0..=restart).map(|_| vec![0.0; n]).collect(),
            hess: vec![0.0; (restart + 1) * restart],
            cs: vec![0.0; restart],
            sn: vec![0.0; restart],
            g: vec![0.0; restart + 1],
        }
    }

    /// Solves A·x = b to ‖b − A·x‖₂ ≤ tol with at most `max_iterations` operator
    /// applications; `operator(v, out)` writes A·M⁻¹·v, `precondition(v)` replaces v by M⁻¹·v.
    pub fn solve(
        &mut self,
        mut operator: impl FnMut(&[f64], &mut [f64]),
        mut precondition: impl FnMut(&mut [f64]),
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
    ) -> GmresOutcome {
        let m = self.restart;
        // x holds u (x = M⁻¹·u at the end); r0 = b − A·M⁻¹·u with u = 0
        x.fill(0.0);
        let mut iterations = 0;
        self.basis[0].copy_from_slice(b);
        let mut beta = dot(b, b).sqrt();
        loop {
            if beta <= tol || iterations >= max_iterations {
                break;
            }
            self.basis[0].iter_mut().for_each(|v| *v /= beta);
            self.g.fill(0.0);
            self.g[0] = beta;
            let mut k = 0;
            let mut residual = beta;
            while k < m && iterations < max_iterations {
                // w = A M⁻¹ v_k
                let (head, tail) = self.basis.split_at_mut(k + 1);
                operator(&head[k], &mut tail[0]);
                iterations += 1;
                let w = &mut tail[0];
                let col = &mut self.hess[k * (m + 1)..(k + 1) * (m + 1)];
                for (j, v) in head.iter().enumerate() {
                    let hij = dot(w, v);
                    col[j] = hij;
                    w.iter_mut().zip(v).for_each(|(a, b)| *a -= hij * b);
                }
                let norm = dot(w, w).sqrt();
                col[k + 1] = norm;
                if norm > 0.0 {
                    w.iter_mut().for_each(|a| *a /= norm);
                }
                for j in 0..k {
                    let (c, s) = (self.cs[j], self.sn[j]);
                    let (a, b) = (col[j], col[j + 1]);
                    col[j] = c * a + s * b;
                    col[j + 1] = -s * a + c * b;
                }
                let (a, b) = (col[k], col[k + 1]);
                let r = a.hypot(b);
                let (c, s) = if r == 0.0 { (1.0, 0.0) } else { (a / r, b / r) };
                self.cs[k] = c;
                self.sn[k] = s;
                col[k] = r;
                col[k + 1] = 0.0;
                self.g[k + 1] = -s * self.g[k];
                self.g[k] *= c;
                residual = self.g[k + 1].abs();
                k += 1;
                if residual <= tol || norm == 0.0 {
                    break;
                }
            }
            // y = H⁻¹ g (upper triangular k × k), u += Σ y_j v_j
            let y = &mut self.g[..k];
            for i in (0..k).rev() {
                let mut s = y[i];
                for (j, yj) in y.iter().enumerate().skip(i + 1) {
                    s -= self.hess[j * (m + 1) + i] * yj;
                }
                y[i] = s / self.hess[i * (m + 1) + i];
            }
            for (j, yj) in y.iter().enumerate() {
                x.iter_mut()
                    .zip(&self.basis[j])
                    .for_each(|(a, v)| *a += yj * v);
            }
            beta = residual;
            if residual <= tol || iterations >= max_iterations {
                break;
            }
            // restart: r = b − A·M⁻¹·u
            operator(x, &mut self.basis[1]);
            let (r, ax) = self.basis.split_at_mut(1);
            for ((r, bi), ax) in r[0].iter_mut().zip(b).zip(&ax[0]) {
                *r = bi - ax;
            }
            beta = dot(&self.basis[0], &self.basis[0]).sqrt();
        }
        if iterations > 0 {
            precondition(x);
        }
        GmresOutcome {
            iterations,
            residual: beta,
            converged: beta <= tol,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A non-symmetric, diagonally dominated tridiagonal system against a dense LU (faer).
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn matches_a_direct_solve_with_restarts_and_preconditioning() {
        let n = 60;
        let a = |i: usize, j: usize| -> f64 {
            if i == j {
                3.0 + i as f64 * 0.1
            } else if j == i + 1 {
                -1.3
            } else if j + 1 == i {
                0.4
            } else if j == (i * 7) % n {
                0.2
            } else {
                0.0
            }
        };
        let apply = |v: &[f64], out: &mut [f64]| {
            for i in 0..n {
                out[i] = (0..n).map(|j| a(i, j) * v[j]).sum();
            }
        };
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin() + 1.0).collect();
        let dense = faer::Mat::<f64>::from_fn(n, n, a);
        let rhs = faer::Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
        let want = faer::linalg::solvers::Solve::solve(&dense.partial_piv_lu(), &rhs);
        for (restart, jacobi) in [(5, false), (5, true), (80, false)] {
            let mut g = Gmres::new(n, restart);
            let mut x = vec![0.0; n];
            let precondition = |v: &mut [f64]| {
                if jacobi {
                    v.iter_mut().enumerate().for_each(|(i, x)| *x /= a(i, i));
                }
            };
            let mut scratch = vec![0.0; n];
            let out = g.solve(
                |v, out| {
                    scratch.copy_from_slice(v);
                    precondition(&mut scratch);
                    apply(&scratch, out);
                },
                precondition,
                &b,
                &mut x,
                1e-11,
                500,
            );
            assert!(out.converged, "{restart} {jacobi}: {out:?}");
            let err = (0..n)
                .map(|i| (x[i] - want[(i, 0)]).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-9, "{restart} {jacobi}: {err}");
            let mut ax = vec![0.0; n];
            apply(&x, &mut ax);
            let res = ax
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(res < 1e-10, "true residual {res}");
        }
    }
}
