//! The adaptive step driver shared by our own one-step methods (`dopri5`, `tr_bdf2_krylov`):
//! time keeping, the stop time, the step cap, the step-size controller and the
//! [`Integrator`] trait on top.
//!
//! The controller is Gustafsson's PI control in the form of Hairer & Wanner (*Solving ODEs I*,
//! §II.4, with β = 0.04 for DOPRI5): after an accepted step with error estimate err (weighted
//! RMS, ≤ 1) and the previous accepted one's err_prev,
//! h_new = h·clamp(0.9·err^(−α)·err_prev^β, 0.2, fac_max), β = 0.2/(p+1), α = 1/(p+1) − 0.75β,
//! with p the order of the estimate's lower-order solution. The β term damps the step-size
//! oscillation of explicit methods at their stability limit, where a pure I controller
//! rejects every third step or so. After a rejection, h·clamp(0.9·err^(−1/(p+1)), 0.2, 1).
//! A step shortened to meet the stop time (an event) changes neither the proposal nor
//! err_prev: it is not one of the controller's own steps, and its small error would damp the
//! next full step. A method supplies only [`OneStep`]: one trial step, its acceptance and its
//! dense output.

use super::{Integrator, Method, SolveError, SolverStats};

/// What a one-step method gives the driver.
pub trait OneStep {
    /// The method.
    const METHOD: Method;
    /// p: the local error estimate is O(h^(p+1)) (may change from step to step).
    fn order(&self) -> u32;
    /// Largest step growth per accepted step.
    const FAC_MAX: f64;
    /// Tries a step of size h from t: the weighted RMS error estimate (≤ 1 accepts), or
    /// `None` when the step's stage equations could not be solved (retried at h/4).
    fn attempt(&mut self, t: f64, h: f64, stats: &mut SolverStats) -> Option<f64>;
    /// Makes the last trial step (error estimate `err`) the current state, now at `t`;
    /// `Some(factor)` overrides the PI controller's next step (h·factor).
    fn accept(&mut self, t: f64, err: f64, stats: &mut SolverStats) -> Option<f64>;
    /// The current state.
    fn state(&self) -> &[f64];
    /// The dense output at `t` within the last accepted step [t0, t1], into `out`.
    fn interpolate_into(&self, t0: f64, t1: f64, t: f64, out: &mut [f64]);
    /// Continues from `y` at `t` as from a fresh start (the right-hand side may have changed),
    /// with `h` the next step the driver will try.
    fn restart(&mut self, t: f64, y: &[f64], h: f64, stats: &mut SolverStats);
}

/// A [`OneStep`] method under the adaptive driver.
pub struct Adaptive<M> {
    stepper: M,
    clock: Clock,
    stats: SolverStats,
    max_steps: usize,
    /// The error estimate of the last accepted step (1e-4 before the first).
    err_prev: f64,
}

impl<M: OneStep> Adaptive<M> {
    /// Starts at t = 0 with a first step `h0` and the counters of the setup (e.g. f(y0)).
    pub fn new(stepper: M, h0: f64, stats: SolverStats, max_steps: usize) -> Self {
        Adaptive {
            stepper,
            clock: Clock::new(M::METHOD, h0),
            stats,
            max_steps,
            err_prev: 1e-4,
        }
    }
}

impl<M> Adaptive<M> {
    /// The stepper, the run over.
    pub fn into_stepper(self) -> M {
        self.stepper
    }
}

impl<M: OneStep> Integrator for Adaptive<M> {
    fn method(&self) -> Method {
        M::METHOD
    }

    fn t(&self) -> f64 {
        self.clock.t
    }

    fn state(&self) -> &[f64] {
        self.stepper.state()
    }

    fn step(&mut self) -> Result<(), SolveError> {
        if self.stats.steps >= self.max_steps {
            return Err(SolveError::StepLimit {
                method: self.clock.method,
                t: self.clock.t,
                steps: self.max_steps,
            });
        }
        loop {
            let h = self.clock.trial()?;
            match self.stepper.attempt(self.clock.t, h, &mut self.stats) {
                Some(err) if err <= 1.0 => {
                    let order = self.stepper.order();
                    let own = self
                        .stepper
                        .accept(self.clock.after(h), err, &mut self.stats);
                    let pi = pi_factor(err, self.err_prev, order, M::FAC_MAX);
                    if !self.clock.shortened(h) {
                        self.err_prev = err.max(1e-4);
                    }
                    self.clock.accept(h, own.unwrap_or(pi));
                    self.stats.steps += 1;
                    return Ok(());
                }
                Some(err) => {
                    self.stats.rejected_steps += 1;
                    self.clock
                        .reject(h, step_factor(err, self.stepper.order(), 1.0));
                }
                None => {
                    self.stats.rejected_steps += 1;
                    self.clock.reject(h, 0.25);
                }
            }
        }
    }

    fn set_stop_time(&mut self, t: f64) -> Result<(), SolveError> {
        self.clock.set_stop(t)
    }

    fn proposed_step(&self) -> f64 {
        self.clock.h
    }

    fn restart(&mut self, y: &[f64]) -> Result<(), SolveError> {
        let c = &mut self.clock;
        c.t_prev = c.t;
        self.stepper.restart(c.t, y, c.h, &mut self.stats);
        Ok(())
    }

    fn interpolate_into(&self, t: f64, out: &mut [f64]) -> Result<(), SolveError> {
        let c = &self.clock;
        if t == c.t {
            out.copy_from_slice(self.stepper.state());
            return Ok(());
        }
        if self.stats.steps == 0 || t < c.t_prev || t > c.t {
            return Err(c.error(format!(
                "cannot interpolate at t = {t} outside the last step [{}, {}]",
                c.t_prev, c.t
            )));
        }
        self.stepper.interpolate_into(c.t_prev, c.t, t, out);
        Ok(())
    }

    fn stats(&self) -> SolverStats {
        self.stats
    }
}

/// Time keeping of an adaptive one-step method: the current and previous times, the
/// proposed step and the stop time (shared by `dopri5` and `tr_bdf2_krylov`).
#[derive(Clone, Copy, Debug)]
struct Clock {
    /// Current time.
    t: f64,
    /// Start of the last accepted step.
    t_prev: f64,
    /// Proposed next step.
    h: f64,
    /// Steps never pass this.
    t_stop: f64,
    method: Method,
}

impl Clock {
    /// At t = 0 with a first step `h`.
    fn new(method: Method, h: f64) -> Self {
        Clock {
            t: 0.0,
            t_prev: 0.0,
            h,
            t_stop: f64::INFINITY,
            method,
        }
    }

    /// The next trial step, shortened to the stop time; an error once it underflows: below
    /// 10⁻¹⁴ of the time scale, max(|t|, min(1, |stop time|)), so that a horizon below 1 has
    /// a floor of its own size.
    fn trial(&self) -> Result<f64, SolveError> {
        let h = self.h.min(self.t_stop - self.t);
        let scale = self.t.abs().max(self.t_stop.abs().min(1.0));
        if h.partial_cmp(&(1e-14 * scale)) != Some(std::cmp::Ordering::Greater) {
            return Err(SolveError::StepSizeTooSmall {
                method: self.method,
                t: self.t,
                h,
            });
        }
        Ok(h)
    }

    /// The time after a step of size h (the stop time exactly when h reaches it).
    fn after(&self, h: f64) -> f64 {
        if h == self.t_stop - self.t {
            self.t_stop
        } else {
            self.t + h
        }
    }

    /// Whether a step of size h was shortened to meet the stop time (not one of the
    /// controller's own steps: it keeps the proposal and the error memory).
    fn shortened(&self, h: f64) -> bool {
        h < self.h
    }

    /// Accepts a step of size h and proposes h·`factor` next (a step shortened to meet the
    /// stop time keeps the earlier proposal).
    fn accept(&mut self, h: f64, factor: f64) {
        self.t_prev = self.t;
        self.t = self.after(h);
        if !self.shortened(h) {
            self.h = h * factor;
        }
    }

    /// Rejects a step of size h and proposes h·`factor` instead.
    fn reject(&mut self, h: f64, factor: f64) {
        self.h = h * factor;
    }

    /// Sets the stop time (after the current time).
    fn set_stop(&mut self, t: f64) -> Result<(), SolveError> {
        if t <= self.t {
            return Err(self.error(format!("stop time {t} is not after the current time")));
        }
        self.t_stop = t;
        Ok(())
    }

    /// A step failure at the current time.
    fn error(&self, message: String) -> SolveError {
        SolveError::Step {
            method: self.method,
            t: self.t,
            message,
        }
    }
}

/// The step-size factor after a rejected step of a method whose local error is
/// O(h^(order+1)): 0.9·err^(−1/(order+1)), within [0.2, `max`].
fn step_factor(err: f64, order: u32, max: f64) -> f64 {
    if err == 0.0 {
        max
    } else if err.is_finite() {
        (0.9 * err.powf(-1.0 / f64::from(order + 1))).clamp(0.2, max)
    } else {
        0.2
    }
}

/// The PI factor after an accepted step (see the module documentation).
fn pi_factor(err: f64, err_prev: f64, order: u32, max: f64) -> f64 {
    let beta = 0.2 / f64::from(order + 1);
    let alpha = 1.0 / f64::from(order + 1) - 0.75 * beta;
    if err == 0.0 {
        max
    } else {
        (0.9 * err.powf(-alpha) * err_prev.powf(beta)).clamp(0.2, max)
    }
}

#[cfg(test)]
mod tests {
    use super::super::dopri5::Dopri5;
    use super::super::tests::Linear;
    use super::super::{Integrator, SolverConfig};

    #[test]
    fn a_step_cut_short_by_the_stop_time_leaves_the_controller_as_it_was() {
        let mut integ = Dopri5::start(
            &Linear,
            &[1.0, 0.0, 0.0],
            &SolverConfig::default(),
            Some(1e-3),
        );
        integ.step().unwrap();
        // a memory no step here leaves exactly
        integ.err_prev = 0.5;
        let (h, err_prev) = (integ.clock.h, integ.err_prev);
        integ.set_stop_time(integ.t() + 0.1 * h).unwrap();
        integ.step().unwrap();
        assert_eq!((integ.clock.h, integ.err_prev), (h, err_prev));
        // a step of the proposed size moves both on
        integ.set_stop_time(f64::INFINITY).unwrap();
        integ.step().unwrap();
        assert_ne!(integ.err_prev, err_prev);
        assert_ne!(integ.clock.h, h);
    }
}
