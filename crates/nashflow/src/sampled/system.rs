//! The smooth system between two events of a hybrid run with a continuous controller on a
//! synchronous network: the closed loop (csys)/(csys1) whose estimators read the held
//! messages, with the estimates in the coordinates where they are at rest between events
//! ([`SampledLoop`]): x̂(t) = β + w ⊙ e^{−c (t − t0)}, β = b/c, exactly. (The players of
//! any other network, and a digital controller's, are integrated one by one: module
//! `sim`.)

use super::post::HeldInbox;
use crate::closed_loop::{BlockPreconditioner, ClosedLoop, Inbox, settle_into};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::solve::{OdeSystem, Preconditioner};
use std::cell::{Ref, RefCell, RefMut};

/// The closed loop reading held messages, between events, in settling coordinates: a wrapper
/// that turns the integrator's state (estimates as w) into the loop's (x̂ = β + w ⊙ e^{−c τ})
/// and hands it to the closed loop reading [`Inbox::Held`], with the estimate rates 0 (w is
/// at rest). The held messages change only at events, between integrator steps, on the
/// thread that steps: a `RefCell`, no lock.
pub(crate) struct SampledLoop<'a, G, D> {
    cl: &'a ClosedLoop<G, D>,
    held: RefCell<HeldInbox>,
    settling: RefCell<Settling>,
    /// The state, and a direction, in the loop's coordinates (reused between evaluations).
    scratch: RefCell<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

/// β = b/c per estimate entry (0 where c = 0) and t0, the last event.
struct Settling {
    rest: Vec<f64>,
    since: f64,
}

impl<'a, G: Game, D: PlayerDynamics> SampledLoop<'a, G, D> {
    /// The loop of `cl` from `state` (every receiver holding the initial messages).
    pub fn new(cl: &'a ClosedLoop<G, D>, state: &[f64]) -> Self {
        let held = HeldInbox::new(cl, state);
        let rest = vec![0.0; held.rates().1.len()];
        let me = SampledLoop {
            cl,
            held: RefCell::new(held),
            settling: RefCell::new(Settling { rest, since: 0.0 }),
            scratch: RefCell::new(Default::default()),
        };
        me.settle_from(0.0);
        me
    }

    /// The held messages, to read.
    pub fn held(&self) -> Ref<'_, HeldInbox> {
        self.held.borrow()
    }

    /// The held messages, to change at an event (between integrator steps; then
    /// [`SampledLoop::settle_from`]).
    pub fn held_mut(&self) -> RefMut<'_, HeldInbox> {
        self.held.borrow_mut()
    }

    /// Starts the settling coordinates at `t` from what is held now.
    pub fn settle_from(&self, t: f64) {
        let held = self.held();
        let (b, c) = held.rates();
        let mut s = self.settling.borrow_mut();
        for ((r, b), c) in s.rest.iter_mut().zip(b).zip(c) {
            *r = if *c > 0.0 { b / c } else { 0.0 };
        }
        s.since = t;
    }

    /// A state at `t` in settling coordinates turned into the loop's (x̂ for w), in place.
    pub fn unsettle(&self, t: f64, state: &mut [f64], scratch: &mut Vec<f64>) {
        let at = self.cl.layout().estimates_offset();
        let (held, s) = (self.held(), self.settling.borrow());
        let c = held.rates().1;
        let w = &mut state[at..at + c.len()];
        settle_into(w, Some(&s.rest), c, t - s.since, scratch);
        w.copy_from_slice(scratch);
    }

    /// A loop state turned into settling coordinates (w = x̂ − β), in place.
    pub fn settle(&self, state: &mut [f64]) {
        let at = self.cl.layout().estimates_offset();
        let s = self.settling.borrow();
        for (x, r) in state[at..at + s.rest.len()].iter_mut().zip(&s.rest) {
            *x -= r;
        }
    }

    /// The closed loop's right-hand side (or its product along `v`) at the loop state of `y`
    /// (and `v`) in settling coordinates, with the estimate rates 0; split across threads
    /// with `split`.
    fn eval(&self, t: f64, y: &[f64], v: Option<&[f64]>, split: bool, out: &mut [f64]) {
        let l = self.cl.layout();
        let at = l.estimates_offset();
        let (held, s) = (self.held(), self.settling.borrow());
        let (b, c) = held.rates();
        let est = at..at + c.len();
        let tau = t - s.since;
        let mut scratch = self.scratch.borrow_mut();
        let (state, direction, settled) = &mut *scratch;
        state.clear();
        state.extend_from_slice(y);
        settle_into(&y[est.clone()], Some(&s.rest), c, tau, settled);
        state[est.clone()].copy_from_slice(settled);
        let inbox = Inbox::Held {
            offset: b,
            decay: c,
            consensus: held.consensus(),
        };
        let direction = v.map(|v| {
            direction.clear();
            direction.extend_from_slice(v);
            settle_into(&v[est.clone()], None, c, tau, settled);
            direction[est.clone()].copy_from_slice(settled);
            &direction[..]
        });
        (self.cl).eval_inbox_into(t, state, direction, inbox, split, out);
        out[est].fill(0.0);
    }
}

/// The closed loop's block preconditioner for the plants, integral states and observers; the
/// estimate rows, at rest in settling coordinates, are the identity's.
pub(crate) struct SampledPreconditioner(BlockPreconditioner);

impl<G: Game, D: PlayerDynamics> Preconditioner<SampledLoop<'_, G, D>> for SampledPreconditioner {
    fn prepare(&mut self, system: &SampledLoop<'_, G, D>, t: f64, y: &[f64], refresh: bool) {
        self.0.prepare(system.cl, t, y, refresh);
    }

    fn apply(&mut self, system: &SampledLoop<'_, G, D>, c: f64, v: &mut [f64]) {
        self.0.apply_own(system.cl, c, v);
    }
}

impl<G: Game, D: PlayerDynamics> OdeSystem for SampledLoop<'_, G, D> {
    type Preconditioner = SampledPreconditioner;

    fn len(&self) -> usize {
        self.cl.layout().len()
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.eval(t, y, None, false, out);
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.eval(t, y, Some(v), false, out);
    }

    fn work(&self) -> usize {
        self.cl.work()
    }

    fn rhs_split_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.eval(t, y, None, true, out);
    }

    fn jvp_split_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.eval(t, y, Some(v), true, out);
    }

    fn preconditioner(&self) -> SampledPreconditioner {
        SampledPreconditioner(BlockPreconditioner::new(self.cl))
    }
}
