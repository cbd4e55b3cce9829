//! The smooth system between two events of a hybrid run with a continuous controller: the
//! closed loop (csys)/(csys1) whose estimators read the held messages (a digital
//! controller's players are integrated one by one: `sim::DigitalPlayer`).

use super::post::HeldInbox;
use crate::closed_loop::{BlockPreconditioner, ClosedLoop};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::solve::{OdeSystem, Preconditioner};
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

/// The closed loop reading held messages, between events.
pub(crate) struct SampledLoop<'a, G, D> {
    cl: &'a ClosedLoop<G, D>,
    held: RwLock<HeldInbox>,
}

impl<'a, G: Game, D: PlayerDynamics> SampledLoop<'a, G, D> {
    /// The loop of `cl` from `state` (every receiver holding the initial messages).
    pub fn new(cl: &'a ClosedLoop<G, D>, state: &[f64]) -> Self {
        SampledLoop {
            cl,
            held: RwLock::new(HeldInbox::new(cl, state)),
        }
    }

    /// The held messages, to read.
    pub fn held(&self) -> RwLockReadGuard<'_, HeldInbox> {
        self.held.read().unwrap_or_else(|e| e.into_inner())
    }

    /// The held messages, to change at an event (between integrator steps).
    pub fn held_mut(&self) -> RwLockWriteGuard<'_, HeldInbox> {
        self.held.write().unwrap_or_else(|e| e.into_inner())
    }
}

/// The closed loop's block preconditioner (the estimators' coupling it models is held
/// constant between events, so it is an approximation there, as everywhere).
pub(crate) struct SampledPreconditioner(BlockPreconditioner);

impl<G: Game, D: PlayerDynamics> Preconditioner<SampledLoop<'_, G, D>> for SampledPreconditioner {
    fn prepare(&mut self, system: &SampledLoop<'_, G, D>, t: f64, y: &[f64], refresh: bool) {
        self.0.prepare(system.cl, t, y, refresh);
    }

    fn apply(&mut self, system: &SampledLoop<'_, G, D>, c: f64, v: &mut [f64]) {
        self.0.apply(system.cl, c, v);
    }
}

impl<G: Game, D: PlayerDynamics> OdeSystem for SampledLoop<'_, G, D> {
    type Preconditioner = SampledPreconditioner;

    fn len(&self) -> usize {
        self.cl.layout().len()
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.cl.rhs_inbox_into(t, y, self.held().inbox(), out);
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.cl.jvp_inbox_into(t, y, v, self.held().inbox(), out);
    }

    fn preconditioner(&self) -> SampledPreconditioner {
        SampledPreconditioner(BlockPreconditioner::new(self.cl))
    }
}
