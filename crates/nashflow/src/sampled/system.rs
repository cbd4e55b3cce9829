//! The smooth system between two events of a hybrid run, and the sampling of a digital
//! controller at its events.
//!
//! The state keeps the closed loop's layout ([`StateLayout`]). With messages only, it is the
//! closed loop (csys)/(csys1) whose estimators read the held messages. With a digital
//! controller the plant flows under the held u_i, x_i^(n) = f_i + u_i; the controller's own
//! states (y_i, x̂^i and, for (o.al), the observer in ζ^(l) = z^(l)/(ε/μ)^l) are constant
//! between samples for `euler` and follow their ODE with the sampled inputs held for `exact`:
//! dy_i/dt of (s.algb) at the sampled x_i^(l) (or at z_i^(l)) and the sampled x_i, (s.algc)
//! on the held messages, and the observer on the sampled x_i.

use super::ControlMethod;
use super::post::HeldInbox;
use crate::closed_loop::{BlockPreconditioner, ClosedLoop, StateLayout};
use crate::dynamics::PlayerDynamics;
use crate::game::{Game, View};
use crate::graph::Player;
use crate::solve::{OdeSystem, Preconditioner};
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

/// What is hybrid about the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Mode {
    /// A continuous controller reading held messages.
    Messages,
    /// A digital controller.
    Digital(ControlMethod),
}

/// The discrete part of the hybrid state: what the events set and the flow reads.
#[derive(Debug)]
pub(crate) struct Held {
    /// The messages each receiver holds.
    pub inbox: HeldInbox,
    /// The messages as a digital controller read them at its last sample (what arrives
    /// between samples is read at the next one).
    pub read: HeldInbox,
    /// u_i as the controllers hold them (N·m; digital controller).
    pub input: Vec<f64>,
    /// The plant block as sampled at the last controller sample (N·n·m): all of it is read
    /// by (s.al), only the decisions by (o.al).
    pub measured: Vec<f64>,
}

/// What a digital controller read at its last sample.
#[derive(Clone, Copy)]
struct Sampled<'h> {
    inbox: &'h HeldInbox,
    measured: &'h [f64],
}

/// The hybrid closed loop between events.
pub(crate) struct SampledLoop<'a, G, D> {
    cl: &'a ClosedLoop<G, D>,
    mode: Mode,
    held: RwLock<Held>,
}

impl<'a, G: Game, D: PlayerDynamics> SampledLoop<'a, G, D> {
    /// The hybrid loop of `cl` from `state` (every receiver holding the initial messages).
    pub fn new(cl: &'a ClosedLoop<G, D>, mode: Mode, state: &[f64]) -> Self {
        let l = cl.layout();
        let inbox = HeldInbox::new(cl.graph(), l, state, cl.law().gains().alpha3);
        let held = Held {
            read: inbox.clone(),
            inbox,
            input: vec![0.0; l.players() * l.dim()],
            measured: state[..l.integral_offset()].to_vec(),
        };
        SampledLoop {
            cl,
            mode,
            held: RwLock::new(held),
        }
    }

    /// The held part, to read.
    pub fn held(&self) -> RwLockReadGuard<'_, Held> {
        self.held.read().unwrap_or_else(|e| e.into_inner())
    }

    /// The held part, to change at an event (between integrator steps).
    pub fn held_mut(&self) -> RwLockWriteGuard<'_, Held> {
        self.held.write().unwrap_or_else(|e| e.into_inner())
    }

    /// The controller's part of the state: y, x̂ and the observer (after the plants).
    pub fn controller_range(&self) -> std::ops::Range<usize> {
        let l = self.cl.layout();
        l.integral_offset()..l.len()
    }

    /// A digital controller's sample: the plants measured, u_i computed from the
    /// controller's states in `state` and held, and the controller's rates at the sampled
    /// values written into `rate` (the controller part of the state, for `euler`).
    pub fn sample(&self, state: &[f64], rate: &mut [f64]) {
        let mut guard = self.held_mut();
        let held = &mut *guard;
        let l = self.cl.layout();
        let output_law = self.cl.observer().is_some();
        let plants = l.integral_offset();
        if output_law {
            for i in Player::all(l.players()) {
                held.measured[l.decision(i)].copy_from_slice(&state[l.decision(i)]);
            }
        } else {
            held.measured.copy_from_slice(&state[..plants]);
        }
        held.read.copy_messages(&held.inbox);
        let (y, est, obs) = split_controller(l, rate);
        let m = l.dim();
        for (i, u) in Player::all(l.players()).zip(held.input.chunks_exact_mut(m)) {
            u.fill(0.0);
            let sampled = Sampled {
                inbox: &held.read,
                measured: &held.measured,
            };
            self.controller_rates(
                i,
                state,
                None,
                sampled,
                (&mut *y, &mut *est, &mut *obs),
                Some(u),
            );
        }
    }

    /// The rates of player i's controller states at `state` (or their JVP along
    /// `direction`), with the sampled inputs and messages of `held`, into its slices of
    /// `out` (y, x̂ and observer parts of the controller's rate); with `input`, u_i too.
    #[allow(clippy::too_many_arguments)]
    fn controller_rates(
        &self,
        i: Player,
        state: &[f64],
        direction: Option<&[f64]>,
        held: Sampled<'_>,
        out: (&mut [f64], &mut [f64], &mut [f64]),
        input: Option<&mut [f64]>,
    ) {
        let cl = self.cl;
        let l = cl.layout();
        let (n, m, players) = (l.order(), l.dim(), l.players());
        let src = direction.unwrap_or(state);
        let (y_out, est_out, obs_out) = out;
        let ydot = &mut y_out[i.index() * m..(i.index() + 1) * m];
        let zeros = &held.inbox.zeros()[..m];
        let decision = &held.measured[l.decision(i)];
        let view = View::new(i, decision, &state[l.estimates(i)]);
        match direction {
            None => cl.game().gradient_into(&view, ydot),
            Some(d) => {
                let dview = View::new(i, zeros, &d[l.estimates(i)]);
                cl.game().gradient_jvp_into(&view, &dview, ydot);
            }
        }
        let base = l.plant(i).start;
        let obs = l.observer(i);
        let observer = cl.observer();
        let sampled = |lvl: usize, c: usize| match (observer, direction) {
            (Some(o), _) => o.scale(lvl) * src[obs.start + lvl * m + c],
            (None, None) => held.measured[base + lvl * m + c],
            (None, Some(_)) => 0.0,
        };
        match input {
            Some(u) => cl.law().apply(sampled, &src[l.integral(i)], ydot, u),
            None => cl.law().integral_rate(sampled, ydot),
        }
        let nm = players * m;
        cl.estimator_into(
            i,
            src,
            held.inbox.inbox(),
            direction.is_some(),
            &mut est_out[i.index() * nm..(i.index() + 1) * nm],
        );
        if let Some(o) = observer {
            let x = if direction.is_some() { zeros } else { decision };
            let at = obs.start - l.observer_offset();
            o.scaled_rhs_into(&src[obs.clone()], x, &mut obs_out[at..at + n * m]);
        }
    }

    /// The flow of a digital controller's loop (or its JVP along `direction`).
    fn digital(&self, t: f64, state: &[f64], direction: Option<&[f64]>, out: &mut [f64]) {
        let held = self.held();
        let cl = self.cl;
        let l = cl.layout();
        let m = l.dim();
        let (plants_out, controller_out) = out.split_at_mut(l.integral_offset());
        for i in Player::all(l.players()) {
            let plant = l.plant(i);
            let chain_end = plant.end - m;
            let src = direction.unwrap_or(state);
            plants_out[plant.start..chain_end].copy_from_slice(&src[plant.start + m..plant.end]);
            let accel = &mut plants_out[chain_end..plant.end];
            match direction {
                None => {
                    cl.dynamics().drift_into(i, t, &state[plant.clone()], accel);
                    let u = &held.input[i.index() * m..(i.index() + 1) * m];
                    accel.iter_mut().zip(u).for_each(|(a, u)| *a += u);
                }
                Some(d) => {
                    cl.dynamics().drift_jvp_into(
                        i,
                        t,
                        &state[plant.clone()],
                        &d[plant.clone()],
                        accel,
                    );
                }
            }
        }
        if self.mode == Mode::Digital(ControlMethod::Exact) {
            let (y, est, obs) = split_controller(l, controller_out);
            let sampled = Sampled {
                inbox: &held.read,
                measured: &held.measured,
            };
            for i in Player::all(l.players()) {
                let out = (&mut *y, &mut *est, &mut *obs);
                self.controller_rates(i, state, direction, sampled, out, None);
            }
        } else {
            controller_out.fill(0.0);
        }
    }
}

/// The controller part of a state-sized vector split into its y, x̂ and observer parts.
fn split_controller<'v>(
    l: &StateLayout,
    controller: &'v mut [f64],
) -> (&'v mut [f64], &'v mut [f64], &'v mut [f64]) {
    let (y, rest) = controller.split_at_mut(l.estimates_offset() - l.integral_offset());
    let (est, obs) = rest.split_at_mut(l.observer_offset() - l.estimates_offset());
    (y, est, obs)
}

/// The closed loop's block preconditioner with messages only (the estimators' coupling it
/// models is held constant between events, so it is an approximation there, as everywhere);
/// none for a digital controller.
pub(crate) struct SampledPreconditioner(Option<BlockPreconditioner>);

impl<G: Game, D: PlayerDynamics> Preconditioner<SampledLoop<'_, G, D>> for SampledPreconditioner {
    fn prepare(&mut self, system: &SampledLoop<'_, G, D>, t: f64, y: &[f64], refresh: bool) {
        if let Some(p) = &mut self.0 {
            p.prepare(system.cl, t, y, refresh);
        }
    }

    fn apply(&mut self, system: &SampledLoop<'_, G, D>, c: f64, v: &mut [f64]) {
        if let Some(p) = &mut self.0 {
            p.apply(system.cl, c, v);
        }
    }
}

impl<G: Game, D: PlayerDynamics> OdeSystem for SampledLoop<'_, G, D> {
    type Preconditioner = SampledPreconditioner;

    fn len(&self) -> usize {
        self.cl.layout().len()
    }

    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        match self.mode {
            Mode::Messages => self.cl.rhs_inbox_into(t, y, self.held().inbox.inbox(), out),
            Mode::Digital(_) => self.digital(t, y, None, out),
        }
    }

    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        match self.mode {
            Mode::Messages => {
                self.cl
                    .jvp_inbox_into(t, y, v, self.held().inbox.inbox(), out);
            }
            Mode::Digital(_) => self.digital(t, y, Some(v), out),
        }
    }

    fn preconditioner(&self) -> SampledPreconditioner {
        SampledPreconditioner(
            (self.mode == Mode::Messages).then(|| BlockPreconditioner::new(self.cl)),
        )
    }
}
