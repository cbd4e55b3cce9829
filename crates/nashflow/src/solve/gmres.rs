//! Restarted GMRES (Saad & Schultz 1986) with right preconditioning, matrix-free: the
//! operator is any closure z ↦ A·z (here the exact Jacobian-vector product of the closed
//! loop), so no matrix is ever formed.
//!
//! Solves A·x = b from x = 0 by solving (A·M⁻¹)·u = b, x = M⁻¹·u. Each iteration applies
//! M⁻¹ to the newest Arnoldi vector v_k (z_k = M⁻¹·v_k) and then A to z_k. The first
//! [`KEPT`] of the z_k are kept, as flexible GMRES (Saad 1993) keeps all of them, so the part
//! of x along them is Σ y_k·z_k and needs no further M⁻¹; M⁻¹ is applied once more at the
//! end only to the rest of u, when a solve took more than [`KEPT`] iterations (with the
//! closed loop's block preconditioner most take one or two). M⁻¹ must be linear and fixed
//! during a solve. The Arnoldi basis is orthogonalised by modified Gram–Schmidt and the
//! least-squares problem is kept triangular by Givens rotations, so the residual norm is known
//! at every iteration without forming x. Storage: `restart + 1` basis vectors and
//! [`KEPT`] + 1 preconditioned ones, allocated once in [`Gmres::new`] and reused by every
//! solve.
//!
//! Written by hand: the Rust Krylov crates either form sparse matrices or tie to one linear
//! algebra type; this loop is forty lines over plain slices.

/// Preconditioned vectors kept from the first cycle of a solve.
pub const KEPT: usize = 2;

/// Reusable GMRES workspace.
pub struct Gmres {
    restart: usize,
    basis: Vec<Vec<f64>>,
    /// z_k = M⁻¹·v_k for k < [`KEPT`] of the first cycle, then a scratch z.
    kept: Vec<Vec<f64>>,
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
            kept: (0..=KEPT).map(|_| vec![0.0; n]).collect(),
            hess: vec![0.0; (restart + 1) * restart],
            cs: vec![0.0; restart],
            sn: vec![0.0; restart],
            g: vec![0.0; restart + 1],
        }
    }

    /// Solves A·x = b to ‖b − A·x‖₂ ≤ tol with at most `max_iterations` operator
    /// applications; `precondition(v, z)` writes z = M⁻¹·v, `operator(z, out)` writes A·z.
    pub fn solve(
        &mut self,
        mut precondition: impl FnMut(&[f64], &mut [f64]),
        mut operator: impl FnMut(&[f64], &mut [f64]),
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iterations: usize,
    ) -> GmresOutcome {
        let m = self.restart;
        x.fill(0.0);
        let mut iterations = 0;
        self.basis[0].copy_from_slice(b);
        let mut beta = dot(b, b).sqrt();
        let mut first_cycle = true;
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
                // w = A·z_k, z_k = M⁻¹·v_k
                let z = &mut self.kept[if first_cycle { k.min(KEPT) } else { KEPT }];
                let (head, tail) = self.basis.split_at_mut(k + 1);
                precondition(&head[k], z);
                operator(z, &mut tail[0]);
                iterations += 1;
                let col = &mut self.hess[k * (m + 1)..(k + 1) * (m + 1)];
                let norm = orthogonalise(&mut tail[0], head, col);
                residual = self.rotate(k);
                k += 1;
                if residual <= tol || norm == 0.0 {
                    break;
                }
            }
            self.update(k, first_cycle, &mut precondition, x);
            first_cycle = false;
            beta = residual;
            if residual <= tol || iterations >= max_iterations {
                break;
            }
            // restart: r = b − A·x
            operator(x, &mut self.basis[1]);
            let (r, ax) = self.basis.split_at_mut(1);
            for ((r, bi), ax) in r[0].iter_mut().zip(b).zip(&ax[0]) {
                *r = bi - ax;
            }
            beta = dot(&self.basis[0], &self.basis[0]).sqrt();
        }
        GmresOutcome {
            iterations,
            residual: beta,
            converged: beta <= tol,
        }
    }
    /// Applies the earlier Givens rotations to column k of the Hessenberg matrix, then the
    /// one that zeroes its subdiagonal entry, and carries it into g; returns |g_{k+1}|, the
    /// residual after k + 1 iterations.
    fn rotate(&mut self, k: usize) -> f64 {
        let m = self.restart;
        let col = &mut self.hess[k * (m + 1)..(k + 1) * (m + 1)];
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
        self.g[k + 1].abs()
    }

    /// The end of a cycle of k iterations: y = H⁻¹ g (upper triangular k × k); x += Σ y_j z_j
    /// over the kept z_j and M⁻¹·Σ y_j v_j over the rest.
    fn update(
        &mut self,
        k: usize,
        first_cycle: bool,
        precondition: &mut impl FnMut(&[f64], &mut [f64]),
        x: &mut [f64],
    ) {
        let m = self.restart;
        let y = &mut self.g[..k];
        for i in (0..k).rev() {
            let mut s = y[i];
            for (j, yj) in y.iter().enumerate().skip(i + 1) {
                s -= self.hess[j * (m + 1) + i] * yj;
            }
            y[i] = s / self.hess[i * (m + 1) + i];
        }
        let kept = if first_cycle { k.min(KEPT) } else { 0 };
        for (yj, z) in y.iter().zip(&self.kept).take(kept) {
            x.iter_mut().zip(z).for_each(|(a, z)| *a += yj * z);
        }
        if k > kept {
            // u = Σ_{j ≥ kept} y_j v_j into v_k (free: y has k entries), x += M⁻¹·u
            let (v, rest) = self.basis.split_at_mut(k);
            let u = &mut rest[0];
            u.fill(0.0);
            for (yj, v) in y.iter().zip(v.iter()).skip(kept) {
                u.iter_mut().zip(v).for_each(|(a, v)| *a += yj * v);
            }
            let z = &mut self.kept[KEPT];
            precondition(u, z);
            x.iter_mut().zip(z.iter()).for_each(|(a, z)| *a += z);
        }
    }
}

/// Modified Gram–Schmidt: w made orthogonal to the basis `head` and normalised, the
/// coefficients and ‖w‖ written into the Hessenberg column `col`; returns ‖w‖ (0 at a
/// breakdown, when w is left unnormalised).
fn orthogonalise(w: &mut [f64], head: &[Vec<f64>], col: &mut [f64]) -> f64 {
    for (j, v) in head.iter().enumerate() {
        let hij = dot(w, v);
        col[j] = hij;
        w.iter_mut().zip(v).for_each(|(a, b)| *a -= hij * b);
    }
    let norm = dot(w, w).sqrt();
    col[head.len()] = norm;
    if norm > 0.0 {
        w.iter_mut().for_each(|a| *a /= norm);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A matrix with two distinct eigenvalues is solved in two iterations, from the kept
    /// preconditioned vectors alone: M⁻¹ is applied once per iteration and not again.
    #[test]
    fn two_iterations_need_no_final_preconditioning() {
        let n = 12;
        let diag = |i: usize| if i.is_multiple_of(3) { 2.0 } else { 5.0 };
        let b: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let mut g = Gmres::new(n, 10);
        let mut x = vec![0.0; n];
        let mut calls = 0;
        let out = g.solve(
            |v, z| {
                calls += 1;
                z.iter_mut().zip(v).for_each(|(z, v)| *z = 0.5 * v);
            },
            |z, out| {
                for i in 0..n {
                    out[i] = diag(i) * z[i];
                }
            },
            &b,
            &mut x,
            1e-12,
            50,
        );
        assert!(out.converged && out.iterations == 2, "{out:?}");
        assert_eq!(calls, 2, "M⁻¹ applied {calls} times in two iterations");
        for i in 0..n {
            let want = b[i] / diag(i);
            assert!(
                (x[i] - want).abs() < 1e-12 * want,
                "{i}: {} against {want}",
                x[i]
            );
        }
    }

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
                |v, z| {
                    for i in 0..n {
                        z[i] = if jacobi { v[i] / a(i, i) } else { v[i] };
                    }
                },
                apply,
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
