//! `[initial]`: the full initial state of the closed loop, the output law's observer included.

use super::ScenarioError;
use super::context::Ctx;
use super::draw;
use super::spec::*;
use crate::closed_loop::{self, DynClosedLoop, EstimatesStart};
use crate::graph::Player;

/// `initial.y` as rows of the law's own states, refused for a law that keeps none; and
/// `initial.estimates`, refused for a law that keeps no estimates, its default recorded in
/// `spec` for the others.
fn law_states(
    cx: &Ctx<'_>,
    spec: &mut InitialSpec,
    cl: &DynClosedLoop,
) -> Result<Option<Vec<f64>>, ScenarioError> {
    let l = cl.layout();
    let refuse =
        |key: &str, what: &str| Err(cx.err(key, format!("the law `{}` {what}", cl.law().name())));
    if l.full_information() && spec.estimates.is_some() {
        return refuse(
            "initial.estimates",
            "reads the true decisions and keeps no estimates to start",
        );
    }
    if !l.full_information() {
        spec.estimates.get_or_insert(EstimateStart::Zero); // recorded in the resolved file
    }
    match &spec.y {
        Some(_) if l.own() == 0 => refuse("initial.y", "keeps no states of its own to start"),
        Some(rows) => Ok(Some(cx.rows("initial.y", rows, l.players(), l.own())?)),
        None => Ok(None),
    }
}

/// The initial state; records the derivatives and integral states it used in `spec`.
pub(super) fn build_initial(
    cx: &Ctx<'_>,
    spec: &mut InitialSpec,
    cl: &DynClosedLoop,
) -> Result<Vec<f64>, ScenarioError> {
    let l = *cl.layout();
    let (n, m, order) = (l.players(), l.dim(), l.order());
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
    let y = law_states(cx, spec, cl)?;
    let start = cl
        .initial_state()
        .estimates(match spec.estimates.unwrap_or(EstimateStart::Zero) {
            EstimateStart::Zero => EstimatesStart::Zero,
            EstimateStart::True => EstimatesStart::True,
        })
        .observer(match spec.observer.unwrap_or(ObserverStart::Measured) {
            ObserverStart::Measured => closed_loop::ObserverStart::Measured,
            ObserverStart::Zero => closed_loop::ObserverStart::Zero,
        });
    // every length was checked above, with its key
    let lengths = |e: closed_loop::ClosedLoopError| cx.caused("initial", e);
    let mut start = start.decisions(&x).map_err(lengths)?;
    if let Some(y) = &y {
        start = start.integral(y).map_err(lengths)?;
    }
    for (lvl, d) in derivatives.iter().enumerate() {
        start = start.derivative(lvl + 1, d).map_err(lengths)?;
    }
    let state = start.build();
    spec.derivatives = Some(
        derivatives
            .iter()
            .map(|d| d.chunks(m).map(<[f64]>::to_vec).collect())
            .collect(),
    );
    if l.own() > 0 {
        let y: Vec<f64> = Player::all(n)
            .flat_map(|i| state[l.integral(i)].to_vec())
            .collect();
        spec.y = Some(y.chunks(l.own()).map(<[f64]>::to_vec).collect());
    }
    Ok(state)
}
