//! From a parsed scenario to a ready-to-run problem: defaults ([`super::resolve`]), then each
//! section validated and built by its own module, in the order their sizes need (N from the
//! graph, m from the game, n from the dynamics).

use super::ScenarioError;
use super::context::Ctx;
use super::spec::*;
use super::{algorithm, draw, dynamics, formulas, game, graph, initial, resolve, simulation};
use crate::closed_loop::{ClosedLoop, DynClosedLoop};
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::GraphError;
use crate::sim::SimConfig;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Upper bound on the closed-loop state length (N·n·m + N·m + N²·m): 160 MB of f64 per
/// copy of the state. Larger scenarios are refused before anything is allocated.
pub const MAX_STATES: u64 = 20_000_000;

/// The largest N accepted.
pub const MAX_PLAYERS: i64 = 100_000;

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

impl Scenario {
    /// Validates `spec` (from `file`, for messages) and builds it. A graph that is not strongly
    /// connected (Assumption 1) is an error.
    ///
    /// # Errors
    /// The first invalid value, naming its key; every formula error at once.
    /// # Examples
    ///
    /// A scenario from TOML text (the same keys as a scenario file):
    ///
    /// ```
    /// use nashflow::scenario::{Scenario, parse};
    /// use std::path::Path;
    ///
    /// # let text = r#"
    /// # [scenario]
    /// # name = "two"
    /// # [graph]
    /// # nodes = 2
    /// # edges = ["1->2", "2->1"]
    /// # [game]
    /// # kind = "market"
    /// # players = 2
    /// # cost = { a = [0, 0], b = [1, 2], c = [1, 1] }
    /// # price = { p0 = 10.0, p1 = 0.1 }
    /// # [dynamics]
    /// # kind = "integrator"
    /// # order = 2
    /// # [algorithm]
    /// # kind = "state"
    /// # alpha1 = 2.0
    /// # alpha2 = 1.0
    /// # alpha3 = 5.0
    /// # eps = 2.0
    /// # [initial]
    /// # x = [[0.0], [0.0]]
    /// # [simulation]
    /// # t_end = 40.0
    /// # "#;
    /// let sc = Scenario::build(parse(text, Path::new("two.toml"), &[])?, Path::new("two.toml"))?;
    /// assert_eq!(sc.closed_loop.layout().players(), 2);
    /// assert_eq!(sc.resolved.simulation.rtol, Some(1e-8)); // the defaults are filled in
    /// # Ok::<(), nashflow::Error>(())
    /// ```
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
    ///
    /// # Errors
    /// As [`Scenario::build`], but for strong connectivity.
    pub fn build_unconnected(
        spec: ScenarioFile,
        file: &Path,
    ) -> Result<(Scenario, Option<GraphError>), ScenarioError> {
        let cx = Ctx { file };
        let mut resolved = spec;
        resolve::defaults(&mut resolved);
        check_name(&cx, &resolved.scenario.name)?;
        let n = cx.count("graph.nodes", resolved.graph.nodes, 1, MAX_PLAYERS)?;
        let graph = graph::build_graph(&cx, &mut resolved.graph, n)?;
        let connectivity = graph.check_strongly_connected().err();
        resolve_draws(&cx, &mut resolved, n)?;
        let (game, dynamics) = models(&cx, &mut resolved, n)?;
        let order = dynamics.order();
        check_size(&cx, n, order, game.dim())?;
        let law = algorithm::build_law(&cx, &mut resolved, order)?;
        let mut closed_loop = ClosedLoop::new(graph, game, dynamics, law)
            .map_err(|e| cx.err("game.players", e.to_string()))?;
        if let Some(observer) = algorithm::build_observer(&cx, &mut resolved.algorithm, order)? {
            closed_loop = closed_loop
                .with_observer(observer)
                .map_err(|e| cx.err("algorithm.beta", e.to_string()))?;
        }
        let initial = initial::build_initial(&cx, &mut resolved.initial, &closed_loop)?;
        formulas::check_initial_values(
            file,
            resolved.source.as_ref(),
            &closed_loop,
            &initial,
            formula_cost_key(&resolved.game),
            matches!(resolved.dynamics, DynamicsSpec::Expr { .. }),
        )?;
        let sim =
            simulation::build_simulation(&cx, &mut resolved.simulation, &closed_loop, &initial)?;
        let scenario = Scenario {
            resolved,
            closed_loop,
            initial,
            sim,
        };
        Ok((scenario, connectivity))
    }

    /// Loads, overrides, validates and builds the scenario at `path`.
    ///
    /// # Errors
    /// An unreadable file, bad TOML, a bad `--set` or an invalid value.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Scenario::build(super::load(path, overrides)?, path)
    }

    /// The resolved scenario as TOML text, rerunnable as is.
    /// # Examples
    ///
    /// ```
    /// use nashflow::scenario::{Scenario, parse};
    /// use std::path::Path;
    ///
    /// # let text = r#"
    /// # [scenario]
    /// # name = "two"
    /// # [graph]
    /// # nodes = 2
    /// # edges = ["1->2", "2->1"]
    /// # [game]
    /// # kind = "market"
    /// # players = 2
    /// # cost = { a = [0, 0], b = [1, 2], c = [1, 1] }
    /// # price = { p0 = 10.0, p1 = 0.1 }
    /// # [dynamics]
    /// # kind = "integrator"
    /// # order = 2
    /// # [algorithm]
    /// # kind = "state"
    /// # alpha1 = 2.0
    /// # alpha2 = 1.0
    /// # alpha3 = 5.0
    /// # eps = 2.0
    /// # [initial]
    /// # x = [[0.0], [0.0]]
    /// # [simulation]
    /// # t_end = 40.0
    /// # "#;
    /// let file = Path::new("two.toml");
    /// let sc = Scenario::build(parse(text, file, &["algorithm.eps=3".into()])?, file)?;
    /// let again = Scenario::build(parse(&sc.resolved_toml(), file, &[])?, file)?;
    /// assert_eq!(again.resolved.algorithm.eps, 3.0);
    /// assert_eq!(again.resolved_toml(), sc.resolved_toml());
    /// # Ok::<(), nashflow::Error>(())
    /// ```
    pub fn resolved_toml(&self) -> String {
        toml::to_string(&self.resolved).expect("scenario types always serialise")
    }

    /// The scenario's closed loop for other gains, for [`crate::tune::tune`]: the same graph,
    /// game, dynamics, k and β, with the law's gains (and μ) replaced; nothing is parsed or
    /// validated again.
    /// # Examples
    ///
    /// Faster gains for a scenario, searched without reading the file again:
    ///
    /// ```
    /// use nashflow::scenario::{Scenario, parse};
    /// use nashflow::tune::{Bounds, Goal, tune};
    /// use std::path::Path;
    ///
    /// # let text = r#"
    /// # [scenario]
    /// # name = "two"
    /// # [graph]
    /// # nodes = 2
    /// # edges = ["1->2", "2->1"]
    /// # [game]
    /// # kind = "market"
    /// # players = 2
    /// # cost = { a = [0, 0], b = [1, 2], c = [1, 1] }
    /// # price = { p0 = 10.0, p1 = 0.1 }
    /// # [dynamics]
    /// # kind = "integrator"
    /// # order = 2
    /// # [algorithm]
    /// # kind = "state"
    /// # alpha1 = 2.0
    /// # alpha2 = 1.0
    /// # alpha3 = 5.0
    /// # eps = 2.0
    /// # [initial]
    /// # x = [[0.0], [0.0]]
    /// # [simulation]
    /// # t_end = 40.0
    /// # "#;
    /// let file = Path::new("two.toml");
    /// let sc = Scenario::build(parse(text, file, &[])?, file)?;
    /// let tuned = tune(sc.tuner(), sc.gains(), &Bounds::around(&sc.gains()), Goal::Rate, 30)?;
    /// assert!(tuned.best.predicted_rate > tuned.original.predicted_rate);
    /// # Ok::<(), nashflow::Error>(())
    /// ```
    pub fn tuner(
        &self,
    ) -> impl Fn(&crate::tune::TunedGains) -> Result<DynClosedLoop, crate::Error> + '_ {
        move |g| {
            let gains = crate::control::Gains::new(g.alpha1, g.alpha2, g.alpha3, g.eps);
            Ok(self.closed_loop.clone().with_gains(gains, g.mu)?)
        }
    }

    /// The scenario's gains.
    pub fn gains(&self) -> crate::tune::TunedGains {
        crate::tune::TunedGains::of_closed_loop(&self.closed_loop)
    }

    /// The file the scenario names for messages (a placeholder when built from text).
    pub fn default_file() -> PathBuf {
        PathBuf::from("<scenario>")
    }
}

/// The scenario's name names the output folder: letters, digits, `-`, `_` and `.` only.
fn check_name(cx: &Ctx<'_>, name: &str) -> Result<(), ScenarioError> {
    let safe = !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if safe {
        return Ok(());
    }
    Err(cx.err(
        "scenario.name",
        format!("{name:?} must be non-empty and use only letters, digits, '-', '_' and '.' (it names the output folder)"),
    ))
}

/// Refuses closed loops above [`MAX_STATES`] before anything of their size is allocated.
fn check_size(cx: &Ctx<'_>, n: usize, order: usize, m: usize) -> Result<(), ScenarioError> {
    let states = (n as u64) * (n as u64 + order as u64 + 1) * m as u64;
    if states > MAX_STATES {
        return Err(cx.err(
            "graph.nodes",
            format!("the closed loop would have {states} states (N·n·m + N·m + N²·m), above the limit of {MAX_STATES}"),
        ));
    }
    Ok(())
}

/// The key of the cost formulas, for a formula game.
fn formula_cost_key(spec: &GameSpec) -> Option<&'static str> {
    match spec {
        GameSpec::Expr { cost: Some(_), .. } => Some("game.cost"),
        GameSpec::Expr { .. } => Some("game.costs"),
        _ => None,
    }
}

/// A game and dynamics chosen at run time.
type Models = (Arc<dyn Game>, Arc<dyn PlayerDynamics>);

/// The game and the dynamics. Both are built even when the game fails, so that the errors of
/// the cost and the drift formulas are reported together.
fn models(cx: &Ctx<'_>, spec: &mut ScenarioFile, n: usize) -> Result<Models, ScenarioError> {
    let source = spec.source.as_ref();
    let game = game::build_game(cx, &mut spec.game, n, source);
    let m = match &game {
        Ok(g) => g.dim(),
        Err(_) => game::declared_dim(&spec.game),
    };
    let dynamics = dynamics::build_dynamics(cx, &spec.dynamics, n, m, source);
    match (game, dynamics) {
        (Ok(game), Ok(dynamics)) => Ok((Arc::from(game), Arc::from(dynamics))),
        (
            Err(ScenarioError::Formula {
                origin,
                mut diagnostics,
            }),
            Err(ScenarioError::Formula {
                diagnostics: more, ..
            }),
        ) => {
            diagnostics.extend(more);
            Err(ScenarioError::Formula {
                origin,
                diagnostics,
            })
        }
        (Err(e), _) | (Ok(_), Err(e)) => Err(e),
    }
}

/// Replaces every `{ uniform, seed }` draw of the game and the dynamics by its values
/// (`initial.x` is drawn once m is known, by the initial section).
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

impl ScenarioFile {
    /// This scenario with the gains `g` (μ only where the law has an observer).
    pub fn with_gains(&self, g: &crate::tune::TunedGains) -> ScenarioFile {
        let mut s = self.clone();
        let a = &mut s.algorithm;
        (a.eps, a.alpha1, a.alpha2, a.alpha3) = (g.eps, g.alpha1, g.alpha2, g.alpha3);
        if g.mu.is_some() {
            a.mu = g.mu;
        }
        s
    }
}
