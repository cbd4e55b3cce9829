//! Fused stage arithmetic and error norms shared by our own integrators.
//!
//! A Runge–Kutta stage input y + h·Σ_j a_j k_j is formed in one pass over memory (every
//! operand read once, the result written once) instead of one axpy per term: at scale the
//! closed loop is memory-bound, and the stage arithmetic moves more bytes than the right-hand
//! side. Above [`PARALLEL_LEN`] entries the pass is split across rayon's threads.

use rayon::prelude::*;

/// Vectors at least this long are combined in parallel (below it, thread hand-off costs more
/// than it saves).
pub const PARALLEL_LEN: usize = 1 << 15;

/// Chunk length of the parallel passes.
const CHUNK: usize = 1 << 13;

/// out = y + Σ_j c_j·k_j, in one pass.
pub fn combine<const K: usize>(out: &mut [f64], y: &[f64], c: [f64; K], k: [&[f64]; K]) {
    let body = |(offset, out): (usize, &mut [f64])| {
        let n = out.len();
        let y = &y[offset..offset + n];
        let k: [&[f64]; K] = std::array::from_fn(|j| &k[j][offset..offset + n]);
        // four entries at a time through fixed-size arrays: no bounds check per entry, so the
        // sums vectorise
        let mut quads = out.chunks_exact_mut(4);
        for (q, o) in (&mut quads).enumerate() {
            let r = 4 * q..4 * q + 4;
            let mut s: [f64; 4] = y[r.clone()].try_into().expect("four entries");
            for j in 0..K {
                let kj: &[f64; 4] = k[j][r.clone()].try_into().expect("four entries");
                for l in 0..4 {
                    s[l] += c[j] * kj[l];
                }
            }
            o.copy_from_slice(&s);
        }
        for (i, o) in (n / 4 * 4..n).zip(quads.into_remainder()) {
            let mut s = y[i];
            for j in 0..K {
                s += c[j] * k[j][i];
            }
            *o = s;
        }
    };
    if out.len() >= PARALLEL_LEN {
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(n, chunk)| body((n * CHUNK, chunk)));
    } else {
        body((0, out));
    }
}

/// Weighted RMS norm of Σ_j c_j·k_j with weights 1/(atol_i + rtol·max(|a_i|, |b_i|)), in one
/// pass (the error estimate of an embedded pair; `a`, `b` the states at both ends of the step).
pub fn error_norm<const K: usize>(
    c: [f64; K],
    k: [&[f64]; K],
    a: &[f64],
    b: &[f64],
    rtol: f64,
    atol: &[f64],
) -> f64 {
    let n = a.len();
    let body = |range: std::ops::Range<usize>| -> f64 {
        let k: [&[f64]; K] = std::array::from_fn(|j| &k[j][range.clone()]);
        let (a, b) = (&a[range.clone()], &b[range.clone()]);
        match atol {
            [one] => weighted_squares(c, k, a, b, rtol, |_| [*one; 4], |_| *one),
            _ => {
                let atol = &atol[range];
                weighted_squares(
                    c,
                    k,
                    a,
                    b,
                    rtol,
                    |q| atol[4 * q..4 * q + 4].try_into().expect("four entries"),
                    |i| atol[i],
                )
            }
        }
    };
    let sum: f64 = if n >= PARALLEL_LEN {
        (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| body(c * CHUNK..((c + 1) * CHUNK).min(n)))
            .sum()
    } else {
        body(0..n)
    };
    (sum / n.max(1) as f64).sqrt()
}

/// Σ_i (Σ_j c_j·k_j[i] / (atol_i + rtol·max(|a_i|, |b_i|)))², four entries at a time (the
/// division and the sums then vectorise: a scalar division per entry costs more than the
/// memory traffic); `atol4(q)` gives atol for entries 4q..4q+4, `atol1(i)` for entry i.
#[inline(always)]
fn weighted_squares<const K: usize>(
    c: [f64; K],
    k: [&[f64]; K],
    a: &[f64],
    b: &[f64],
    rtol: f64,
    atol4: impl Fn(usize) -> [f64; 4],
    atol1: impl Fn(usize) -> f64,
) -> f64 {
    let n = a.len();
    let mut acc = [0.0; 4];
    for q in 0..n / 4 {
        let r = 4 * q..4 * q + 4;
        let (a4, b4): (&[f64; 4], &[f64; 4]) = (
            a[r.clone()].try_into().expect("four entries"),
            b[r.clone()].try_into().expect("four entries"),
        );
        let mut e = [0.0; 4];
        for j in 0..K {
            let kj: &[f64; 4] = k[j][r.clone()].try_into().expect("four entries");
            for l in 0..4 {
                e[l] += c[j] * kj[l];
            }
        }
        let tol = atol4(q);
        for l in 0..4 {
            let x = e[l] / (tol[l] + rtol * a4[l].abs().max(b4[l].abs()));
            acc[l] += x * x;
        }
    }
    let tail: f64 = (n / 4 * 4..n)
        .map(|i| {
            let e: f64 = (0..K).map(|j| c[j] * k[j][i]).sum();
            let x = e / (atol1(i) + rtol * a[i].abs().max(b[i].abs()));
            x * x
        })
        .sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Weighted RMS norm of `v` with weights 1/(atol_i + rtol·|y_i|).
pub fn wrms(v: &[f64], y: &[f64], rtol: f64, atol: &[f64]) -> f64 {
    error_norm([1.0], [v], y, y, rtol, atol)
}

/// atol for entry i: one value for all, or one per entry.
#[inline]
pub fn atol_at(atol: &[f64], i: usize) -> f64 {
    if atol.len() == 1 { atol[0] } else { atol[i] }
}

/// Cubic Hermite interpolation on [t0, t1] from the states and derivatives at both ends, into
/// `out` (third-order accurate; the recorder's dense output).
#[allow(clippy::too_many_arguments)]
pub fn hermite_into(
    t0: f64,
    t1: f64,
    y0: &[f64],
    f0: &[f64],
    y1: &[f64],
    f1: &[f64],
    t: f64,
    out: &mut [f64],
) {
    let h = t1 - t0;
    let s = (t - t0) / h;
    let h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s);
    let h10 = s * (1.0 - s) * (1.0 - s);
    let h01 = s * s * (3.0 - 2.0 * s);
    let h11 = s * s * (s - 1.0);
    for i in 0..out.len() {
        out[i] = h00 * y0[i] + h * h10 * f0[i] + h01 * y1[i] + h * h11 * f1[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn combine_matches_the_plain_sum_serial_and_parallel() {
        for n in [7, PARALLEL_LEN + 123] {
            let y: Vec<f64> = (0..n).map(|i| i as f64).collect();
            let a: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
            let b: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
            let mut out = vec![0.0; n];
            combine(&mut out, &y, [0.5, -2.0], [&a, &b]);
            for i in 0..n {
                assert_eq!(out[i], y[i] + 0.5 * a[i] + -2.0 * b[i]);
            }
            let e = error_norm([1.0, 1.0], [&a, &b], &y, &y, 0.0, &[2.0]);
            let want = (a
                .iter()
                .zip(&b)
                .map(|(p, q)| ((p + q) / 2.0).powi(2))
                .sum::<f64>()
                / n as f64)
                .sqrt();
            assert!((e - want).abs() < 1e-12 * want);
        }
    }

    #[test]
    fn hermite_is_exact_on_cubics() {
        let p = |t: f64| 1.0 - 2.0 * t + 0.5 * t * t + 0.25 * t * t * t;
        let dp = |t: f64| -2.0 + t + 0.75 * t * t;
        let mut out = [0.0];
        hermite_into(
            1.0,
            3.0,
            &[p(1.0)],
            &[dp(1.0)],
            &[p(3.0)],
            &[dp(3.0)],
            2.3,
            &mut out,
        );
        assert!((out[0] - p(2.3)).abs() < 1e-13);
    }
}
