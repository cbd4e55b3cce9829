//! The chain of integrators x_i^(n) = u_i (f_i ≡ 0), e.g. the turbine generators of the paper's
//! Example 2 with fixed valve positions, P_i^(4) = u_i.

use super::{DynamicsError, PlayerDynamics};
use crate::graph::Player;

/// n-th order integrators, x_i^(n) = u_i, for every player.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Integrator {
    order: usize,
}

impl Integrator {
    /// Integrators of order `order`.
    ///
    /// # Errors
    /// [`DynamicsError::ZeroOrder`] when `order` is 0.
    pub fn new(order: usize) -> Result<Self, DynamicsError> {
        if order == 0 {
            return Err(DynamicsError::ZeroOrder);
        }
        Ok(Integrator { order })
    }
}

impl PlayerDynamics for Integrator {
    fn order(&self) -> usize {
        self.order
    }

    fn drift_into(&self, _player: Player, _t: f64, _state: &[f64], out: &mut [f64]) {
        out.fill(0.0);
    }

    fn drift_jvp_into(&self, _: Player, _: f64, _: &[f64], _: &[f64], out: &mut [f64]) {
        out.fill(0.0);
    }

    fn kind(&self) -> &'static str {
        "integrator"
    }

    fn lipschitz(&self, _region: f64) -> Option<super::LipschitzBound> {
        Some(super::LipschitzBound {
            l_x: 0.0,
            l_derivatives: vec![0.0; self.order - 1],
            region: None,
        })
    }
}
