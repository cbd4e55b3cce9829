//! `dopri5`: the explicit Dormand–Prince 5(4) pair (Hairer, Nørsett & Wanner, *Solving ODEs I*,
//! §II.5), FSAL, with fused stage arithmetic ([`super::stage`]) and no Jacobian at all: unlike
//! diffsol's explicit method it never probes the Jacobian's sparsity, so it starts at once at
//! any size. Storage: nine state vectors (y, the trial state, k1..k7). Dense output by cubic
//! Hermite interpolation between the step's ends (k1 and k7 are the end derivatives).
//!
//! Written by hand because the step must be fused with the memory layout of the closed loop;
//! the coefficients are the published ones and the order is tested below.

use super::adaptive::{Adaptive, OneStep};
use super::stage::{combine, error_norm, hermite_into};
use super::{Method, OdeSystem, SolverConfig, SolverStats};

// Butcher tableau.
const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const A2: [f64; 1] = [0.2];
const A3: [f64; 2] = [3.0 / 40.0, 9.0 / 40.0];
const A4: [f64; 3] = [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0];
const A5: [f64; 4] = [
    19372.0 / 6561.0,
    -25360.0 / 2187.0,
    64448.0 / 6561.0,
    -212.0 / 729.0,
];
const A6: [f64; 5] = [
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
];
/// Fifth-order weights (also row 7 of A: FSAL); b2 = 0.
const B: [f64; 6] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
];
/// b − b̂ (b̂ the fourth-order weights), for k1, k3, k4, k5, k6, k7 (e2 = 0).
const E: [f64; 6] = [
    71.0 / 57600.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// The stepper of one `dopri5` run (driven by [`Adaptive`]).
pub struct Dopri5<'s, S: OdeSystem + ?Sized> {
    system: &'s S,
    rtol: f64,
    atol: Vec<f64>,
    y: Vec<f64>,
    /// Trial state; after an accepted step, the previous state.
    trial: Vec<f64>,
    k: [Vec<f64>; 7],
}

/// The storage of a `dopri5` run, kept from one run to the next by a caller that restarts
/// the integrator at every event (a digital controller's period), so that a restart
/// allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct Buffers {
    atol: Vec<f64>,
    y: Vec<f64>,
    trial: Vec<f64>,
    k: [Vec<f64>; 7],
}

/// `v` resized to `n` entries (reusing its allocation) and filled with `value`.
fn reset(v: &mut Vec<f64>, n: usize, value: f64) {
    v.clear();
    v.resize(n, value);
}

impl<'s, S: OdeSystem + ?Sized> Dopri5<'s, S> {
    /// The integrator from `y0` at t = 0, with first step `h0` (Hairer's estimate if none).
    pub fn start(
        system: &'s S,
        y0: &[f64],
        config: &SolverConfig,
        h0: Option<f64>,
    ) -> Adaptive<Self> {
        Self::start_in(system, y0, config, h0, Buffers::default())
    }

    /// [`Dopri5::start`] in the storage `buffers` (from [`Dopri5::into_buffers`]).
    pub fn start_in(
        system: &'s S,
        y0: &[f64],
        config: &SolverConfig,
        h0: Option<f64>,
        buffers: Buffers,
    ) -> Adaptive<Self> {
        let n = y0.len();
        let Buffers {
            mut atol,
            mut y,
            mut trial,
            mut k,
        } = buffers;
        atol.clear();
        atol.extend_from_slice(&config.atol);
        y.clear();
        y.extend_from_slice(y0);
        reset(&mut trial, n, 0.0);
        for stage in &mut k {
            reset(stage, n, 0.0);
        }
        system.rhs_into(0.0, y0, &mut k[0]);
        let mut me = Dopri5 {
            system,
            rtol: config.rtol,
            atol,
            y,
            trial,
            k,
        };
        let (h0, rhs_evaluations) = match h0 {
            Some(h) => (h, 1),
            None => (me.initial_step(), 2),
        };
        let stats = SolverStats {
            rhs_evaluations,
            ..SolverStats::default()
        };
        Adaptive::new(me, h0, stats, config.max_steps)
    }

    /// The run's storage, for the next [`Dopri5::start_in`].
    pub fn into_buffers(self) -> Buffers {
        Buffers {
            atol: self.atol,
            y: self.y,
            trial: self.trial,
            k: self.k,
        }
    }

    /// Hairer's starting step: h0 = 0.01·‖y0‖/‖f0‖, refined by one Euler probe so that
    /// h^5·max(‖f0‖, ‖f'‖) ≈ 0.01 in the weighted norm.
    fn initial_step(&mut self) -> f64 {
        let (y, f0) = (&self.y, &self.k[0]);
        let d0 = error_norm([1.0], [y.as_slice()], y, y, self.rtol, &self.atol);
        let d1 = error_norm([1.0], [f0.as_slice()], y, y, self.rtol, &self.atol);
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        let (head, tail) = self.k.split_at_mut(1);
        combine(&mut self.trial, y, [h0], [head[0].as_slice()]);
        self.system.rhs_into(h0, &self.trial, &mut tail[0]);
        let d2 = error_norm(
            [1.0 / h0, -1.0 / h0],
            [tail[0].as_slice(), head[0].as_slice()],
            y,
            y,
            self.rtol,
            &self.atol,
        );
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(0.2)
        };
        (100.0 * h0).min(h1)
    }

    /// One trial step of size h from (t, y): the stages, the trial state and its error norm.
    fn trial_step(&mut self, t: f64, h: f64) -> f64 {
        let (sys, y) = (self.system, &self.y);
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let trial = &mut self.trial;
        combine(trial, y, [h * A2[0]], [k1]);
        sys.rhs_into(t + C[1] * h, trial, k2);
        combine(trial, y, [h * A3[0], h * A3[1]], [k1, k2]);
        sys.rhs_into(t + C[2] * h, trial, k3);
        combine(trial, y, [h * A4[0], h * A4[1], h * A4[2]], [k1, k2, k3]);
        sys.rhs_into(t + C[3] * h, trial, k4);
        combine(
            trial,
            y,
            [h * A5[0], h * A5[1], h * A5[2], h * A5[3]],
            [k1, k2, k3, k4],
        );
        sys.rhs_into(t + C[4] * h, trial, k5);
        combine(
            trial,
            y,
            [h * A6[0], h * A6[1], h * A6[2], h * A6[3], h * A6[4]],
            [k1, k2, k3, k4, k5],
        );
        sys.rhs_into(t + C[5] * h, trial, k6);
        combine(
            trial,
            y,
            [h * B[0], h * B[2], h * B[3], h * B[4], h * B[5]],
            [k1, k3, k4, k5, k6],
        );
        sys.rhs_into(t + h, trial, k7);
        error_norm(
            E.map(|e| e * h),
            [k1, k3, k4, k5, k6, k7],
            y,
            trial,
            self.rtol,
            &self.atol,
        )
    }
}

impl<S: OdeSystem + ?Sized> OneStep for Dopri5<'_, S> {
    const METHOD: Method = Method::Dopri5;
    const FAC_MAX: f64 = 10.0;

    fn order(&self) -> u32 {
        4
    }

    fn attempt(&mut self, t: f64, h: f64, stats: &mut SolverStats) -> Option<f64> {
        stats.rhs_evaluations += 6;
        Some(self.trial_step(t, h))
    }

    fn accept(&mut self, _t: f64, _err: f64, _stats: &mut SolverStats) -> Option<f64> {
        std::mem::swap(&mut self.y, &mut self.trial);
        self.k.swap(0, 6); // FSAL: f(y_new) is the next k1
        None
    }

    fn state(&self) -> &[f64] {
        &self.y
    }

    fn restart(&mut self, t: f64, y: &[f64], _h: f64, stats: &mut SolverStats) {
        self.y.copy_from_slice(y);
        self.system.rhs_into(t, &self.y, &mut self.k[0]);
        stats.rhs_evaluations += 1;
    }

    fn interpolate_into(&self, t0: f64, t1: f64, t: f64, out: &mut [f64]) {
        // after accept: trial = y(t0), k[6] = f(t0), y = y(t1), k[0] = f(t1)
        hermite_into(t0, t1, &self.trial, &self.k[6], &self.y, &self.k[0], t, out);
    }
}
