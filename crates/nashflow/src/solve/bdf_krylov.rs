//! `bdf_krylov`: variable-order (1–5) variable-step NDF/BDF in the quasi-constant-step
//! backward-difference form of Shampine & Reichelt (*The MATLAB ODE suite*, 1997; the form
//! MATLAB's ode15s and scipy's `BDF` use), with every implicit step solved matrix-free by
//! [`super::newton_krylov`] (Newton–GMRES on the exact Jacobian-vector product). For stiff
//! problems at scale: high order keeps the step count low on long horizons, and nothing of
//! size states² is ever formed.
//!
//! With D_j the j-th backward difference of the solution scaled to the current step h
//! (D₀ = yₙ), order k, γ_k = Σ_{j≤k} 1/j, α_k = (1 − κ_k)·γ_k (κ the NDF constants):
//! - predict y⁽⁰⁾ = Σ_{j=0}^{k} D_j and ψ = Σ_{j=1}^{k} γ_j D_j / α_k;
//! - solve z = y⁽⁰⁾ − ψ + (h/α_k)·f(tₙ + h, z); d = z − y⁽⁰⁾;
//! - error estimate (κ_k γ_k + 1/(k+1))·d in the weighted RMS norm;
//! - accept: D_{k+2} = d − D_{k+1}, D_{k+1} = d, D_j += D_{j+1} for j = k..0;
//! - after k + 1 steps of equal size, pick the order k − 1, k or k + 1 whose error estimate
//!   allows the largest step, and that step (at most ×10); a new step size rescales D
//!   (D ← (R·U)ᵀ D, R and U from the step ratio).
//!
//! Dense output is the backward-difference interpolant through the last k + 1 points.

use super::adaptive::{Adaptive, OneStep};
use super::newton_krylov::Work;
use super::stage::{atol_at, error_norm, wrms};
use super::{Method, OdeSystem, SolverConfig, SolverStats};

const MAX_ORDER: usize = 5;
/// The NDF constants κ_k (k = 0..5; κ_5 = 0 makes order 5 plain BDF).
const KAPPA: [f64; MAX_ORDER + 1] = [0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0];
/// Largest step growth at an order/step change.
const FAC_MAX: f64 = 10.0;

/// Entries per block of the fused passes over the differences (8 columns of them fit in L1).
const BLOCK: usize = 256;

/// 0..n in consecutive ranges of [`BLOCK`] entries.
fn blocks(n: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..n).step_by(BLOCK).map(move |s| s..(s + BLOCK).min(n))
}

/// γ_k = Σ_{j=1}^{k} 1/j.
fn gamma(k: usize) -> f64 {
    (1..=k).map(|j| 1.0 / j as f64).sum()
}

/// α_k = (1 − κ_k)·γ_k.
fn alpha(k: usize) -> f64 {
    (1.0 - KAPPA[k]) * gamma(k)
}

/// The error constant κ_k γ_k + 1/(k+1).
fn error_constant(k: usize) -> f64 {
    KAPPA[k] * gamma(k) + 1.0 / (k + 1) as f64
}

/// R(k, ρ): (k+1)×(k+1), R[i][j] = Π_{l=1}^{i} (l − 1 − ρ·j)/l, R[0][j] = 1 (row-major).
#[allow(clippy::needless_range_loop)] // indices are the formula's i and j
fn step_ratio_matrix(k: usize, rho: f64) -> [[f64; MAX_ORDER + 1]; MAX_ORDER + 1] {
    let mut r = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    for j in 0..=k {
        let mut p = 1.0;
        r[0][j] = 1.0;
        for i in 1..=k {
            p *= if j == 0 {
                0.0
            } else {
                (i as f64 - 1.0 - rho * j as f64) / i as f64
            };
            r[i][j] = p;
        }
    }
    r
}

/// The stepper of one `bdf_krylov` run (driven by [`Adaptive`]).
pub struct BdfKrylov<'s, S: OdeSystem + ?Sized> {
    system: &'s S,
    rtol: f64,
    atol: Vec<f64>,
    /// Backward differences D₀..D_{MAX_ORDER+2}, scaled to `h`.
    diffs: Vec<Vec<f64>>,
    order: usize,
    /// The step the differences are scaled to.
    h: f64,
    equal_steps: usize,
    predicted: Vec<f64>,
    psi: Vec<f64>,
    z: Vec<f64>,
    work: Work<S::Preconditioner>,
}

impl<'s, S: OdeSystem + ?Sized> BdfKrylov<'s, S> {
    /// The integrator from `y0` at t = 0, with first step `h0` (estimated if none).
    pub fn start(
        system: &'s S,
        y0: &[f64],
        config: &SolverConfig,
        h0: Option<f64>,
    ) -> Adaptive<Self> {
        let n = y0.len();
        let mut f0 = vec![0.0; n];
        system.rhs_into(0.0, y0, &mut f0);
        let d0 = wrms(y0, y0, config.rtol, &config.atol);
        let d1 = wrms(&f0, y0, config.rtol, &config.atol);
        let h0 = h0.unwrap_or(if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            (0.01 * d0 / d1).min(1.0)
        });
        let mut diffs = vec![vec![0.0; n]; MAX_ORDER + 3];
        diffs[0].copy_from_slice(y0);
        for (d, f) in diffs[1].iter_mut().zip(&f0) {
            *d = h0 * f;
        }
        let me = BdfKrylov {
            system,
            rtol: config.rtol,
            atol: config.atol.clone(),
            diffs,
            order: 1,
            h: h0,
            equal_steps: 0,
            predicted: vec![0.0; n],
            psi: vec![0.0; n],
            z: vec![0.0; n],
            work: Work::new(n, system.preconditioner()),
        };
        let stats = SolverStats {
            rhs_evaluations: 1,
            ..SolverStats::default()
        };
        Adaptive::new(me, h0, stats, config.max_steps)
    }

    /// Rescales D₀..D_k from step `self.h` to `h` (entry by entry: no temporary vectors).
    #[allow(clippy::needless_range_loop)] // indices are the matrix product's
    fn rescale(&mut self, h: f64) {
        let k = self.order;
        let r = step_ratio_matrix(k, h / self.h);
        let u = step_ratio_matrix(k, 1.0);
        let mut ru = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
        for i in 0..=k {
            for j in 0..=k {
                ru[i][j] = (0..=k).map(|l| r[i][l] * u[l][j]).sum();
            }
        }
        let mut old = [0.0; MAX_ORDER + 1];
        for e in 0..self.z.len() {
            for (j, o) in old.iter_mut().enumerate().take(k + 1) {
                *o = self.diffs[j][e];
            }
            for j in 0..=k {
                self.diffs[j][e] = (0..=k).map(|i| ru[i][j] * old[i]).sum();
            }
        }
        self.h = h;
        self.equal_steps = 0;
    }
}

impl<S: OdeSystem + ?Sized> OneStep for BdfKrylov<'_, S> {
    const METHOD: Method = Method::BdfKrylov;
    const FAC_MAX: f64 = FAC_MAX;

    fn order(&self) -> u32 {
        self.order as u32
    }

    fn attempt(&mut self, t: f64, h: f64, stats: &mut SolverStats) -> Option<f64> {
        if h != self.h {
            self.rescale(h);
        }
        let k = self.order;
        let (a, c) = (alpha(k), h / alpha(k));
        let g: [f64; MAX_ORDER + 1] = std::array::from_fn(|j| gamma(j) / a);
        // blocks of BLOCK entries, column by column (each column pass vectorises, the block
        // stays in L1 across the k + 1 columns)
        let diffs = &self.diffs[..=k];
        for r in blocks(self.z.len()) {
            let (pred, psi, z) = (
                &mut self.predicted[r.clone()],
                &mut self.psi[r.clone()],
                &mut self.z[r.clone()],
            );
            pred.copy_from_slice(&diffs[0][r.clone()]);
            psi.fill(0.0);
            for (d, gj) in diffs.iter().zip(&g).skip(1) {
                for ((p, q), dj) in pred.iter_mut().zip(psi.iter_mut()).zip(&d[r.clone()]) {
                    *p += dj;
                    *q += gj * dj;
                }
            }
            // z = ψ' + c·f(z) with ψ' = y⁽⁰⁾ − Σ γ_j D_j / α_k (γ_0 = 0)
            for ((q, p), zi) in psi.iter_mut().zip(pred.iter()).zip(z.iter_mut()) {
                *q = p - *q;
                *zi = *p;
            }
        }
        let sys = self.system;
        self.work
            .prepare(sys, t + h, &self.predicted, self.rtol, &self.atol, c);
        self.work
            .newton(sys, stats, t + h, &self.psi, &mut self.z)
            .ok()?;
        // the error of d = z − y⁽⁰⁾, without forming d (accept does, in its one pass)
        let e = error_constant(k);
        Some(error_norm(
            [e, -e],
            [&self.z, &self.predicted],
            &self.z,
            &self.z,
            self.rtol,
            &self.atol,
        ))
    }

    fn accept(&mut self, _t: f64, err: f64, _stats: &mut SolverStats) -> Option<f64> {
        let k = self.order;
        self.equal_steps += 1;
        let select = self.equal_steps > k;
        // one pass over blocks of BLOCK entries: d = z − y⁽⁰⁾, D_{k+2} = d − D_{k+1},
        // D_{k+1} = d, D_j += D_{j+1} for j = k..0; and, when the order is up for selection,
        // the norms of D_k and D_{k+2} at the new state
        let cols = &mut self.diffs[..];
        let (mut sum_k, mut sum_up) = (0.0, 0.0);
        for r in blocks(self.z.len()) {
            {
                let (lo, hi) = cols.split_at_mut(k + 2);
                let (next, top) = (&mut lo[k + 1][r.clone()], &mut hi[0][r.clone()]);
                for ((t, n), (z, p)) in top
                    .iter_mut()
                    .zip(next.iter_mut())
                    .zip(self.z[r.clone()].iter().zip(&self.predicted[r.clone()]))
                {
                    let d = z - p;
                    *t = d - *n;
                    *n = d;
                }
            }
            for j in (0..=k).rev() {
                let (lo, hi) = cols.split_at_mut(j + 1);
                for (a, b) in lo[j][r.clone()].iter_mut().zip(&hi[0][r.clone()]) {
                    *a += b;
                }
            }
            if select {
                for e in r {
                    let w = 1.0 / (atol_at(&self.atol, e) + self.rtol * cols[0][e].abs());
                    sum_k += (cols[k][e] * w).powi(2);
                    sum_up += (cols[k + 2][e] * w).powi(2);
                }
            }
        }
        if !select {
            return Some(1.0);
        }
        let len = self.z.len().max(1) as f64;
        // order selection: the order whose estimate allows the largest step
        let down = if k > 1 {
            error_constant(k - 1) * (sum_k / len).sqrt()
        } else {
            f64::INFINITY
        };
        let up = if k < MAX_ORDER {
            error_constant(k + 1) * (sum_up / len).sqrt()
        } else {
            f64::INFINITY
        };
        let factor = |e: f64, p: usize| {
            if e == 0.0 {
                FAC_MAX
            } else {
                e.powf(-1.0 / p as f64)
            }
        };
        let options = [
            (factor(down, k), k - 1),
            (factor(err, k + 1), k),
            (factor(up, k + 2), k + 1),
        ];
        let (best, order) = options
            .into_iter()
            .filter(|(_, o)| (1..=MAX_ORDER).contains(o))
            .fold((0.0, k), |b, o| if o.0 > b.0 { o } else { b });
        self.order = order;
        self.equal_steps = 0;
        Some((0.9 * best).clamp(0.2, FAC_MAX))
    }

    fn state(&self) -> &[f64] {
        &self.diffs[0]
    }

    fn restart(&mut self, t: f64, y: &[f64], h: f64, stats: &mut SolverStats) {
        // order 1 from (y, h·f(t, y)), as at the start
        self.diffs[0].copy_from_slice(y);
        let (head, tail) = self.diffs.split_at_mut(1);
        self.system.rhs_into(t, &head[0], &mut tail[0]);
        tail[0].iter_mut().for_each(|d| *d *= h);
        tail[1..].iter_mut().for_each(|d| d.fill(0.0));
        stats.rhs_evaluations += 1;
        self.order = 1;
        self.h = h;
        self.equal_steps = 0;
        self.work.invalidate();
    }

    fn interpolate_into(&self, _t0: f64, t1: f64, t: f64, out: &mut [f64]) {
        // y(t) = D₀ + Σ_{j=1}^{k} D_j Π_{i<j} (t − (t1 − i·h)) / ((i + 1)·h)
        let k = self.order;
        let mut weights = [0.0; MAX_ORDER + 1];
        let mut p = 1.0;
        for (j, w) in weights.iter_mut().enumerate().take(k + 1).skip(1) {
            let i = (j - 1) as f64;
            p *= (t - (t1 - i * self.h)) / ((i + 1.0) * self.h);
            *w = p;
        }
        for (e, o) in out.iter_mut().enumerate() {
            *o = self.diffs[0][e] + (1..=k).map(|j| weights[j] * self.diffs[j][e]).sum::<f64>();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_the_ndf_tables() {
        // α_1 = 1.185 (NDF1), error constant of BDF2 = 2/9 − 1/9·1.5…: check two by hand
        assert!((alpha(1) - 1.185).abs() < 1e-12);
        assert!((error_constant(1) - (-0.185 + 0.5)).abs() < 1e-12);
        assert!((alpha(5) - gamma(5)).abs() < 1e-12);
        // R(k, 1)·R(k, 1) = I (the rescaling by ratio 1 is the identity)
        let u = step_ratio_matrix(3, 1.0);
        for i in 0..=3 {
            for j in 0..=3 {
                let v: f64 = (0..=3).map(|l| u[i][l] * u[l][j]).sum();
                assert!(
                    (v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12,
                    "{i} {j} {v}"
                );
            }
        }
    }
}
