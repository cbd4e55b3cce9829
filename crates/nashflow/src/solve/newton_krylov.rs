//! Matrix-free inexact Newton–Krylov solves of implicit-step equations
//! G(z) = z − ψ − c·f(t, z) = 0 (c = d·h for TR-BDF2's stages, h/α_k for BDF), shared by
//! `tr_bdf2_krylov` and `bdf_krylov`.
//!
//! Everything runs in the scaled variables W·z, W = diag 1/(atol + rtol·|y|), so every norm is
//! the weighted RMS of the error test (1 = the tolerance). Each Newton correction solves
//! (I − c·J(z))·δ = −G(z) by restarted GMRES to a residual of [`LINEAR_TOL`], with J·v the
//! system's exact Jacobian-vector product at the current iterate (so the iteration is a true
//! Newton iteration, not a modified one) and the system's right preconditioner
//! ([`OdeSystem::Preconditioner`], owned here; for the closed loop the player and observer
//! blocks, exact for the c their inverses were last formed for, and a Gauss–Seidel sweep of
//! the estimator block), set up every [`REFRESH_EVERY`] preparations and after a failed
//! Newton iteration. No matrix is ever formed.

use super::gmres::Gmres;
use super::stage::atol_at;
use super::{OdeSystem, Preconditioner, SolverStats};

/// Newton stops when the weighted RMS of the correction falls below this.
const NEWTON_TOL: f64 = 0.05;
/// At most this many Newton iterations before the step is retried smaller.
const NEWTON_MAX: usize = 6;
/// GMRES stops at this weighted RMS residual.
pub const LINEAR_TOL: f64 = 0.005;
/// Krylov subspace dimension before a restart.
const RESTART: usize = 30;
/// Cap on GMRES operator applications per linear solve.
const LINEAR_MAX: usize = 150;
/// The system's preconditioner is refreshed after this many preparations (and after a failed
/// Newton iteration).
const REFRESH_EVERY: usize = 20;

/// The stage equations could not be solved (the step is retried smaller).
pub struct NewtonFailed;

/// Work vectors of the Newton–Krylov solves, allocated once per run, and the system's
/// preconditioner `P`.
pub struct Work<P> {
    weights: Vec<f64>,
    inv_weights: Vec<f64>,
    preconditioner: P,
    fz: Vec<f64>,
    /// The right-hand side of the last linear solve, scaled.
    pub residual: Vec<f64>,
    /// The solution of the last linear solve, scaled.
    pub delta: Vec<f64>,
    jv: Vec<f64>,
    gmres: Gmres,
    /// c of the iteration matrix I − c·J the preconditioner was set up for.
    c: f64,
    /// Preparations since the system's preconditioner was last refreshed.
    since_refresh: usize,
}

impl<P> Work<P> {
    /// Work vectors for `n` states, with `preconditioner`.
    pub fn new(n: usize, preconditioner: P) -> Self {
        let v = || vec![0.0; n];
        Work {
            weights: v(),
            inv_weights: v(),
            preconditioner,
            fz: v(),
            residual: v(),
            delta: v(),
            jv: v(),
            gmres: Gmres::new(n, RESTART),
            c: f64::NAN,
            since_refresh: REFRESH_EVERY,
        }
    }

    /// Sets the weights from the state `y` and the preconditioner for I − c·J at (t, y).
    pub fn prepare<S: OdeSystem<Preconditioner = P> + ?Sized>(
        &mut self,
        sys: &S,
        t: f64,
        y: &[f64],
        rtol: f64,
        atol: &[f64],
        c: f64,
    ) where
        P: Preconditioner<S>,
    {
        for (i, (w, iw)) in self
            .weights
            .iter_mut()
            .zip(&mut self.inv_weights)
            .enumerate()
        {
            *iw = atol_at(atol, i) + rtol * y[i].abs();
            *w = 1.0 / *iw;
        }
        let refresh = self.since_refresh >= REFRESH_EVERY;
        self.preconditioner.prepare(sys, t, y, refresh);
        self.since_refresh = if refresh { 1 } else { self.since_refresh + 1 };
        self.c = c;
    }

    /// Marks the system's preconditioner for a refresh at the next preparation (the system
    /// changed, e.g. at a hybrid system's event).
    pub fn invalidate(&mut self) {
        self.since_refresh = REFRESH_EVERY;
    }

    /// W·v, entry i.
    pub fn scaled(&self, i: usize, v: f64) -> f64 {
        self.weights[i] * v
    }

    /// Weighted RMS of the last solution `delta`.
    pub fn delta_norm(&self) -> f64 {
        let n = self.delta.len().max(1) as f64;
        (self.delta.iter().map(|d| d * d).sum::<f64>() / n).sqrt()
    }

    /// Solves (I − c·J(t, z))·δ = `residual` (both scaled) into `delta`; whether GMRES met
    /// [`LINEAR_TOL`].
    ///
    /// In the scaled variables the operator is W·(I − c·J)·W⁻¹ and the preconditioner
    /// W·P⁻¹·W⁻¹; GMRES runs on the unscaled preconditioned vectors z = P⁻¹·W⁻¹·v, so the
    /// inner W⁻¹·W pair never appears: per iteration one pass unscales before the system's
    /// P⁻¹, the JVP acts on z, and one pass forms
    /// W·(z − c·J·z). The solution comes out unscaled and is scaled once.
    pub fn linear_solve<S: OdeSystem<Preconditioner = P> + ?Sized>(
        &mut self,
        sys: &S,
        stats: &mut SolverStats,
        t: f64,
        z: &[f64],
    ) -> bool
    where
        P: Preconditioner<S>,
    {
        let Work {
            weights,
            inv_weights,
            preconditioner,
            residual,
            delta,
            jv,
            gmres,
            c,
            ..
        } = self;
        let c = *c;
        let tol = LINEAR_TOL * (z.len() as f64).sqrt();
        let out = gmres.solve(
            // P⁻¹·W⁻¹·v
            |v, out| {
                for ((u, vi), iw) in out.iter_mut().zip(v).zip(inv_weights.iter()) {
                    *u = vi * iw;
                }
                preconditioner.apply(sys, c, out);
            },
            // W·(I − c·J)·u
            |u, out| {
                sys.jvp_into(t, z, u, jv);
                for (((o, u), j), w) in out
                    .iter_mut()
                    .zip(u.iter())
                    .zip(jv.iter())
                    .zip(weights.iter())
                {
                    *o = (u - c * j) * w;
                }
            },
            residual,
            delta,
            tol,
            LINEAR_MAX,
        );
        delta
            .iter_mut()
            .zip(weights.iter())
            .for_each(|(d, w)| *d *= w);
        stats.jvp_evaluations += out.iterations;
        out.converged
    }

    /// Newton's method for z − ψ − c·f(t, z) = 0 from the guess in `z` (c as prepared); on
    /// success f(t, z) at the last iterate before the final correction is in [`Work::fz`].
    /// A failure marks the system's preconditioner for a refresh at the next preparation.
    pub fn newton<S: OdeSystem<Preconditioner = P> + ?Sized>(
        &mut self,
        sys: &S,
        stats: &mut SolverStats,
        t: f64,
        psi: &[f64],
        z: &mut [f64],
    ) -> Result<usize, NewtonFailed>
    where
        P: Preconditioner<S>,
    {
        let out = 'solve: {
            let mut previous = f64::INFINITY;
            for iteration in 1..=NEWTON_MAX {
                sys.rhs_into(t, z, &mut self.fz);
                stats.rhs_evaluations += 1;
                let c = self.c;
                let mut finite = true;
                for ((((r, w), p), f), zi) in self
                    .residual
                    .iter_mut()
                    .zip(&self.weights)
                    .zip(psi)
                    .zip(&self.fz)
                    .zip(z.iter())
                {
                    *r = w * (p + c * f - zi);
                    finite &= r.is_finite();
                }
                if !finite {
                    break 'solve Err(NewtonFailed);
                }
                self.linear_solve(sys, stats, t, z);
                let mut sum = 0.0;
                for ((zi, d), iw) in z.iter_mut().zip(&self.delta).zip(&self.inv_weights) {
                    sum += d * d;
                    *zi += d * iw;
                }
                let norm = (sum / z.len().max(1) as f64).sqrt();
                let rate = norm / previous;
                if norm <= NEWTON_TOL || (rate < 1.0 && rate / (1.0 - rate) * norm <= NEWTON_TOL) {
                    break 'solve Ok(iteration);
                }
                if !norm.is_finite() || rate > 0.9 {
                    break 'solve Err(NewtonFailed);
                }
                previous = norm;
            }
            Err(NewtonFailed)
        };
        if out.is_err() {
            self.since_refresh = REFRESH_EVERY;
        }
        out
    }
}
