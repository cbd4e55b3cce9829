//! `tr_bdf2_krylov`: the L-stable TR-BDF2 method (Bank et al. 1985; error estimate and
//! filtering of Hosea & Shampine 1996) with a matrix-free inexact Newton–Krylov solve of its
//! two implicit stages. Nothing of size (states)² is ever formed: the stage Jacobian
//! I − d·h·J acts through the system's exact Jacobian-vector product inside [`Gmres`].
//!
//! One step from (tₙ, yₙ) with γ = 2 − √2, d = γ/2, w = √2/4:
//! - trapezoidal stage to tₙ + γh:  z₂ = yₙ + d·h·(fₙ + f(z₂));
//! - BDF2 stage to tₙ + h:          z₃ = yₙ + w·h·(fₙ + f₂) + d·h·f(z₃),  yₙ₊₁ = z₃;
//! - error: (I − d·h·J)⁻¹ · h·((4w − 1)/3·fₙ − f₂/3 + 2d/3·f₃) (the filtered difference to the
//!   embedded third-order solution), in the weighted RMS norm; order 2, so h ∝ err^(−1/3).
//!
//! Each stage equation G(z) = z − ψ − d·h·f(z) = 0 is solved by Newton's method in the
//! scaled variables W·z (W = diag 1/(atol + rtol·|yₙ|)); each Newton correction by restarted
//! GMRES to a residual of [`LINEAR_TOL`] in that norm, right-preconditioned by the diagonal
//! 1 − d·h·diag(J) that the system supplies ([`OdeSystem::jacobian_diagonal_into`]; for the
//! closed loop the estimator block's, which is linear and carries the stiff consensus modes).
//!
//! Counters: `rhs_evaluations` = Newton residuals + one f(yₙ₊₁) per accepted step;
//! `jvp_evaluations` = GMRES operator applications; `jacobian_evaluations` = 0 (none formed).

use super::adaptive::{Adaptive, OneStep};
use super::gmres::Gmres;
use super::stage::{atol_at, combine, hermite_into, wrms};
use super::{Method, OdeSystem, SolverConfig, SolverStats};

const GAMMA: f64 = 2.0 - std::f64::consts::SQRT_2;
const D: f64 = GAMMA / 2.0;
const W: f64 = std::f64::consts::SQRT_2 / 4.0;
/// Newton stops when the weighted RMS of the correction falls below this (1 = the tolerance).
const NEWTON_TOL: f64 = 0.05;
/// At most this many Newton iterations per stage before the step is retried smaller.
const NEWTON_MAX: usize = 6;
/// GMRES stops at this weighted RMS residual.
pub const LINEAR_TOL: f64 = 0.005;
/// Krylov subspace dimension before a restart.
const RESTART: usize = 30;
/// Cap on GMRES operator applications per linear solve.
const LINEAR_MAX: usize = 150;

/// Work vectors of the Newton–Krylov solves.
struct Work {
    /// The scaling weights W.
    weights: Vec<f64>,
    /// 1 / (1 − d·h·diag J), the preconditioner.
    precond: Vec<f64>,
    diag: Vec<f64>,
    fz: Vec<f64>,
    residual: Vec<f64>,
    delta: Vec<f64>,
    unscaled: Vec<f64>,
    jv: Vec<f64>,
    gmres: Gmres,
}

/// The stepper of one `tr_bdf2_krylov` run (driven by [`Adaptive`]).
pub struct TrBdf2Krylov<'s, S: OdeSystem + ?Sized> {
    system: &'s S,
    rtol: f64,
    atol: Vec<f64>,
    y: Vec<f64>,
    f: Vec<f64>,
    y_prev: Vec<f64>,
    f_prev: Vec<f64>,
    z2: Vec<f64>,
    f2: Vec<f64>,
    z3: Vec<f64>,
    psi: Vec<f64>,
    work: Work,
}

/// Why a stage solve failed (the step is retried smaller).
struct NewtonFailed;

impl<'s, S: OdeSystem + ?Sized> TrBdf2Krylov<'s, S> {
    /// The integrator from `y0` at t = 0.
    pub fn start(system: &'s S, y0: &[f64], config: &SolverConfig) -> Adaptive<Self> {
        let n = y0.len();
        let v = || vec![0.0; n];
        let mut f = v();
        system.rhs_into(0.0, y0, &mut f);
        let me = TrBdf2Krylov {
            system,
            rtol: config.rtol,
            atol: config.atol.clone(),
            y: y0.to_vec(),
            f,
            y_prev: v(),
            f_prev: v(),
            z2: v(),
            f2: v(),
            z3: v(),
            psi: v(),
            work: Work {
                weights: v(),
                precond: v(),
                diag: v(),
                fz: v(),
                residual: v(),
                delta: v(),
                unscaled: v(),
                jv: v(),
                gmres: Gmres::new(n, RESTART),
            },
        };
        let d0 = wrms(&me.y, &me.y, me.rtol, &me.atol);
        let d1 = wrms(&me.f, &me.y, me.rtol, &me.atol);
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            (0.01 * d0 / d1).min(1.0)
        };
        let stats = SolverStats {
            rhs_evaluations: 1,
            ..SolverStats::default()
        };
        Adaptive::new(me, h0, stats, config.max_steps)
    }

    /// One trial step of size h from t; Ok(error norm) or a failed stage solve.
    fn trial_step(&mut self, t: f64, h: f64, stats: &mut SolverStats) -> Result<f64, NewtonFailed> {
        let dh = D * h;
        let sys = self.system;
        let work = &mut self.work;
        for (i, w) in work.weights.iter_mut().enumerate() {
            *w = 1.0 / (atol_at(&self.atol, i) + self.rtol * self.y[i].abs());
        }
        sys.jacobian_diagonal_into(t, &self.y, &mut work.diag);
        for (p, d) in work.precond.iter_mut().zip(&work.diag) {
            *p = 1.0 / (1.0 - dh * d).max(1.0);
        }
        // trapezoidal stage
        combine(&mut self.psi, &self.y, [dh], [&self.f]);
        combine(&mut self.z2, &self.y, [GAMMA * h], [&self.f]);
        newton(sys, stats, work, t + GAMMA * h, dh, &self.psi, &mut self.z2)?;
        for ((f2, z), p) in self.f2.iter_mut().zip(&self.z2).zip(&self.psi) {
            *f2 = (z - p) / dh;
        }
        // BDF2 stage
        combine(&mut self.psi, &self.y, [W * h, W * h], [&self.f, &self.f2]);
        combine(&mut self.z3, &self.psi, [dh], [&self.f2]);
        newton(sys, stats, work, t + h, dh, &self.psi, &mut self.z3)?;
        // error estimate, filtered by (I − d·h·J)⁻¹ (Hosea & Shampine)
        let [e1, e2, e3] = [h * (4.0 * W - 1.0) / 3.0, -h / 3.0, h * 2.0 * D / 3.0];
        for i in 0..self.y.len() {
            let f3 = (self.z3[i] - self.psi[i]) / dh;
            work.residual[i] = work.weights[i] * (e1 * self.f[i] + e2 * self.f2[i] + e3 * f3);
        }
        linear_solve(sys, stats, work, t + h, dh, &self.z3);
        let n = self.y.len() as f64;
        Ok((work.delta.iter().map(|d| d * d).sum::<f64>() / n).sqrt())
    }
}

/// Solves (I − dh·J(z))·δ = residual in the scaled variables (both scaled by W) into
/// `work.delta` by preconditioned GMRES; J·v is the system's exact JVP at (t, z).
fn linear_solve<S: OdeSystem + ?Sized>(
    sys: &S,
    stats: &mut SolverStats,
    work: &mut Work,
    t: f64,
    dh: f64,
    z: &[f64],
) -> bool {
    let Work {
        weights,
        precond,
        residual,
        delta,
        unscaled,
        jv,
        gmres,
        ..
    } = work;
    let n = z.len();
    let tol = LINEAR_TOL * (n as f64).sqrt();
    let out = gmres.solve(
        |v, out| {
            for ((u, vi), w) in unscaled.iter_mut().zip(v).zip(weights.iter()) {
                *u = vi / w;
            }
            sys.jvp_into(t, z, unscaled, jv);
            for (((o, vi), j), w) in out.iter_mut().zip(v).zip(jv.iter()).zip(weights.iter()) {
                *o = vi - dh * j * w;
            }
        },
        |v| v.iter_mut().zip(precond.iter()).for_each(|(a, p)| *a *= p),
        residual,
        delta,
        tol,
        LINEAR_MAX,
    );
    stats.jvp_evaluations += out.iterations;
    out.converged
}

/// Newton's method for z − ψ − dh·f(t, z) = 0 from the guess in `z`.
#[allow(clippy::too_many_arguments)]
fn newton<S: OdeSystem + ?Sized>(
    sys: &S,
    stats: &mut SolverStats,
    work: &mut Work,
    t: f64,
    dh: f64,
    psi: &[f64],
    z: &mut [f64],
) -> Result<(), NewtonFailed> {
    let n = z.len() as f64;
    let mut previous = f64::INFINITY;
    for _ in 0..NEWTON_MAX {
        sys.rhs_into(t, z, &mut work.fz);
        stats.rhs_evaluations += 1;
        for i in 0..z.len() {
            work.residual[i] = work.weights[i] * (psi[i] + dh * work.fz[i] - z[i]);
        }
        if work.residual.iter().any(|r| !r.is_finite()) {
            return Err(NewtonFailed);
        }
        linear_solve(sys, stats, work, t, dh, z);
        let norm = (work.delta.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
        for ((zi, d), w) in z.iter_mut().zip(&work.delta).zip(&work.weights) {
            *zi += d / w;
        }
        let rate = norm / previous;
        if norm <= NEWTON_TOL || (rate < 1.0 && rate / (1.0 - rate) * norm <= NEWTON_TOL) {
            return Ok(());
        }
        if !norm.is_finite() || rate > 0.9 {
            return Err(NewtonFailed);
        }
        previous = norm;
    }
    Err(NewtonFailed)
}

impl<S: OdeSystem + ?Sized> OneStep for TrBdf2Krylov<'_, S> {
    const METHOD: Method = Method::TrBdf2Krylov;
    const ORDER: u32 = 2;
    const FAC_MAX: f64 = 5.0;

    fn attempt(&mut self, t: f64, h: f64, stats: &mut SolverStats) -> Option<f64> {
        self.trial_step(t, h, stats).ok()
    }

    fn accept(&mut self, t: f64, stats: &mut SolverStats) {
        std::mem::swap(&mut self.y_prev, &mut self.y);
        std::mem::swap(&mut self.f_prev, &mut self.f);
        std::mem::swap(&mut self.y, &mut self.z3);
        self.system.rhs_into(t, &self.y, &mut self.f);
        stats.rhs_evaluations += 1;
    }

    fn state(&self) -> &[f64] {
        &self.y
    }

    fn interpolate_into(&self, t0: f64, t1: f64, t: f64, out: &mut [f64]) {
        hermite_into(t0, t1, &self.y_prev, &self.f_prev, &self.y, &self.f, t, out);
    }
}
