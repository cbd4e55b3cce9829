//! `[initial]`: the full initial state of the closed loop, the output law's observer included.

use super::ScenarioError;
use super::context::Ctx;
use super::draw;
use super::spec::*;
use crate::closed_loop::DynClosedLoop;
use crate::graph::Player;

pub(super) fn build_initial(
    cx: &Ctx<'_>,
    spec: &mut InitialSpec,
    cl: &DynClosedLoop,
) -> Result<Vec<f64>, ScenarioError> {
    let l = *cl.layout();
    let (n, m, order) = (l.players(), l.dim(), l.order());
    let mut state = vec![0.0; l.len()];
    draw::rows(cx.file, "initial.x", &mut spec.x, n, m)?;
    let Rows::Table(rows) = &spec.x else {
        unreachable!("draw::rows lists the values")
    };
    let x = cx.rows("initial.x", rows, n, m)?;
    let derivatives = match &spec.derivatives {
        Some(d) => {
            if d.len() != order - 1 {
                return Err(cx.err(
                    "initial.derivatives",
                    format!("has {} blocks, expected order − 1 = {} (x^(1)..x^(n−1), each N rows of m values)", d.len(), order - 1),
                ));
            }
            d.iter()
                .enumerate()
                .map(|(k, rows)| cx.rows(&format!("initial.derivatives[{}]", k + 1), rows, n, m))
                .collect::<Result<Vec<_>, _>>()?
        }
        None => vec![vec![0.0; n * m]; order - 1],
    };
    let y = match &spec.y {
        Some(rows) => cx.rows("initial.y", rows, n, m)?,
        None => vec![0.0; n * m],
    };
    let estimates = spec.estimates.unwrap_or(EstimateStart::Zero);
    let observer_start = cl
        .observer()
        .map(|_| spec.observer.unwrap_or(ObserverStart::Measured));
    for i in Player::all(n) {
        let own = i.index() * m..(i.index() + 1) * m;
        state[l.decision(i)].copy_from_slice(&x[own.clone()]);
        for (lvl, d) in derivatives.iter().enumerate() {
            state[l.derivative(i, lvl + 1)].copy_from_slice(&d[own.clone()]);
        }
        state[l.integral(i)].copy_from_slice(&y[own]);
        if estimates == EstimateStart::True {
            state[l.estimates(i)].copy_from_slice(&x);
        }
        if let (Some(obs), Some(start)) = (cl.observer(), observer_start) {
            // ẽ^(l) = (z^(l) − x^(l))/r^l with z(0) = x(0) (measured) or 0, z^(l)(0) = 0
            let block = l.observer(i);
            for lvl in 0..order {
                for c in 0..m {
                    let x_l = state[l.derivative(i, lvl).start + c];
                    let z_l = if lvl == 0 && start == ObserverStart::Measured {
                        x_l
                    } else {
                        0.0
                    };
                    state[block.start + lvl * m + c] = obs.scaled_error(lvl, z_l, x_l);
                }
            }
        }
    }
    spec.derivatives = Some(
        derivatives
            .iter()
            .map(|d| d.chunks(m).map(<[f64]>::to_vec).collect())
            .collect(),
    );
    spec.y = Some(y.chunks(m).map(<[f64]>::to_vec).collect());
    Ok(state)
}
