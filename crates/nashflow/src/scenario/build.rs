//! Validation and assembly of a parsed scenario.

use super::ScenarioError;
use super::draw;
use super::formulas;
use super::spec::*;
use crate::closed_loop::ClosedLoop;
use crate::control::{Gains, HurwitzPolynomial, StateLaw};
use crate::dynamics::{self, PlayerDynamics};
use crate::game::{self, Game};
use crate::graph::{Digraph, Edge, Player};
use crate::sim::SimConfig;
use crate::solve::{self, Method, SolverConfig};
use std::path::{Path, PathBuf};

/// Upper bound on the closed-loop state length (N·n·m + N·m + N²·m): 160 MB of f64 per
/// copy of the state. Larger scenarios are refused before anything is allocated.
pub const MAX_STATES: u64 = 20_000_000;

/// The closed loop as scenarios build it (dynamic game and dynamics).
pub type DynClosedLoop = ClosedLoop<Box<dyn Game>, Box<dyn PlayerDynamics>>;

/// A validated scenario, ready to simulate.
pub struct Scenario {
    /// The scenario with every default filled in (what `scenario.resolved.toml` holds).
    pub resolved: ScenarioFile,
    /// The closed loop (csys).
    pub closed_loop: DynClosedLoop,
    /// The full initial state.
    pub initial: Vec<f64>,
    /// The simulation settings, with `auto` resolved to a method.
    pub sim: SimConfig,
}

struct Ctx<'a> {
    file: &'a Path,
}

impl Ctx<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            message: message.into(),
        }
    }

    /// A count that must be in `lo..=hi`.
    fn count(&self, key: &str, value: i64, lo: i64, hi: i64) -> Result<usize, ScenarioError> {
        if value < lo || value > hi {
            return Err(self.err(
                key,
                format!("{value} is out of range: must be between {lo} and {hi}"),
            ));
        }
        Ok(value as usize)
    }

    /// An N × m table of rows.
    fn rows(
        &self,
        key: &str,
        rows: &[Vec<f64>],
        n: usize,
        m: usize,
    ) -> Result<Vec<f64>, ScenarioError> {
        if rows.len() != n {
            return Err(self.err(
                key,
                format!("has {} rows, expected {n} (one per player)", rows.len()),
            ));
        }
        for (i, r) in rows.iter().enumerate() {
            if r.len() != m {
                return Err(self.err(
                    format!("{key}[{}]", i + 1),
                    format!(
                        "has {} values, expected {m} (the decision dimension)",
                        r.len()
                    ),
                ));
            }
        }
        Ok(rows.concat())
    }
}

impl Scenario {
    /// Validates `spec` (from `file`, for messages) and builds it. A graph that is not strongly
    /// connected (Assumption 1) is an error.
    pub fn build(spec: ScenarioFile, file: &Path) -> Result<Scenario, ScenarioError> {
        let (scenario, connectivity) = Scenario::build_unconnected(spec, file)?;
        match connectivity {
            Some(e) => Err(ScenarioError::Invalid {
                file: file.to_path_buf(),
                key: "graph".into(),
                message: e.to_string(),
            }),
            None => Ok(scenario),
        }
    }

    /// Like [`Scenario::build`], but a graph that is not strongly connected is returned beside
    /// the scenario instead of refused: for `nashflow check`, which reports it as a verdict.
    pub fn build_unconnected(
        spec: ScenarioFile,
        file: &Path,
    ) -> Result<(Scenario, Option<crate::graph::GraphError>), ScenarioError> {
        let cx = Ctx { file };
        let mut resolved = spec;
        let name = &resolved.scenario.name;
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
            || name.starts_with('.')
        {
            return Err(cx.err(
                "scenario.name",
                format!("{name:?} must be non-empty and use only letters, digits, '-', '_' and '.' (it names the output folder)"),
            ));
        }

        // graph
        let n = cx.count("graph.nodes", resolved.graph.nodes, 1, 100_000)?;
        let graph = build_graph(&cx, &mut resolved.graph, n)?;
        let connectivity = graph.check_strongly_connected().err();
        resolve_draws(&cx, &mut resolved, n)?;

        // game
        let game = match build_game(&cx, &mut resolved.game, n, resolved.source.as_ref()) {
            Ok(game) => game,
            Err(ScenarioError::Formula {
                origin,
                mut diagnostics,
            }) => {
                // report the drift's formula errors too, all together
                if let (
                    GameSpec::Expr { dim, .. },
                    DynamicsSpec::Expr {
                        order,
                        params,
                        unknown,
                        drift,
                    },
                ) = (&resolved.game, &resolved.dynamics)
                    && let Ok(order) = cx.count("dynamics.order", *order, 1, 64)
                {
                    let origin = formulas::Origin {
                        file,
                        source: resolved.source.as_ref(),
                        players: n,
                        dim: dim.unwrap_or(1).clamp(1, 1024) as usize,
                    };
                    if let Err(ScenarioError::Formula {
                        diagnostics: more, ..
                    }) = formulas::expr_dynamics(
                        &origin,
                        order,
                        params.as_ref(),
                        unknown.as_ref(),
                        drift,
                    ) {
                        diagnostics.extend(more);
                    }
                }
                return Err(ScenarioError::Formula {
                    origin,
                    diagnostics,
                });
            }
            Err(e) => return Err(e),
        };
        let m = game.dim();
        // dynamics (its order sizes the rest)
        let (dynamics, order): (Box<dyn PlayerDynamics>, usize) = match &mut resolved.dynamics {
            DynamicsSpec::Integrator { order } => {
                let order = cx.count("dynamics.order", *order, 1, 64)?;
                (
                    Box::new(dynamics::Integrator::new(order).expect("order ≥ 1")),
                    order,
                )
            }
            DynamicsSpec::Expr {
                order,
                params,
                unknown,
                drift,
            } => {
                let order = cx.count("dynamics.order", *order, 1, 64)?;
                let origin = formulas::Origin {
                    file,
                    source: resolved.source.as_ref(),
                    players: n,
                    dim: m,
                };
                (
                    formulas::expr_dynamics(
                        &origin,
                        order,
                        params.as_ref(),
                        unknown.as_ref(),
                        drift,
                    )?,
                    order,
                )
            }
            DynamicsSpec::Vehicle {
                order,
                drag,
                air_density,
                players,
            } => {
                if order.is_some_and(|o| o != 2) {
                    return Err(cx.err("dynamics.order", "vehicles are of order 2 by nature"));
                }
                *order = Some(2);
                if players.len() != n {
                    return Err(cx.err(
                        "dynamics.players",
                        format!(
                            "has {} vehicles, expected {n} (one per player)",
                            players.len()
                        ),
                    ));
                }
                let law = match *drag.get_or_insert(DragSpec::Signed) {
                    DragSpec::Signed => dynamics::DragLaw::Signed,
                    DragSpec::Paper => dynamics::DragLaw::Paper,
                };
                let rho = *air_density.get_or_insert(1.225);
                if rho < 0.0 {
                    return Err(cx.err("dynamics.air_density", format!("{rho} must be ≥ 0")));
                }
                let params: Vec<dynamics::VehicleParams> = players
                    .iter()
                    .map(|p| dynamics::VehicleParams {
                        mass: p.mass,
                        area: p.area,
                        drag_coeff: p.drag_coeff,
                        mech_drag: p.mech_drag,
                    })
                    .collect();
                let veh = dynamics::Vehicles::new(&params, rho, law).map_err(|i| {
                    cx.err(
                        format!("dynamics.players[{}]", i + 1),
                        "mass must be > 0, area and drag_coeff ≥ 0",
                    )
                })?;
                (Box::new(veh), 2)
            }
        };

        let states = (n as u64) * (n as u64 + order as u64 + 1) * m as u64;
        if states > MAX_STATES {
            return Err(cx.err(
                "graph.nodes",
                format!("the closed loop would have {states} states (N·n·m + N·m + N²·m), above the limit of {MAX_STATES}"),
            ));
        }

        // algorithm
        let alg = &mut resolved.algorithm;
        let output = alg.kind == AlgorithmKind::Output;
        if !output {
            for (key, present) in [
                ("algorithm.mu", alg.mu.is_some()),
                ("algorithm.beta", alg.beta.is_some()),
                ("initial.observer", resolved.initial.observer.is_some()),
            ] {
                if present {
                    return Err(
                        cx.err(key, "only used by the output-based law (kind = \"output\")")
                    );
                }
            }
        }
        let k = match &alg.k {
            Some(k) => {
                if k.len() != order - 1 {
                    return Err(cx.err(
                        "algorithm.k",
                        format!(
                            "has {} coefficients, expected order − 1 = {} (k_1..k_{{n−1}})",
                            k.len(),
                            order - 1
                        ),
                    ));
                }
                HurwitzPolynomial::new(k.clone())
                    .map_err(|e| cx.err("algorithm.k", e.to_string()))?
            }
            None => HurwitzPolynomial::binomial(order - 1, 1.0),
        };
        alg.k = Some(k.coefficients().to_vec());
        let gains = Gains {
            alpha1: alg.alpha1,
            alpha2: alg.alpha2,
            alpha3: alg.alpha3,
            eps: alg.eps,
        };
        let law = StateLaw::new(gains, k)
            .map_err(|e| cx.err(format!("algorithm.{}", e.name), e.to_string()))?;

        let mut closed_loop = ClosedLoop::new(graph, game, dynamics, law)
            .map_err(|e| cx.err("game.players", e.to_string()))?;
        if output {
            let mu = alg.mu.ok_or_else(|| {
                cx.err(
                    "algorithm.mu",
                    "the output-based law needs the observer gain mu > 0",
                )
            })?;
            if mu <= 0.0 {
                return Err(cx.err("algorithm.mu", format!("{mu} must be > 0")));
            }
            let beta = match &alg.beta {
                Some(b) => {
                    if b.len() != order {
                        return Err(cx.err(
                            "algorithm.beta",
                            format!(
                                "has {} coefficients, expected the order {order} (β_1..β_n)",
                                b.len()
                            ),
                        ));
                    }
                    // β_l is the coefficient of s^{n−l}: constant term last
                    HurwitzPolynomial::new(b.iter().rev().copied().collect())
                        .map_err(|e| cx.err("algorithm.beta", e.to_string()))?
                }
                None => HurwitzPolynomial::binomial(order, 1.0),
            };
            alg.beta = Some(beta.coefficients().iter().rev().copied().collect());
            let observer = crate::control::Observer::new(alg.eps, mu, beta)
                .ok_or_else(|| cx.err("algorithm.mu", "mu and eps must be finite and > 0"))?;
            closed_loop = closed_loop
                .with_observer(observer)
                .map_err(|e| cx.err("algorithm.beta", e.to_string()))?;
        }

        let initial = build_initial(&cx, &mut resolved.initial, &closed_loop)?;
        let game_key = match &resolved.game {
            GameSpec::Expr { cost: Some(_), .. } => Some("game.cost"),
            GameSpec::Expr { .. } => Some("game.costs"),
            _ => None,
        };
        let drift = matches!(resolved.dynamics, DynamicsSpec::Expr { .. });
        formulas::check_initial_values(
            file,
            resolved.source.as_ref(),
            &closed_loop,
            &initial,
            game_key,
            drift,
        )?;
        let sim = build_simulation(&cx, &mut resolved.simulation, &closed_loop, &initial)?;
        Ok((
            Scenario {
                resolved,
                closed_loop,
                initial,
                sim,
            },
            connectivity,
        ))
    }

    /// Loads, overrides, validates and builds the scenario at `path`.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Scenario::build(super::load(path, overrides)?, path)
    }

    /// The resolved scenario as TOML text, rerunnable as is.
    pub fn resolved_toml(&self) -> String {
        toml::to_string(&self.resolved).expect("scenario types always serialise")
    }

    /// The file the scenario names for messages (a placeholder when built from text).
    pub fn default_file() -> PathBuf {
        PathBuf::from("<scenario>")
    }
}

/// Replaces every `{ uniform, seed }` draw of the game and the dynamics by its values
/// (`initial.x` is drawn once m is known, in [`build_initial`]).
fn resolve_draws(cx: &Ctx<'_>, spec: &mut ScenarioFile, n: usize) -> Result<(), ScenarioError> {
    if let GameSpec::Expr { params, .. } = &mut spec.game {
        draw::params(cx.file, "game.params", params.as_mut(), n)?;
    }
    if let DynamicsSpec::Expr {
        params, unknown, ..
    } = &mut spec.dynamics
    {
        draw::params(cx.file, "dynamics.params", params.as_mut(), n)?;
        draw::params(cx.file, "dynamics.unknown", unknown.as_mut(), n)?;
    }
    Ok(())
}

/// Builds the digraph; a generator is run and replaced by the edges it made, so the resolved
/// scenario lists them.
fn build_graph(cx: &Ctx<'_>, spec: &mut GraphSpec, n: usize) -> Result<Digraph, ScenarioError> {
    if let Some(generator) = spec.generator.take() {
        if spec.edges.is_some() || spec.adjacency.is_some() {
            return Err(cx.err(
                "graph.generator",
                "give one of `edges`, `adjacency` and `generator`",
            ));
        }
        let graph = generate_graph(cx, &generator, n)?;
        spec.edges = Some(
            graph
                .edges()
                .map(|e| {
                    EdgeSpec::Weighted(WeightedEdge {
                        from: e.from.one_based() as i64,
                        to: e.to.one_based() as i64,
                        weight: Some(e.weight),
                    })
                })
                .collect(),
        );
        return Ok(graph);
    }
    match (&spec.edges, &spec.adjacency) {
        (Some(_), Some(_)) => Err(cx.err("graph", "give either `edges` or `adjacency`, not both")),
        (None, None) => Err(cx.err("graph", "missing `edges` (or `adjacency`, or `generator`)")),
        (None, Some(rows)) => {
            if rows.len() != n {
                return Err(cx.err(
                    "graph.adjacency",
                    format!("has {} rows, expected graph.nodes = {n}", rows.len()),
                ));
            }
            Digraph::from_adjacency(rows).map_err(|e| cx.err("graph.adjacency", e.to_string()))
        }
        (Some(list), None) => {
            let mut edges = Vec::with_capacity(list.len());
            for (idx, e) in list.iter().enumerate() {
                let key = format!("graph.edges[{}]", idx + 1);
                let (from, to, weight) = match e {
                    EdgeSpec::Arrow(s) => {
                        let (a, b) = s.split_once("->").ok_or_else(|| {
                            cx.err(
                                &key,
                                format!("{s:?} is not of the form \"j->i\" (i receives from j)"),
                            )
                        })?;
                        let parse = |t: &str| {
                            t.trim().parse::<i64>().map_err(|_| {
                                cx.err(
                                    &key,
                                    format!("{s:?}: {:?} is not a player number", t.trim()),
                                )
                            })
                        };
                        (parse(a)?, parse(b)?, 1.0)
                    }
                    EdgeSpec::Weighted(w) => (w.from, w.to, w.weight.unwrap_or(1.0)),
                };
                let player =
                    |p: i64| Player::from_one_based(p, n).map_err(|e| cx.err(&key, e.to_string()));
                edges.push(Edge {
                    from: player(from)?,
                    to: player(to)?,
                    weight,
                });
            }
            Digraph::from_edges(n, &edges).map_err(|e| cx.err("graph.edges", e.to_string()))
        }
    }
}

fn generate_graph(cx: &Ctx<'_>, spec: &GeneratorSpec, n: usize) -> Result<Digraph, ScenarioError> {
    use crate::graph::generate::{self, Weights};
    let key = "graph.generator";
    let weights = |w: &Option<WeightSpec>| -> Result<Weights, ScenarioError> {
        let weights = match w {
            None => Weights::Fixed(1.0),
            Some(WeightSpec::Fixed(v)) => Weights::Fixed(*v),
            Some(WeightSpec::Drawn(Draw {
                uniform: [lo, hi],
                seed,
            })) => Weights::Uniform {
                lo: *lo,
                hi: *hi,
                seed: *seed,
            },
        };
        let (lo, hi) = match weights {
            Weights::Fixed(v) => (v, v),
            Weights::Uniform { lo, hi, .. } => (lo, hi),
        };
        if !(lo > 0.0 && lo <= hi && hi.is_finite()) {
            return Err(cx.err(
                format!("{key}.weight"),
                "weights must be finite and > 0 (and lo ≤ hi)",
            ));
        }
        Ok(weights)
    };
    let gen_err = |e: generate::GenerateError| cx.err(key, e.to_string());
    match spec {
        GeneratorSpec::Ring {
            chords,
            seed,
            weight,
        } => {
            let chords = cx.count(&format!("{key}.chords"), chords.unwrap_or(0), 0, i64::MAX)?;
            generate::ring_with_chords(n, chords, *seed, weights(weight)?).map_err(gen_err)
        }
        GeneratorSpec::ErdosRenyi { p, seed, weight } => {
            generate::erdos_renyi_strong(n, *p, *seed, weights(weight)?).map_err(gen_err)
        }
        GeneratorSpec::Csv { path } => {
            let full = cx.file.parent().unwrap_or(Path::new("")).join(path);
            let key = format!("{key}.path");
            let text = std::fs::read_to_string(&full)
                .map_err(|e| cx.err(&key, format!("cannot read {}: {e}", full.display())))?;
            let edges = edges_from_csv(&text, n)
                .map_err(|m| cx.err(&key, format!("{}: {m}", full.display())))?;
            Digraph::from_edges(n, &edges)
                .map_err(|e| cx.err(&key, format!("{}: {e}", full.display())))
        }
    }
}

/// Edges from CSV text `from,to[,weight]`, 1-based; a first line that is not numeric is a
/// header. Errors name the line.
fn edges_from_csv(text: &str, n: usize) -> Result<Vec<Edge>, String> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let mut edges = Vec::new();
    for (idx, record) in reader.records().enumerate() {
        let record = record.map_err(|e| e.to_string())?;
        let line = record.position().map_or(idx + 1, |p| p.line() as usize);
        let field = |k: usize| record.get(k).unwrap_or("");
        if idx == 0 && field(0).parse::<i64>().is_err() {
            continue; // header
        }
        if !(2..=3).contains(&record.len()) {
            return Err(format!(
                "line {line}: expected `from,to[,weight]`, got {} fields",
                record.len()
            ));
        }
        let player = |k: usize| -> Result<Player, String> {
            let v: i64 = field(k)
                .parse()
                .map_err(|_| format!("line {line}: {:?} is not a player number", field(k)))?;
            Player::from_one_based(v, n).map_err(|e| format!("line {line}: {e}"))
        };
        let weight = match record.get(2) {
            None => 1.0,
            Some(w) => w
                .parse::<f64>()
                .map_err(|_| format!("line {line}: weight {w:?} is not a number"))?,
        };
        edges.push(Edge {
            from: player(0)?,
            to: player(1)?,
            weight,
        });
    }
    Ok(edges)
}

fn build_game(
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
    let game_err = |e: game::GameError| match &e {
        game::GameError::WrongLength { key, .. } | game::GameError::BadValue { key, .. } => {
            cx.err(format!("game.{key}"), e.to_string())
        }
        game::GameError::Empty { .. } => cx.err("game", e.to_string()),
    };
    Ok(match spec {
        GameSpec::Market {
            dim, cost, price, ..
        } => {
            let m = cx.count("game.dim", dim.unwrap_or(1), 1, 1024)?;
            *dim = Some(m as i64);
            let a = draw::values(cx.file, "game.cost.a", &mut cost.a, n)?;
            if a.len() != n {
                return Err(cx.err(
                    "game.cost.a",
                    format!("has {} entries, expected {n} (one per player)", a.len()),
                ));
            }
            Box::new(
                game::MarketGame::new(
                    game::MarketCosts {
                        a,
                        b: draw::values(cx.file, "game.cost.b", &mut cost.b, n)?,
                        c: draw::values(cx.file, "game.cost.c", &mut cost.c, n)?,
                    },
                    game::MarketPrice {
                        p0: price.p0,
                        p1: price.p1,
                    },
                    m,
                )
                .map_err(game_err)?,
            )
        }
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
            Box::new(game::QuadraticGame::new(m, q_mat, q).map_err(game_err)?)
        }
        GameSpec::Expr {
            dim,
            params,
            cost,
            costs,
            ..
        } => {
            let m = cx.count("game.dim", dim.unwrap_or(1), 1, 1024)?;
            *dim = Some(m as i64);
            let origin = formulas::Origin {
                file: cx.file,
                source,
                players: n,
                dim: m,
            };
            formulas::expr_game(&origin, params.as_ref(), cost.as_ref(), costs.as_ref())?
        }
        GameSpec::Formation { dim, offsets, .. } => {
            let rows = offsets.len();
            if rows != n {
                return Err(cx.err(
                    "game.offsets",
                    format!("has {rows} rows, expected {n} (one per player)"),
                ));
            }
            let m = offsets[0].len();
            if let Some(d) = dim
                && *d != m as i64
            {
                return Err(cx.err(
                    "game.dim",
                    format!("is {d} but the offsets have {m} components"),
                ));
            }
            *dim = Some(m as i64);
            Box::new(game::FormationGame::new(offsets).map_err(game_err)?)
        }
    })
}

fn build_initial(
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
    let estimates = *spec.estimates.get_or_insert(EstimateStart::Zero);
    let observer_start = cl
        .observer()
        .map(|_| *spec.observer.get_or_insert(ObserverStart::Measured));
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

fn build_simulation(
    cx: &Ctx<'_>,
    spec: &mut SimulationSpec,
    cl: &DynClosedLoop,
    initial: &[f64],
) -> Result<SimConfig, ScenarioError> {
    if spec.t_end <= 0.0 {
        return Err(cx.err("simulation.t_end", format!("{} must be > 0", spec.t_end)));
    }
    let rtol = *spec.rtol.get_or_insert(1e-8);
    if !(rtol > 0.0 && rtol < 1.0) {
        return Err(cx.err("simulation.rtol", format!("{rtol} must be in (0, 1)")));
    }
    let atol = *spec.atol.get_or_insert(1e-10);
    if atol <= 0.0 {
        return Err(cx.err("simulation.atol", format!("{atol} must be > 0")));
    }
    let samples = cx.count(
        "simulation.samples",
        *spec.samples.get_or_insert(2001),
        2,
        10_000_000,
    )?;
    let max_steps = cx.count(
        "simulation.max_steps",
        *spec.max_steps.get_or_insert(10_000_000),
        1,
        i64::MAX,
    )?;
    let name = spec.solver.get_or_insert_with(|| "auto".into()).clone();
    let method = if name == "auto" {
        solve::choose_method(cl, initial, spec.t_end)
    } else {
        name.parse::<Method>()
            .map_err(|e| cx.err("simulation.solver", e))?
    };
    spec.solver = Some(method.name().into());
    let scale = initial.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let divergence_bound = *spec.divergence_bound.get_or_insert(1e10 * scale);
    if divergence_bound <= 0.0 {
        return Err(cx.err(
            "simulation.divergence_bound",
            format!("{divergence_bound} must be > 0"),
        ));
    }
    Ok(SimConfig {
        t_end: spec.t_end,
        samples,
        solver: SolverConfig {
            method,
            rtol,
            atol: vec![atol],
            max_steps,
        },
        divergence_bound,
    })
}
