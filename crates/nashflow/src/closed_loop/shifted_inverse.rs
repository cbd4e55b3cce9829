//! (I − c·J)⁻¹ of the preconditioner's small dense blocks (a player's (n+1)·m states, an
//! observer's n), formed again when the solver's c has moved by more than [`REUSE_WITHIN`].
//!
//! Gauss–Jordan elimination with partial pivoting on the augmented rows [I − c·J | I], in
//! buffers the caller keeps. Written by hand because the blocks are a few entries wide and
//! are inverted hundreds of times a run: nalgebra's and faer's inverses allocate their result
//! and pivots on every call and are tuned for large matrices; this loop allocates nothing.

/// Pivots below this fraction of the matrix's largest entry count as zero (singular).
const SINGULAR: f64 = 1e-14;

/// An inverse formed for c₀ is kept while c stays within this factor of c₀.
pub(super) const REUSE_WITHIN: f64 = 1.5;

/// Whether (I − c₀·J)⁻¹, formed for c₀ = `formed_for`, still serves as the preconditioner's
/// block for `c`: for c within [`REUSE_WITHIN`] of c₀. It is then no longer exact, but on the
/// stiff modes (c·|λ| ≫ 1) the preconditioned operator (I − c·J)·(I − c₀·J)⁻¹ ≈ c/c₀ stays
/// within [1/1.5, 1.5], which GMRES resolves in an iteration or two. As CVODE keeps its
/// preconditioner until γ has changed by 30 %, this avoids forming the inverses again at
/// every order or step change (the measurement behind it: `bench/README.md`).
pub(super) fn serves(formed_for: f64, c: f64) -> bool {
    c <= formed_for * REUSE_WITHIN && formed_for <= c * REUSE_WITHIN
}

/// Writes (I − c·J)⁻¹ into `out` (row-major, n×n) for the column-major n×n `jacobian`,
/// using `work` (2·n² values) as scratch; where I − c·J is singular to working precision,
/// writes the identity and returns false.
pub(super) fn shifted_inverse_into(
    jacobian: &[f64],
    c: f64,
    work: &mut [f64],
    out: &mut [f64],
) -> bool {
    let n = (jacobian.len() as f64).sqrt() as usize;
    debug_assert_eq!(n * n, jacobian.len());
    let w = 2 * n;
    // the augmented rows [I − c·J | I]
    let rows = &mut work[..n * w];
    for (r, row) in rows.chunks_exact_mut(w).enumerate() {
        for (q, a) in row[..n].iter_mut().enumerate() {
            *a = if r == q { 1.0 } else { 0.0 } - c * jacobian[q * n + r];
        }
        row[n..].fill(0.0);
        row[n + r] = 1.0;
    }
    let scale = rows.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
    for col in 0..n {
        let (mut pivot, mut best) = (col, 0.0);
        for r in col..n {
            let a = rows[r * w + col].abs();
            if a > best {
                (pivot, best) = (r, a);
            }
        }
        if best <= SINGULAR * scale {
            out[..n * n].fill(0.0);
            (0..n).for_each(|d| out[d * n + d] = 1.0);
            return false;
        }
        if pivot != col {
            let (lo, hi) = rows.split_at_mut(pivot * w);
            lo[col * w..(col + 1) * w].swap_with_slice(&mut hi[..w]);
        }
        // columns left of `col` are already unit vectors: the pivot row is 0 there
        let (before, rest) = rows.split_at_mut(col * w);
        let (pivot_row, after) = rest.split_at_mut(w);
        let d = 1.0 / pivot_row[col];
        pivot_row[col..].iter_mut().for_each(|a| *a *= d);
        for row in before.chunks_exact_mut(w).chain(after.chunks_exact_mut(w)) {
            let f = row[col];
            if f != 0.0 {
                for (a, p) in row[col..].iter_mut().zip(&pivot_row[col..]) {
                    *a -= f * p;
                }
            }
        }
    }
    for (o, row) in out.chunks_exact_mut(n).zip(rows.chunks_exact(w)) {
        o.copy_from_slice(&row[n..]);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against faer's LU on random blocks (sizes 1–7, some needing row swaps), and the
    /// singular case.
    #[test]
    fn matches_a_dense_lu_and_reports_singular_blocks() {
        let mut seed = 7_u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for n in 1..=7 {
            for c in [0.0, 1e-3, 0.7, 40.0] {
                let jacobian: Vec<f64> = (0..n * n).map(|_| 10.0 * next()).collect();
                let (mut work, mut out) = (vec![0.0; 2 * n * n], vec![0.0; n * n]);
                assert!(shifted_inverse_into(&jacobian, c, &mut work, &mut out));
                let a = faer::Mat::<f64>::from_fn(n, n, |r, q| {
                    (if r == q { 1.0 } else { 0.0 }) - c * jacobian[q * n + r]
                });
                let identity = faer::Mat::<f64>::identity(n, n);
                let want = faer::linalg::solvers::Solve::solve(&a.partial_piv_lu(), &identity);
                for r in 0..n {
                    for q in 0..n {
                        let (got, want) = (out[r * n + q], want[(r, q)]);
                        assert!(
                            (got - want).abs() <= 1e-10 * (1.0 + want.abs()),
                            "n = {n}, c = {c}, ({r}, {q}): {got} against {want}"
                        );
                    }
                }
            }
        }
        // J = I/c makes I − c·J zero: the identity comes back, flagged
        let jacobian = [2.0, 0.0, 0.0, 2.0];
        let (mut work, mut out) = ([0.0; 8], [9.0; 4]);
        assert!(!shifted_inverse_into(&jacobian, 0.5, &mut work, &mut out));
        assert_eq!(out, [1.0, 0.0, 0.0, 1.0]);
    }
}
