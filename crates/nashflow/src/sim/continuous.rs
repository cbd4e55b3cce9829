//! The paper's continuous closed loop (csys)/(csys1) as a regime of the driver: one
//! integration to t_end, its output grid sampled by dense output.

use super::config::SimConfig;
use super::driver::{Driver, Regime, drive_run, non_finite_at_start};
use super::outcome::{SimResult, StopReason, failed};
use super::record::Observe;
use crate::closed_loop::{ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::solve::{Integrator, SolveError, SolverStats, with_integrator};
use std::sync::atomic::AtomicBool;

/// A run of the continuous `closed_loop` in the calling thread.
pub(super) fn simulate<G: Game, D: PlayerDynamics>(
    closed_loop: &ClosedLoop<G, D>,
    initial: &[f64],
    x_star: &[f64],
    config: &SimConfig,
    stop: &AtomicBool,
    observer: &mut dyn Observe,
) -> Result<SimResult, SolveError> {
    let layout = *closed_loop.layout();
    let mut driver = Driver::new((layout, x_star), config, initial, stop, observer);
    // A right-hand side that is already non-finite at t = 0 (a model's NaN) would only show up
    // as a collapsing step size later: name its block now.
    if let Some(stop) = non_finite_at_start(closed_loop, initial, &layout) {
        let ended = (initial.to_vec(), stop, SolverStats::default());
        return Ok(driver.finish(ended, None));
    }
    let ended = with_integrator(closed_loop, initial, &config.solver, |integ| {
        let mut regime = Continuous {
            integ,
            layout,
            last: initial.to_vec(),
        };
        let stop = drive_run(&mut regime, &mut driver);
        (regime.last, stop, regime.integ.stats())
    })?;
    Ok(driver.finish(ended, None))
}

/// The paper's continuous loop (csys)/(csys1): one integration to t_end, the grid sampled by
/// dense output; no events between.
struct Continuous<'i> {
    integ: &'i mut dyn Integrator,
    layout: StateLayout,
    /// The last recorded sample (returned as the final state).
    last: Vec<f64>,
}

impl<'r> Regime<Driver<'r>> for Continuous<'_> {
    type Stop = StopReason;

    fn at_event(&mut self, _: f64, _: &mut Driver<'r>) -> Result<(), StopReason> {
        Ok(())
    }

    fn next_event(&self) -> f64 {
        f64::INFINITY
    }

    fn advance(&mut self, _: f64, t_end: f64, driver: &mut Driver<'r>) -> Result<(), StopReason> {
        let integ = &mut *self.integ;
        integ.set_stop_time(t_end).map_err(failed)?;
        while driver.next_time().is_some() {
            integ.step().map_err(failed)?;
            let t = integ.t();
            driver.check(t, integ.state(), |k| self.layout.block_of(k).to_string())?;
            while let Some(tk) = driver.next_time().filter(|&g| g <= t) {
                if tk >= t {
                    self.last.copy_from_slice(integ.state());
                } else {
                    integ.interpolate_into(tk, &mut self.last).map_err(failed)?;
                }
                driver.record(&self.last, integ.stats().steps)?;
            }
        }
        Ok(())
    }
}
