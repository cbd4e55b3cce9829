//! Dynamics written as formulas (`[dynamics] kind = "expr"`): the drift f_i, one formula per
//! component, compiled once (see [`crate::expr`]); its directional derivative by forward-mode
//! automatic differentiation (`Dual64`). The unknowns w_i are parameters of the plant: the
//! controller never reads them.

use super::PlayerDynamics;
use crate::expr::{Env, Frame, MAX_SUMS, Node, ParamValue};
use crate::graph::Player;
use num_dual::Dual64;

/// Dynamics x^(n) = f(x, …, x^(n−1), t) + u with compiled drift formulas.
#[derive(Debug, Clone, PartialEq)]
pub struct ExprDynamics {
    order: usize,
    players: usize,
    /// One formula per component.
    drift: Vec<Node>,
    params: Vec<ParamValue>,
}

impl ExprDynamics {
    /// Order-`order` dynamics for `players` players with one drift formula per component.
    pub fn new(order: usize, players: usize, drift: Vec<Node>, params: Vec<ParamValue>) -> Self {
        ExprDynamics {
            order,
            players,
            drift,
            params,
        }
    }
}

struct States<'a, D> {
    state: &'a [f64],
    direction: Option<&'a [f64]>,
    m: usize,
    t: f64,
    _d: std::marker::PhantomData<D>,
}

impl Env<f64> for States<'_, f64> {
    fn decision(&self, _: usize, _: usize) -> f64 {
        f64::NAN
    }
    fn state(&self, level: usize, k: usize) -> f64 {
        self.state[level * self.m + k]
    }
    fn time(&self) -> f64 {
        self.t
    }
}

impl Env<Dual64> for States<'_, Dual64> {
    fn decision(&self, _: usize, _: usize) -> Dual64 {
        Dual64::from(f64::NAN)
    }
    fn state(&self, level: usize, k: usize) -> Dual64 {
        let i = level * self.m + k;
        Dual64::new(self.state[i], self.direction.map_or(0.0, |d| d[i]))
    }
    fn time(&self) -> Dual64 {
        Dual64::from(self.t)
    }
}

impl PlayerDynamics for ExprDynamics {
    fn order(&self) -> usize {
        self.order
    }

    fn drift_into(&self, player: Player, t: f64, state: &[f64], out: &mut [f64]) {
        let frame = Frame {
            owner: player.index(),
            players: self.players,
            params: &self.params,
        };
        let env = States::<f64> {
            state,
            direction: None,
            m: out.len(),
            t,
            _d: std::marker::PhantomData,
        };
        for (o, f) in out.iter_mut().zip(&self.drift) {
            *o = f.eval(&env, &frame, &mut [0; MAX_SUMS]);
        }
    }

    fn drift_jvp_into(
        &self,
        player: Player,
        t: f64,
        state: &[f64],
        direction: &[f64],
        out: &mut [f64],
    ) {
        let frame = Frame {
            owner: player.index(),
            players: self.players,
            params: &self.params,
        };
        let env = States::<Dual64> {
            state,
            direction: Some(direction),
            m: out.len(),
            t,
            _d: std::marker::PhantomData,
        };
        for (o, f) in out.iter_mut().zip(&self.drift) {
            *o = f.eval(&env, &frame, &mut [0; MAX_SUMS]).eps;
        }
    }

    fn kind(&self) -> &'static str {
        "expr"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expr::compile::{Context, compile};

    #[test]
    fn drift_jvp_matches_finite_differences() {
        let ctx = Context::Drift {
            players: 2,
            dim: 2,
            order: 3,
        };
        let names = vec!["w".to_string()];
        let drift = [
            "-sin(x[1]) + w*x1[2] - x2[1]^3 + t",
            "x[2]*x1[1] - exp(-x2[2]^2)",
        ]
        .iter()
        .map(|f| compile(f, &ctx, &names).unwrap())
        .collect();
        let d = ExprDynamics::new(3, 2, drift, vec![ParamValue::PerPlayer(vec![0.1, -0.4])]);
        let state = [0.3, -1.2, 0.7, 0.2, -0.5, 1.1];
        let dir = [1.0, -0.5, 0.25, 2.0, -1.0, 0.3];
        let (mut j, mut fp, mut fm) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let p = Player::new(1);
        d.drift_jvp_into(p, 0.4, &state, &dir, &mut j);
        let h = 1e-6;
        let sp: Vec<f64> = state.iter().zip(&dir).map(|(s, d)| s + h * d).collect();
        let sm: Vec<f64> = state.iter().zip(&dir).map(|(s, d)| s - h * d).collect();
        d.drift_into(p, 0.4, &sp, &mut fp);
        d.drift_into(p, 0.4, &sm, &mut fm);
        for k in 0..2 {
            let fd = (fp[k] - fm[k]) / (2.0 * h);
            assert!(
                (fd - j[k]).abs() < 1e-7 * (1.0 + fd.abs()),
                "component {k}: {fd} vs {}",
                j[k]
            );
        }
        // the unknown resolves to the owning player: w = −0.4 for player 2
        let mut f = [0.0; 2];
        d.drift_into(p, 0.0, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0], &mut f);
        assert!((f[0] - (-0.4)).abs() < 1e-15);
    }
}
