//! The initial state of the closed loop, built from what a user states: decisions x_i(0),
//! derivatives x_i^(l)(0), integral states y_i(0), the estimates' start, and for the
//! output-based law (o.al) the observer's start (written in the scaled error coordinates
//! ẽ^(l) = (z^(l) − x^(l))/(ε/μ)^l that the closed loop integrates).

use super::{ClosedLoop, ClosedLoopError};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;

/// How the estimates x̂ start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EstimatesStart {
    /// x̂(0) = 0 (the default).
    #[default]
    Zero,
    /// x̂(0) = 1_N ⊗ x(0): every player knows the others' start.
    True,
}

/// How the observer of the output-based law starts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ObserverStart {
    /// z(0) = x(0), z^(l)(0) = 0 (the default: what an engineer does).
    #[default]
    Measured,
    /// z^(l)(0) = 0 for every l (the observer peaks).
    Zero,
}

/// A builder of the closed loop's initial state; everything not given is zero.
///
/// # Examples
///
/// ```
/// use nashflow::prelude::*;
///
/// let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)])?;
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
///     MarketPrice { p0: 10.0, p1: 0.1 },
///     1,
/// )?;
/// let law = StateLaw::new(Gains::new(1.0, 1.0, 1.0, 1.0), HurwitzPolynomial::binomial(1, 1.0))?;
/// let cl = ClosedLoop::new(graph, game, Integrator::new(2)?, law)?;
/// let y0 = cl.initial_state().decisions(&[3.0, 4.0])?.build();
/// assert_eq!(y0[cl.layout().decision(Player::new(1))], [4.0]);
/// assert_eq!(y0.len(), cl.layout().len());
/// # Ok::<(), nashflow::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct InitialState<'a, G, D> {
    closed_loop: &'a ClosedLoop<G, D>,
    decisions: Vec<f64>,
    derivatives: Vec<Vec<f64>>,
    integral: Option<Vec<f64>>,
    estimates: EstimatesStart,
    observer: ObserverStart,
}

impl<G: Game, D: PlayerDynamics> ClosedLoop<G, D> {
    /// A builder of this closed loop's initial state.
    pub fn initial_state(&self) -> InitialState<'_, G, D> {
        let l = self.layout();
        let nm = l.players() * l.dim();
        InitialState {
            closed_loop: self,
            decisions: vec![0.0; nm],
            derivatives: vec![vec![0.0; nm]; l.order() - 1],
            integral: None,
            estimates: EstimatesStart::default(),
            observer: ObserverStart::default(),
        }
    }
}

/// `values` must have N·m entries.
fn profile(
    values: &[f64],
    expected: usize,
    what: &'static str,
) -> Result<Vec<f64>, ClosedLoopError> {
    if values.len() != expected {
        return Err(ClosedLoopError::InitialLength {
            what,
            found: values.len(),
            expected,
        });
    }
    Ok(values.to_vec())
}

impl<G: Game, D: PlayerDynamics> InitialState<'_, G, D> {
    fn nm(&self) -> usize {
        self.decisions.len()
    }

    /// x(0), N·m values in player order.
    ///
    /// # Errors
    /// [`ClosedLoopError::InitialLength`] when not N·m values.
    pub fn decisions(mut self, x: &[f64]) -> Result<Self, ClosedLoopError> {
        self.decisions = profile(x, self.nm(), "decisions")?;
        Ok(self)
    }

    /// x^(`level`)(0) for 1 ≤ level ≤ n − 1, N·m values.
    ///
    /// # Errors
    /// [`ClosedLoopError::InitialLength`] when not N·m values or no such level.
    pub fn derivative(mut self, level: usize, x: &[f64]) -> Result<Self, ClosedLoopError> {
        let nm = self.nm();
        let slot = level
            .checked_sub(1)
            .and_then(|k| self.derivatives.get_mut(k))
            .ok_or(ClosedLoopError::InitialLength {
                what: "derivative levels",
                found: level,
                expected: nm,
            })?;
        *slot = profile(x, nm, "derivative")?;
        Ok(self)
    }

    /// The law's own states at 0, player by player: y(0), N·m values, for (s.al). By default
    /// 0, except a virtual decision r_i ([`StateLayout::announced`](super::StateLayout::announced)),
    /// which starts at x_i(0).
    ///
    /// # Errors
    /// [`ClosedLoopError::InitialLength`] when not N × the law's own states.
    pub fn integral(mut self, y: &[f64]) -> Result<Self, ClosedLoopError> {
        let l = self.closed_loop.layout();
        self.integral = Some(profile(y, l.players() * l.own(), "integral states")?);
        Ok(self)
    }

    /// How the estimates start (default [`EstimatesStart::Zero`]).
    pub fn estimates(mut self, start: EstimatesStart) -> Self {
        self.estimates = start;
        self
    }

    /// How the observer starts (default [`ObserverStart::Measured`]; ignored by the state law).
    pub fn observer(mut self, start: ObserverStart) -> Self {
        self.observer = start;
        self
    }

    /// The full state.
    pub fn build(&self) -> Vec<f64> {
        let cl = self.closed_loop;
        let l = *cl.layout();
        let (n, m, order) = (l.players(), l.dim(), l.order());
        let mut state = vec![0.0; l.len()];
        for i in Player::all(n) {
            let own = i.index() * m..(i.index() + 1) * m;
            state[l.decision(i)].copy_from_slice(&self.decisions[own.clone()]);
            for (lvl, d) in self.derivatives.iter().enumerate() {
                state[l.derivative(i, lvl + 1)].copy_from_slice(&d[own.clone()]);
            }
            let integral = i.index() * l.own()..(i.index() + 1) * l.own();
            match &self.integral {
                Some(y) => state[l.integral(i)].copy_from_slice(&y[integral]),
                None if l.announces_own() => {
                    state[l.announced(i)].copy_from_slice(&self.decisions[own.clone()]);
                }
                None => {}
            }
            if self.estimates == EstimatesStart::True && !l.full_information() {
                state[l.estimates(i)].copy_from_slice(&self.decisions);
            }
            let Some(obs) = cl.observer() else { continue };
            // ẽ^(l) = (z^(l) − x^(l))/r^l with z(0) = x(0) (measured) or 0, z^(l)(0) = 0
            let block = l.observer(i);
            for lvl in 0..order {
                for c in 0..m {
                    let x_l = state[l.derivative(i, lvl).start + c];
                    let measured = lvl == 0 && self.observer == ObserverStart::Measured;
                    let z_l = if measured { x_l } else { 0.0 };
                    state[block.start + lvl * m + c] = obs.scaled_error(lvl, z_l, x_l);
                }
            }
        }
        state
    }
}
