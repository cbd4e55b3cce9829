//! `[game]`: the built-in games and formula games, sized against the graph.

use super::ScenarioError;
use super::context::Ctx;
use super::draw;
use super::formulas;
use super::spec::*;
use crate::game::{self, Game};

/// The decision dimension the game section declares (1 where it says nothing or something
/// out of range), for sizing the drift's formulas when the game itself fails to build.
pub(super) fn declared_dim(spec: &GameSpec) -> usize {
    let dim = match spec {
        GameSpec::Market { dim, .. }
        | GameSpec::Expr { dim, .. }
        | GameSpec::Formation { dim, .. } => *dim,
        GameSpec::Quadratic { dim, .. } => Some(*dim),
    };
    dim.unwrap_or(1).clamp(1, 1024) as usize
}

pub(super) fn build_game(
    cx: &Ctx<'_>,
    spec: &mut GameSpec,
    n: usize,
    source: Option<&Source>,
) -> Result<Box<dyn Game>, ScenarioError> {
    let players = match spec {
        GameSpec::Market { players, .. }
        | GameSpec::Quadratic { players, .. }
        | GameSpec::Formation { players, .. }
        | GameSpec::Expr { players, .. } => *players,
    };
    if players != n as i64 {
        return Err(cx.err(
            "game.players",
            format!("is {players} but graph.nodes is {n}"),
        ));
    }
    Ok(match spec {
        GameSpec::Market {
            dim, cost, price, ..
        } => market(cx, *dim, cost, price, n)?,
        GameSpec::Quadratic { dim, q_mat, q, .. } => {
            let m = cx.count("game.dim", *dim, 1, 1024)?;
            if q_mat.len() != n {
                return Err(cx.err(
                    "game.Q",
                    format!(
                        "has {} matrices, expected {n} (one per player)",
                        q_mat.len()
                    ),
                ));
            }
            Box::new(game::QuadraticGame::new(m, q_mat, q).map_err(|e| game_err(cx, e))?)
        }
        GameSpec::Expr {
            dim,
            params,
            cost,
            costs,
            ..
        } => {
            let m = cx.count("game.dim", dim.unwrap_or(1), 1, 1024)?;
            let origin = formulas::Origin {
                file: cx.file,
                source,
                players: n,
                dim: m,
            };
            formulas::expr_game(&origin, params.as_ref(), cost.as_ref(), costs.as_ref())?
        }
        GameSpec::Formation { dim, offsets, .. } => formation(cx, *dim, offsets, n)?,
    })
}

/// A game's own error, put on the key it names.
fn game_err(cx: &Ctx<'_>, e: game::GameError) -> ScenarioError {
    match &e {
        game::GameError::WrongLength { key, .. } | game::GameError::BadValue { key, .. } => {
            cx.caused(format!("game.{key}"), e.clone())
        }
        game::GameError::Empty { .. } => cx.caused("game", e.clone()),
    }
}

/// `kind = "market"`: the costs drawn or listed, one per player.
fn market(
    cx: &Ctx<'_>,
    dim: Option<i64>,
    cost: &mut MarketCostSpec,
    price: &MarketPriceSpec,
    n: usize,
) -> Result<Box<dyn Game>, ScenarioError> {
    let m = cx.count("game.dim", dim.unwrap_or(1), 1, 1024)?;
    let a = draw::values(cx.file, "game.cost.a", &mut cost.a, n)?;
    if a.len() != n {
        return Err(cx.err(
            "game.cost.a",
            format!("has {} entries, expected {n} (one per player)", a.len()),
        ));
    }
    let costs = game::MarketCosts {
        a,
        b: draw::values(cx.file, "game.cost.b", &mut cost.b, n)?,
        c: draw::values(cx.file, "game.cost.c", &mut cost.c, n)?,
    };
    let price = game::MarketPrice {
        p0: price.p0,
        p1: price.p1,
    };
    let game = game::MarketGame::new(costs, price, m).map_err(|e| game_err(cx, e))?;
    Ok(Box::new(game))
}

/// `kind = "formation"`: one offset row per player, m their length.
fn formation(
    cx: &Ctx<'_>,
    dim: Option<i64>,
    offsets: &[Vec<f64>],
    n: usize,
) -> Result<Box<dyn Game>, ScenarioError> {
    let rows = offsets.len();
    if rows != n {
        return Err(cx.err(
            "game.offsets",
            format!("has {rows} rows, expected {n} (one per player)"),
        ));
    }
    let m = offsets[0].len();
    if let Some(d) = dim
        && d != m as i64
    {
        return Err(cx.err(
            "game.dim",
            format!("is {d} but the offsets have {m} components"),
        ));
    }
    let game = game::FormationGame::new(offsets).map_err(|e| game_err(cx, e))?;
    Ok(Box::new(game))
}
