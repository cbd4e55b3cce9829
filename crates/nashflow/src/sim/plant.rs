//! One player's plant on its own, driven from outside: the chain
//! x_i^(n) = f_i(x_i, …, x_i^(n−1), w_i) + u_i of the paper's dynamics, with u_i held over
//! each period a digital controller sets, and what that controller may measure of it (x_i, …,
//! x_i^(n−1) under the state law (s.al), x_i alone under the output law (o.al)).
//!
//! This is the plant of [`super::DigitalPlayer`] taken out of it: what a separate plant
//! process runs when an agent's plant is external (crate `nashflow-agent`, module `plant`).

use super::digital::{Carried, PlantFlow, PlantRates, Span};
use super::outcome::StopReason;
use crate::closed_loop::ClosedLoop;
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::Player;
use crate::solve::{SolverConfig, SolverStats};
use std::sync::atomic::AtomicBool;

/// Player i's plant, integrated period by period under a held input.
///
/// # Examples
///
/// ```
/// use nashflow::prelude::*;
/// use nashflow::sim::PlantSim;
/// use nashflow::solve::SolverConfig;
/// use std::sync::atomic::AtomicBool;
///
/// // a double integrator x'' = u from rest under u = 2 for one second: x(1) = 1
/// let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)])?;
/// let game = MarketGame::new(
///     MarketCosts { a: vec![0.0; 2], b: vec![1.0, 2.0], c: vec![1.0, 1.0] },
///     MarketPrice { p0: 10.0, p1: 0.1 },
///     1,
/// )?;
/// let law = StateLaw::new(Gains::new(2.0, 1.0, 5.0, 2.0), HurwitzPolynomial::binomial(1, 1.0))?;
/// let cl = ClosedLoop::new(graph, game, nashflow::dynamics::Integrator::new(2)?, law)?;
/// let y0 = cl.initial_state().decisions(&[0.0, 0.0])?.build();
/// let solver = SolverConfig::default();
/// let mut plant = PlantSim::new(&cl, Player::new(0), &solver, &y0);
/// plant.advance(0.0, 1.0, &[2.0], &AtomicBool::new(false), 1e10).map_err(|s| s.to_string())?;
/// assert!((plant.state()[0] - 1.0).abs() < 1e-6);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct PlantSim<'a, D> {
    dynamics: &'a D,
    player: Player,
    dim: usize,
    /// What the controller measures: m values under (o.al), n·m under (s.al).
    measured: usize,
    /// x_i, …, x_i^(n−1) and their integration.
    carried: Carried,
}

impl<'a, D: PlayerDynamics> PlantSim<'a, D> {
    /// Player `player`'s plant in `cl`, from its part of the closed-loop state `initial`,
    /// integrated with `solver` (a per-state `atol` is taken at the plant's entries).
    pub fn new<G: Game>(
        cl: &'a ClosedLoop<G, D>,
        player: Player,
        solver: &SolverConfig,
        initial: &[f64],
    ) -> Self {
        let layout = cl.layout();
        let range = layout.plant(player);
        let mut solver = solver.clone();
        if solver.atol.len() > 1 {
            solver.atol = solver.atol[range.clone()].to_vec();
        }
        let state = initial[range].to_vec();
        PlantSim {
            dynamics: cl.dynamics(),
            player,
            dim: layout.dim(),
            measured: if cl.observer().is_some() {
                layout.dim()
            } else {
                state.len()
            },
            carried: Carried::new(state, solver),
        }
    }

    /// x_i, …, x_i^(n−1) now.
    pub fn state(&self) -> &[f64] {
        &self.carried.state
    }

    /// What the controller measures now: x_i alone under (o.al), the whole chain under
    /// (s.al).
    pub fn measurement(&self) -> &[f64] {
        &self.carried.state[..self.measured]
    }

    /// The counters of every period's integration so far.
    pub fn stats(&self) -> SolverStats {
        self.carried.stats
    }

    /// Flows from `t0` to `t1` under the held input `input` (m values).
    ///
    /// # Errors
    /// Why the period could not be completed (interrupted by `stop`, a non-finite state, a
    /// norm beyond `bound`, the integrator's failure); the state is then the period's start.
    pub fn advance(
        &mut self,
        t0: f64,
        t1: f64,
        input: &[f64],
        stop: &AtomicBool,
        bound: f64,
    ) -> Result<(), StopReason> {
        let flow = PlantFlow {
            rates: PlantRates {
                dynamics: self.dynamics,
                player: self.player,
                dim: self.dim,
                input,
            },
            t0,
            len: self.carried.state.len(),
        };
        let span = Span {
            t0,
            t1,
            grid: &[],
            stop,
            bound,
        };
        let block = |_| "plant".to_owned();
        self.carried.integrate(&flow, span, block, |_, _| {})
    }
}
