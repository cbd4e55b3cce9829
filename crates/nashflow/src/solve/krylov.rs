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
//! Each stage equation G(z) = z − ψ − d·h·f(z) = 0 is solved matrix-free by
//! [`super::newton_krylov`] (Newton–GMRES in the error test's scaled variables, preconditioned
//! by the estimator block's diagonal).
//!
//! Counters: `rhs_evaluations` = Newton residuals + one f(yₙ₊₁) per accepted step;
//! `jvp_evaluations` = GMRES operator applications; `jacobian_evaluations` = 0 (none formed).

use super::adaptive::{Adaptive, OneStep};
use super::newton_krylov::{NewtonFailed, Work};
use super::stage::{combine, hermite_into, wrms};
use super::{Method, OdeSystem, SolverConfig, SolverStats};

const GAMMA: f64 = 2.0 - std::f64::consts::SQRT_2;
const D: f64 = GAMMA / 2.0;
const W: f64 = std::f64::consts::SQRT_2 / 4.0;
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
    work: Work<S::Preconditioner>,
}

impl<'s, S: OdeSystem + ?Sized> TrBdf2Krylov<'s, S> {
    /// The integrator from `y0` at t = 0, with first step `h0` (estimated if none).
    pub fn start(
        system: &'s S,
        y0: &[f64],
        config: &SolverConfig,
        h0: Option<f64>,
    ) -> Adaptive<Self> {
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
            work: Work::new(n, system.preconditioner()),
        };
        let d0 = wrms(&me.y, &me.y, me.rtol, &me.atol);
        let d1 = wrms(&me.f, &me.y, me.rtol, &me.atol);
        let h0 = h0.unwrap_or(if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            (0.01 * d0 / d1).min(1.0)
        });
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
        work.prepare(sys, t, &self.y, self.rtol, &self.atol, dh);
        // trapezoidal stage
        combine(&mut self.psi, &self.y, [dh], [&self.f]);
        combine(&mut self.z2, &self.y, [GAMMA * h], [&self.f]);
        work.newton(sys, stats, t + GAMMA * h, &self.psi, &mut self.z2)?;
        for ((f2, z), p) in self.f2.iter_mut().zip(&self.z2).zip(&self.psi) {
            *f2 = (z - p) / dh;
        }
        // BDF2 stage
        combine(&mut self.psi, &self.y, [W * h, W * h], [&self.f, &self.f2]);
        combine(&mut self.z3, &self.psi, [dh], [&self.f2]);
        work.newton(sys, stats, t + h, &self.psi, &mut self.z3)?;
        // error estimate, filtered by (I − d·h·J)⁻¹ (Hosea & Shampine)
        let [e1, e2, e3] = [h * (4.0 * W - 1.0) / 3.0, -h / 3.0, h * 2.0 * D / 3.0];
        for i in 0..self.y.len() {
            let f3 = (self.z3[i] - self.psi[i]) / dh;
            work.residual[i] = work.scaled(i, e1 * self.f[i] + e2 * self.f2[i] + e3 * f3);
        }
        work.linear_solve(sys, stats, t + h, &self.z3);
        Ok(work.delta_norm())
    }
}

impl<S: OdeSystem + ?Sized> OneStep for TrBdf2Krylov<'_, S> {
    const METHOD: Method = Method::TrBdf2Krylov;
    const FAC_MAX: f64 = 5.0;

    fn order(&self) -> u32 {
        2
    }

    fn attempt(&mut self, t: f64, h: f64, stats: &mut SolverStats) -> Option<f64> {
        self.trial_step(t, h, stats).ok()
    }

    fn accept(&mut self, t: f64, _err: f64, stats: &mut SolverStats) -> Option<f64> {
        std::mem::swap(&mut self.y_prev, &mut self.y);
        std::mem::swap(&mut self.f_prev, &mut self.f);
        std::mem::swap(&mut self.y, &mut self.z3);
        self.system.rhs_into(t, &self.y, &mut self.f);
        stats.rhs_evaluations += 1;
        None
    }

    fn state(&self) -> &[f64] {
        &self.y
    }

    fn restart(&mut self, t: f64, y: &[f64], _h: f64, stats: &mut SolverStats) {
        self.y.copy_from_slice(y);
        self.system.rhs_into(t, &self.y, &mut self.f);
        stats.rhs_evaluations += 1;
        self.work.invalidate();
    }

    fn interpolate_into(&self, t0: f64, t1: f64, t: f64, out: &mut [f64]) {
        hermite_into(t0, t1, &self.y_prev, &self.f_prev, &self.y, &self.f, t, out);
    }
}
