//! Player dynamics, eq. (sys): x_i^(n) = f_i(x_i, x_i^(1), …, x_i^(n−1), w_i) + u_i.
//!
//! A [`PlayerDynamics`] is the *plant*: it owns the unknown parameters w_i, which the
//! controller never reads (the closed loop hands the controller only measured states).
//! A player's physical state is laid out as n blocks of m values: x_i, x_i^(1), …, x_i^(n−1).

mod expr;
mod integrator;
mod vehicle;

pub use expr::ExprDynamics;
pub use integrator::Integrator;
pub use vehicle::{DragLaw, VehicleParams, Vehicles};

use crate::graph::Player;

/// Parameters of built-in dynamics that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// Order 0: the law needs n ≥ 1.
    #[error("the order must be ≥ 1")]
    ZeroOrder,
}

/// The physical dynamics of every player, eq. (sys).
pub trait PlayerDynamics: Send + Sync {
    /// The order n ≥ 1.
    fn order(&self) -> usize;

    /// The drift f_i(x_i, …, x_i^(n−1), w_i) at time `t`, written into `out` (m values).
    /// `state` holds n·m values: x_i, x_i^(1), …, x_i^(n−1).
    fn drift_into(&self, player: Player, t: f64, state: &[f64], out: &mut [f64]);

    /// The directional derivative of the drift at `state` along `direction` (both n·m values),
    /// written into `out` (m values).
    fn drift_jvp_into(
        &self,
        player: Player,
        t: f64,
        state: &[f64],
        direction: &[f64],
        out: &mut [f64],
    );

    /// A short name for reports, e.g. `"integrator"` (default `"custom"`).
    fn kind(&self) -> &'static str {
        "custom"
    }

    /// The constants of Assumption 2 (`ass.non`) for every player at once: exact when the
    /// drift is globally Lipschitz, else a bound valid where every component of the
    /// derivatives x_i^(1), …, x_i^(n−1) is at most `region` in magnitude (l_x must then hold
    /// for every x_i); `None` when unknown (the default).
    fn lipschitz(&self, region: f64) -> Option<LipschitzBound> {
        let _ = region;
        None
    }
}

/// Lipschitz-like constants of Assumption 2: ‖f(x, …) − f(x̌, …)‖ ≤ l_x‖x − x̌‖ + Σ_l l_{x^(l)}‖x^(l) − x̌^(l)‖.
#[derive(Clone, Debug, PartialEq)]
pub struct LipschitzBound {
    /// l_x.
    pub l_x: f64,
    /// l_{x^(1)}, …, l_{x^(n−1)}.
    pub l_derivatives: Vec<f64>,
    /// `None` when global; else the bound on the |x^(l)| components, l = 1..n−1, the
    /// constants hold within.
    pub region: Option<f64>,
}

/// `PlayerDynamics` for references and smart pointers (`&D`, `Box<dyn …>`, `Arc<dyn …>`), forwarding every method.
macro_rules! forward_dynamics {
    ($pointer:ty) => {
        impl<D: PlayerDynamics + ?Sized> PlayerDynamics for $pointer {
            fn order(&self) -> usize {
                (**self).order()
            }
            fn drift_into(&self, player: Player, t: f64, state: &[f64], out: &mut [f64]) {
                (**self).drift_into(player, t, state, out)
            }
            fn drift_jvp_into(
                &self,
                player: Player,
                t: f64,
                state: &[f64],
                direction: &[f64],
                out: &mut [f64],
            ) {
                (**self).drift_jvp_into(player, t, state, direction, out)
            }
            fn kind(&self) -> &'static str {
                (**self).kind()
            }
            fn lipschitz(&self, region: f64) -> Option<LipschitzBound> {
                (**self).lipschitz(region)
            }
        }
    };
}

forward_dynamics!(Box<D>);
forward_dynamics!(std::sync::Arc<D>);
forward_dynamics!(&D);
