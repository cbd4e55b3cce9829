//! Restarted GMRES (Saad & Schultz 1986) with right preconditioning, matrix-free: the
//! operator is any closure v ↦ A·v (here the exact Jacobian-vector product of the closed
//! loop), so no matrix is ever formed.
//!
//! Solves A·x = b for x starting from x = 0, with A·M⁻¹ u = b, x = M⁻¹ u, M⁻¹ applied in
//! place by `precondition`. The Arnoldi basis is orthogonalised by modified Gram–Schmidt and
//! the least-squares problem is kept triangular by Givens rotations, so the residual norm is
//! known at every iteration without forming x. Storage: `restart + 1` basis vectors plus one
//! work vector, allocated once in [`Gmres::new`] and reused by every solve.
//!
//! Written by hand: the Rust Krylov crates either form sparse matrices or tie to one linear
//! algebra type; this loop is forty lines over plain slices.

/// Reusable GMRES workspace.
pub struct Gmres {
    restart: usize,
    basis: Vec<Vec<f64>>,
    work: Vec<f64>,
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
            work: vec![0.0; n],
            hess: vec![0.0; (restart + 1) * restart],
            cs: vec![0.0; restart],
            sn: vec![0.0; restart],
            g: vec![0.0; restart + 1],
        }
    }

    /// Solves A·x = b to ‖b − A·x‖₂ ≤ tol with at most `max_iterations` operator
    /// applications; `apply(v, out)` writes A·v, `precondition(v)` replaces v by M⁻¹·v.
    pub fn solve(
        &mut self,
        mut apply: impl FnMut(&[f64], &mut [f64]),
        mut precondition: impl FnMut(&mut [f64]),
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
    ) -> GmresOutcome {
        let m = self.restart;
        x.fill(0.0);
        let mut iterations = 0;
        // r0 = b − A·x with x = 0
        self.basis[0].copy_from_slice(b);
        let mut beta = dot(b, b).sqrt();
        loop {
            if beta <= tol || iterations >= max_iterations {
                return GmresOutcome {
                    iterations,
                    residual: beta,
                    converged: beta <= tol,
                };
            }
            self.basis[0].iter_mut().for_each(|v| *v /= beta);
            self.g.fill(0.0);
            self.g[0] = beta;
            let mut k = 0;
            let mut residual = beta;
            while k < m && iterations < max_iterations {
                // w = A M⁻¹ v_k
                self.work.copy_from_slice(&self.basis[k]);
                precondition(&mut self.work);
                let (head, tail) = self.basis.split_at_mut(k + 1);
                apply(&self.work, &mut tail[0]);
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
            // y = H⁻¹ g (upper triangular k × k), u = Σ y_j v_j, x += M⁻¹ u
            let y = &mut self.g[..k];
            for i in (0..k).rev() {
                let mut s = y[i];
                for (j, yj) in y.iter().enumerate().skip(i + 1) {
                    s -= self.hess[j * (m + 1) + i] * yj;
                }
                y[i] = s / self.hess[i * (m + 1) + i];
            }
            self.work.fill(0.0);
            for (j, yj) in y.iter().enumerate() {
                self.work
                    .iter_mut()
                    .zip(&self.basis[j])
                    .for_each(|(a, v)| *a += yj * v);
            }
            precondition(&mut self.work);
            x.iter_mut().zip(&self.work).for_each(|(a, b)| *a += b);
            if residual <= tol || iterations >= max_iterations {
                return GmresOutcome {
                    iterations,
                    residual,
                    converged: residual <= tol,
                };
            }
            // restart: r = b − A·x
            apply(x, &mut self.work);
            for ((r, bi), ax) in self.basis[0].iter_mut().zip(b).zip(&self.work) {
                *r = bi - ax;
            }
            beta = dot(&self.basis[0], &self.basis[0]).sqrt();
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
            let out = g.solve(
                apply,
                |v| {
                    if jacobi {
                        v.iter_mut().enumerate().for_each(|(i, x)| *x /= a(i, i));
                    }
                },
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
