//! Vehicles of the paper's Example 1 (`tab.veh`), per axis of R^m:
//!
//! ṗ_i = v_i,  v̇_i = −(ρ A_i C_di / 2 m_i)·drag(v_i) − d_mi/m_i + u_i,
//!
//! i.e. eq. (sys) with n = 2 and f_i(p, v) = −c_i·drag(v) − d_mi/m_i, c_i = ρA_iC_di/(2m_i).
//! The printed `v_i²` is read componentwise; `drag = "signed"` (default) uses v·|v|, which
//! opposes the motion in both directions, `"paper"` uses v² exactly as printed. The mass,
//! area, drag coefficient and mechanical drag are the plant's unknowns w_i: the controller never
//! reads them.

use super::PlayerDynamics;
use crate::graph::Player;

/// How the drag term reads `v²`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum DragLaw {
    /// c·v·|v|: physical, opposes the motion.
    Signed,
    /// c·v², as printed in the paper.
    Paper,
}

/// One vehicle's parameters (`tab.veh`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleParams {
    /// m_i, kg (> 0).
    pub mass: f64,
    /// A_i, m² (≥ 0).
    pub area: f64,
    /// C_di (≥ 0).
    pub drag_coeff: f64,
    /// d_mi, N: constant mechanical drag force.
    pub mech_drag: f64,
}

/// Example 1's vehicles; see the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicles {
    /// c_i = ρ A_i C_di / (2 m_i).
    drag: Vec<f64>,
    /// d_mi / m_i.
    offset: Vec<f64>,
    law: DragLaw,
}

impl Vehicles {
    /// Vehicles with air density `air_density` (kg/m³). Requires positive masses and
    /// non-negative areas, drag coefficients and density; returns the 0-based index of the first
    /// bad vehicle otherwise.
    pub fn new(params: &[VehicleParams], air_density: f64, law: DragLaw) -> Result<Self, usize> {
        for (i, p) in params.iter().enumerate() {
            if !(p.mass > 0.0 && p.area >= 0.0 && p.drag_coeff >= 0.0 && air_density >= 0.0) {
                return Err(i);
            }
        }
        Ok(Vehicles {
            drag: params
                .iter()
                .map(|p| air_density * p.area * p.drag_coeff / (2.0 * p.mass))
                .collect(),
            offset: params.iter().map(|p| p.mech_drag / p.mass).collect(),
            law,
        })
    }

    /// The number of vehicles.
    pub fn len(&self) -> usize {
        self.drag.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.drag.is_empty()
    }
}

impl PlayerDynamics for Vehicles {
    fn order(&self) -> usize {
        2
    }

    fn drift_into(&self, player: Player, _t: f64, state: &[f64], out: &mut [f64]) {
        let m = out.len();
        let (c, d) = (self.drag[player.index()], self.offset[player.index()]);
        for (o, &v) in out.iter_mut().zip(&state[m..2 * m]) {
            let drag = match self.law {
                DragLaw::Signed => v * v.abs(),
                DragLaw::Paper => v * v,
            };
            *o = -c * drag - d;
        }
    }

    fn drift_jvp_into(
        &self,
        player: Player,
        _t: f64,
        state: &[f64],
        direction: &[f64],
        out: &mut [f64],
    ) {
        let m = out.len();
        let c = self.drag[player.index()];
        for ((o, &v), &dv) in out
            .iter_mut()
            .zip(&state[m..2 * m])
            .zip(&direction[m..2 * m])
        {
            let slope = match self.law {
                DragLaw::Signed => 2.0 * v.abs(),
                DragLaw::Paper => 2.0 * v,
            };
            *o = -c * slope * dv;
        }
    }

    fn kind(&self) -> &'static str {
        "vehicle"
    }

    /// l_x = 0; the drag c·v|v| (or c·v²) has slope 2c|v| ≤ 2·max_i c_i·V for speeds
    /// |v| ≤ V = `region`, per component, hence in the Euclidean norm too.
    fn lipschitz(&self, region: f64) -> Option<super::LipschitzBound> {
        let c = self.drag.iter().copied().fold(0.0, f64::max);
        Some(super::LipschitzBound {
            l_x: 0.0,
            l_derivatives: vec![2.0 * c * region],
            region: Some(region),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drift_and_its_derivative() {
        let p = VehicleParams {
            mass: 1800.0,
            area: 2.18,
            drag_coeff: 1.526,
            mech_drag: 6.412,
        };
        for law in [DragLaw::Signed, DragLaw::Paper] {
            let veh = Vehicles::new(&[p], 1.225, law).unwrap();
            let c = 1.225 * 2.18 * 1.526 / 3600.0;
            let state = [3.0, -1.0, -2.0, 0.5]; // p = (3, -1), v = (-2, 0.5)
            let mut f = [0.0; 2];
            veh.drift_into(Player::new(0), 0.0, &state, &mut f);
            let sign = if law == DragLaw::Signed { -1.0 } else { 1.0 };
            assert!((f[0] - (-c * 4.0 * sign - 6.412 / 1800.0)).abs() < 1e-15);
            // JVP against central differences
            let dir = [0.3, 0.1, 0.7, -0.2];
            let mut j = [0.0; 2];
            veh.drift_jvp_into(Player::new(0), 0.0, &state, &dir, &mut j);
            let h = 1e-6;
            let sp: Vec<f64> = state.iter().zip(&dir).map(|(s, d)| s + h * d).collect();
            let sm: Vec<f64> = state.iter().zip(&dir).map(|(s, d)| s - h * d).collect();
            let (mut fp, mut fm) = ([0.0; 2], [0.0; 2]);
            veh.drift_into(Player::new(0), 0.0, &sp, &mut fp);
            veh.drift_into(Player::new(0), 0.0, &sm, &mut fm);
            for k in 0..2 {
                assert!(((fp[k] - fm[k]) / (2.0 * h) - j[k]).abs() < 1e-9);
            }
        }
        assert_eq!(
            Vehicles::new(&[VehicleParams { mass: 0.0, ..p }], 1.0, DragLaw::Signed),
            Err(0)
        );
    }
}
