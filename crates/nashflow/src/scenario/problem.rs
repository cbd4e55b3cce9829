//! The [`Problem`]: a scenario validated, with every default resolved, and built into its
//! closed loop (csys), initial state and simulation settings. Built from a file, from text,
//! or in code with [`ProblemBuilder`]; every consumer (run, check, tune, sweep, compare, the
//! CLI and the bindings) takes a `Problem` and none of them reads TOML.
//!
//! Assembly validates each section in its own module, in the order their sizes need (N from
//! the graph, m from the game, n from the dynamics); sections that do not depend on a failed
//! one are still validated, so that every error is reported at once.

use super::ScenarioError;
use super::context::{Collector, Ctx};
use super::spec::*;
use super::{
    algorithm, draw, dynamics, formulas, game, graph, initial, resolve, sampling, simulation,
};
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

/// A validated scenario, ready to simulate: the closed loop (csys), its initial state and the
/// simulation settings, with the scenario as given and as resolved (every default filled in,
/// what `scenario.resolved.toml` holds).
///
/// # Examples
///
/// A problem built in code, then serialised and read back:
///
/// ```
/// use nashflow::prelude::*;
/// use nashflow::scenario::spec::*;
///
/// let problem = Problem::builder("two")
///     .graph(GraphSpec::from_arrows(2, &[(1, 2), (2, 1)]))
///     .game(GameSpec::market(vec![0.0, 0.0], vec![1.0, 2.0], vec![1.0, 1.0], 10.0, 0.1))
///     .dynamics(DynamicsSpec::integrator(2))
///     .algorithm(AlgorithmSpec::state(Gains::new(2.0, 1.0, 5.0, 2.0)))
///     .initial(InitialSpec::at(vec![vec![0.0], vec![0.0]]))
///     .simulation(SimulationSpec::until(40.0))
///     .build()?;
/// assert_eq!(problem.closed_loop().layout().players(), 2);
/// assert_eq!(problem.spec().simulation.rtol, Some(1e-8)); // the defaults are filled in
/// let again = Problem::from_toml(&problem.to_toml())?;
/// assert_eq!(again.to_toml(), problem.to_toml());
/// # Ok::<(), nashflow::Error>(())
/// ```
#[derive(Clone)]
pub struct Problem {
    file: PathBuf,
    given: ScenarioFile,
    resolved: ScenarioFile,
    closed_loop: DynClosedLoop,
    initial: Vec<f64>,
    sim: SimConfig,
}

impl std::fmt::Debug for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("file", &self.file)
            .field("resolved", &self.resolved)
            .finish_non_exhaustive()
    }
}

impl Problem {
    /// How the trajectory is written (`[output] format`, validated).
    pub fn output_format(&self) -> super::OutputFormat {
        let name = self.resolved.output.format.as_deref().unwrap_or("csv");
        super::OutputFormat::parse(name).unwrap_or(super::OutputFormat::Csv)
    }

    /// A builder for a problem written in code, section by section (the sections of a
    /// scenario file, see [`super::spec`]).
    pub fn builder(name: impl Into<String>) -> ProblemBuilder {
        ProblemBuilder::new(name.into())
    }

    /// Loads, overrides (`KEY=VALUE`, as `--set`), validates and builds the scenario at `path`.
    ///
    /// # Errors
    /// An unreadable file, bad TOML, a bad `--set` or invalid values (all of them at once).
    pub fn load(path: &Path, overrides: &[String]) -> Result<Problem, ScenarioError> {
        Problem::build(super::load(path, overrides)?, path)
    }

    /// [`Problem::load`] under the law `law` in place of the file's ([`LawChoice`](super::LawChoice): the keys
    /// of `[algorithm]` it does not read are left out).
    ///
    /// # Errors
    /// As [`Problem::load`]; a key the law needs and the scenario lacks is named.
    pub fn load_for_law(
        path: &Path,
        overrides: &[String],
        law: &super::LawChoice,
    ) -> Result<Problem, ScenarioError> {
        Problem::build(super::load_for_law(path, overrides, law)?, path)
    }

    /// This problem under the law `law` in place of its own, from its resolved scenario (as
    /// [`Problem::load_for_law`]; a game put in by [`Problem::with_game`] is not carried).
    ///
    /// # Errors
    /// A key the law needs and the scenario lacks, named.
    pub fn for_law(&self, law: &super::LawChoice) -> Result<Problem, ScenarioError> {
        let file = self.file.clone();
        let spec = super::parse_for_law(&self.to_toml(), &file, law)?;
        Problem::build(spec, &file)
    }

    /// The law as tables name it: its kind, and `:apply` for a first-order law
    /// (`consensus-gradient:cascade`).
    pub fn law_label(&self) -> String {
        let a = &self.spec().algorithm;
        match &a.apply {
            Some(apply) => format!("{}:{apply}", a.kind.name()),
            None => a.kind.name().to_owned(),
        }
    }

    /// Like [`Problem::load`], but a graph that is not strongly connected is returned beside
    /// the problem, as [`Problem::build_unconnected`] does.
    ///
    /// # Errors
    /// As [`Problem::load`], but for strong connectivity.
    pub fn load_unconnected(
        path: &Path,
        overrides: &[String],
    ) -> Result<(Problem, Option<GraphError>), ScenarioError> {
        Problem::build_unconnected(super::load(path, overrides)?, path)
    }

    /// Validates and builds scenario text (named `<scenario>` in messages).
    ///
    /// # Errors
    /// As [`Problem::load`].
    pub fn from_toml(text: &str) -> Result<Problem, ScenarioError> {
        let file = Problem::default_file();
        Problem::build(super::parse(text, &file, &[])?, &file)
    }

    /// Validates `spec` (from `file`, for messages and relative paths) and builds it. A graph
    /// that is not strongly connected (Assumption 1) is an error.
    ///
    /// # Errors
    /// Every invalid value, each naming its key; every formula error.
    pub fn build(spec: ScenarioFile, file: &Path) -> Result<Problem, ScenarioError> {
        let (problem, connectivity) = Problem::build_unconnected(spec, file)?;
        problem.check_run_budget()?;
        let cx = Ctx { file };
        match connectivity {
            Some(e) if problem.sim.sampling.union().is_some() => Err(cx.err(
                "network.schedule",
                format!("the union of [graph] and the schedule's graphs must be strongly connected (Assumption 1, asked of the union for a switching topology): {e}"),
            )),
            Some(e) => Err(cx.caused("graph", e)),
            None => Ok(problem),
        }
    }

    /// Like [`Problem::build`], but a graph that is not strongly connected is returned beside
    /// the problem instead of refused, and the run budget is not applied: for `nashflow
    /// check`, which reports the first as a verdict, and asks
    /// [`Problem::check_run_budget`] only of what it runs.
    ///
    /// # Errors
    /// As [`Problem::build`], but for strong connectivity.
    pub fn build_unconnected(
        spec: ScenarioFile,
        file: &Path,
    ) -> Result<(Problem, Option<GraphError>), ScenarioError> {
        let given = spec.clone();
        let mut resolved = spec;
        resolve::defaults(&mut resolved);
        let (closed_loop, initial, sim, connectivity) = assemble(&Ctx { file }, &mut resolved)?;
        let problem = Problem {
            file: file.to_path_buf(),
            given,
            resolved,
            closed_loop,
            initial,
            sim,
        };
        Ok((problem, connectivity))
    }

    /// Refuses a run of more events than a run may have (each player's samples, sends and
    /// arrivals, and the topology's switches, over simulation.t_end), naming the key that
    /// sets most of them: [`Problem::build`] asks it of every problem it builds; a question
    /// to the theory alone runs nothing and need not.
    ///
    /// # Errors
    /// The count, by key, against the limit.
    pub fn check_run_budget(&self) -> Result<(), ScenarioError> {
        let cx = Ctx { file: &self.file };
        let (n, edges) = (
            self.closed_loop.layout().players(),
            self.closed_loop.graph().edge_count(),
        );
        sampling::check_events(&cx, &self.sim.sampling, (edges, n), self.sim.t_end)
    }

    /// This problem with `overrides` applied (`KEY=VALUE`, the keys of `--set`) to the
    /// scenario as given, validated and built again.
    ///
    /// # Errors
    /// A bad override or the values it makes invalid.
    pub fn set(&self, overrides: &[String]) -> Result<Problem, ScenarioError> {
        let text = match &self.given.source {
            Some(source) => source.text.to_string(),
            None => self.given_toml(),
        };
        Problem::build(super::parse(&text, &self.file, overrides)?, &self.file)
    }

    /// This problem with the scenario as given edited in code, validated and built again.
    /// The edited scenario has no source text: formula errors name their key, not a line.
    ///
    /// # Errors
    /// The values the edit makes invalid.
    pub fn edit(&self, change: impl FnOnce(&mut ScenarioFile)) -> Result<Problem, ScenarioError> {
        let mut spec = self.given.clone();
        spec.source = None;
        change(&mut spec);
        Problem::build(spec, &self.file)
    }

    /// This problem with every seeded draw re-drawn from its `seed` + `offset` (mod 2⁶³):
    /// repetition `offset` of a Monte Carlo over the scenario's draws (graph generators and
    /// weights, drawn parameters and initial values, phases, delays, losses and noise). The
    /// scenario as given is edited, so the draws are made anew; `None` when it has no seed.
    ///
    /// # Errors
    /// As [`Problem::build`].
    pub fn reseeded(&self, offset: u64) -> Option<Result<Problem, ScenarioError>> {
        let Ok(mut value) = toml::Value::try_from(&self.given) else {
            // TOML integers are i64: only a seed set in code can be above
            let cx = Ctx { file: &self.file };
            return Some(Err(cx.err("seed", "a seed above 2⁶³ − 1 cannot be written")));
        };
        if !offset_seeds(&mut value, offset) {
            return None;
        }
        let mut spec: ScenarioFile = match value.try_into() {
            Ok(spec) => spec,
            Err(e) => return Some(Err(Ctx { file: &self.file }.err("seed", e.to_string()))),
        };
        spec.source = None;
        Some(Problem::build(spec, &self.file))
    }

    /// This problem with the gains `g` (μ only where the law has an observer).
    ///
    /// # Errors
    /// Gains the law refuses.
    pub fn with_gains(&self, g: &crate::tune::TunedGains) -> Result<Problem, ScenarioError> {
        self.edit(|spec| spec.set_gains(g))
    }

    /// The scenario's name (it names the output folder).
    pub fn name(&self) -> &str {
        &self.resolved.scenario.name
    }

    /// The file the problem came from, for messages (`<scenario>` or `<code>` otherwise).
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The scenario with every default filled in (what `scenario.resolved.toml` holds).
    pub fn spec(&self) -> &ScenarioFile {
        &self.resolved
    }

    /// The closed loop (csys).
    pub fn closed_loop(&self) -> &DynClosedLoop {
        &self.closed_loop
    }

    /// The full initial state of the closed loop.
    pub fn initial(&self) -> &[f64] {
        &self.initial
    }

    /// The simulation settings, with `auto` resolved to a method.
    pub fn sim(&self) -> &SimConfig {
        &self.sim
    }

    /// The resolved scenario as TOML text, rerunnable as is.
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.resolved).expect("scenario types always serialise")
    }

    fn given_toml(&self) -> String {
        toml::to_string(&self.given).expect("scenario types always serialise")
    }

    /// The problem's closed loop for other gains, for [`crate::tune::tune`]: the same graph,
    /// game, dynamics, k and β, with the law's gains (and μ) replaced; nothing is parsed or
    /// validated again.
    /// # Examples
    ///
    /// Faster gains for a problem, searched without building it again:
    ///
    /// ```
    /// use nashflow::prelude::*;
    /// use nashflow::scenario::spec::*;
    /// use nashflow::tune::{Bounds, Goal, tune};
    ///
    /// let problem = Problem::builder("two")
    ///     .graph(GraphSpec::from_arrows(2, &[(1, 2), (2, 1)]))
    ///     .game(GameSpec::market(vec![0.0, 0.0], vec![1.0, 2.0], vec![1.0, 1.0], 10.0, 0.1))
    ///     .dynamics(DynamicsSpec::integrator(2))
    ///     .algorithm(AlgorithmSpec::state(Gains::new(2.0, 1.0, 5.0, 2.0)))
    ///     .initial(InitialSpec::at(vec![vec![0.0], vec![0.0]]))
    ///     .simulation(SimulationSpec::until(40.0))
    ///     .build()?;
    /// let start = problem.gains().expect("the paper's law has the paper's gains");
    /// let tuned = tune(problem.tuner(), start, &Bounds::around(&start), Goal::Rate, 30)?;
    /// assert!(tuned.best.predicted_rate > tuned.original.predicted_rate);
    /// let faster = problem.with_gains(&tuned.best.gains)?;
    /// assert_eq!(faster.spec().algorithm.eps, Some(tuned.best.gains.eps));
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

    /// This problem with `game` in place of the scenario's game (a model that exists only in
    /// code, such as a Python callable): the graph, dynamics, law, initial state and settings
    /// are kept. The scenario (`spec`, `to_toml`) still describes the file's `[game]`, which
    /// then only gives N and m.
    ///
    /// # Errors
    /// `game` has another N or m than the scenario (key `game`).
    pub fn with_game(&self, game: Arc<dyn Game>) -> Result<Problem, ScenarioError> {
        let closed_loop =
            self.closed_loop
                .clone()
                .with_game(game)
                .map_err(|e| ScenarioError::Invalid {
                    file: self.file.clone(),
                    key: "game".into(),
                    message: e.to_string(),
                    cause: Some(Box::new(e.into())),
                })?;
        Ok(Problem {
            closed_loop,
            ..self.clone()
        })
    }

    /// The problem's gains, as its scenario resolved them: those of the paper's law, which
    /// tuning searches (`None` under any other law).
    pub fn gains(&self) -> Option<crate::tune::TunedGains> {
        let g = self.closed_loop.law().paper()?.gains();
        Some(crate::tune::TunedGains {
            eps: g.eps,
            alpha1: g.alpha1,
            alpha2: g.alpha2,
            alpha3: g.alpha3,
            mu: self.closed_loop.observer().map(|o| o.mu()),
        })
    }

    /// The file named in messages for a problem built from text.
    pub fn default_file() -> PathBuf {
        PathBuf::from("<scenario>")
    }
}

/// A [`Problem`] written in code, section by section; [`ProblemBuilder::build`] validates it
/// exactly as a scenario file is validated. Every section but `[scenario]` is required.
#[derive(Clone, Debug)]
#[must_use]
pub struct ProblemBuilder {
    meta: MetaSpec,
    graph: Option<GraphSpec>,
    game: Option<GameSpec>,
    dynamics: Option<DynamicsSpec>,
    algorithm: Option<AlgorithmSpec>,
    initial: Option<InitialSpec>,
    simulation: Option<SimulationSpec>,
    output: OutputSpec,
    network: Option<NetworkSpec>,
    controller: Option<ControllerSpec>,
}

impl ProblemBuilder {
    fn new(name: String) -> Self {
        ProblemBuilder {
            meta: MetaSpec {
                name,
                description: None,
                time_unit: None,
                decision_label: None,
                decision_unit: None,
            },
            graph: None,
            game: None,
            dynamics: None,
            algorithm: None,
            initial: None,
            simulation: None,
            output: OutputSpec::default(),
            network: None,
            controller: None,
        }
    }

    /// `[scenario]` whole (name, description, units for the figures).
    pub fn meta(mut self, meta: MetaSpec) -> Self {
        self.meta = meta;
        self
    }

    /// `[graph]`.
    pub fn graph(mut self, graph: GraphSpec) -> Self {
        self.graph = Some(graph);
        self
    }

    /// `[game]`.
    pub fn game(mut self, game: GameSpec) -> Self {
        self.game = Some(game);
        self
    }

    /// `[dynamics]`.
    pub fn dynamics(mut self, dynamics: DynamicsSpec) -> Self {
        self.dynamics = Some(dynamics);
        self
    }

    /// `[algorithm]`.
    pub fn algorithm(mut self, algorithm: AlgorithmSpec) -> Self {
        self.algorithm = Some(algorithm);
        self
    }

    /// `[initial]`.
    pub fn initial(mut self, initial: InitialSpec) -> Self {
        self.initial = Some(initial);
        self
    }

    /// `[simulation]`.
    pub fn simulation(mut self, simulation: SimulationSpec) -> Self {
        self.simulation = Some(simulation);
        self
    }

    /// `[output]` (optional; default: a CSV trajectory without the estimates).
    pub fn output(mut self, output: OutputSpec) -> Self {
        self.output = output;
        self
    }

    /// With `[network]`.
    pub fn network(mut self, network: NetworkSpec) -> Self {
        self.network = Some(network);
        self
    }

    /// With `[controller]`.
    pub fn controller(mut self, controller: ControllerSpec) -> Self {
        self.controller = Some(controller);
        self
    }

    /// The scenario the builder holds, as a file would give it.
    ///
    /// # Errors
    /// The sections not given, all of them.
    pub fn spec(self) -> Result<ScenarioFile, ScenarioError> {
        let cx = Ctx {
            file: Path::new(CODE),
        };
        let mut found = Collector::default();
        let mut need = |key: &str, present: bool| {
            if !present {
                found.push(cx.err(key, "missing: every problem needs this section"));
            }
        };
        need("graph", self.graph.is_some());
        need("game", self.game.is_some());
        need("dynamics", self.dynamics.is_some());
        need("algorithm", self.algorithm.is_some());
        need("initial", self.initial.is_some());
        need("simulation", self.simulation.is_some());
        found.finish()?;
        let missing = "checked above";
        Ok(ScenarioFile {
            scenario: self.meta,
            graph: self.graph.expect(missing),
            game: self.game.expect(missing),
            dynamics: self.dynamics.expect(missing),
            algorithm: self.algorithm.expect(missing),
            initial: self.initial.expect(missing),
            simulation: self.simulation.expect(missing),
            output: self.output,
            network: self.network,
            controller: self.controller,
            source: None,
        })
    }

    /// Validates and builds the problem (named `<code>` in messages).
    ///
    /// # Errors
    /// Missing sections, then every invalid value, as [`Problem::build`].
    pub fn build(self) -> Result<Problem, ScenarioError> {
        Problem::build(self.spec()?, Path::new(CODE))
    }
}

/// The file named in messages for a problem built in code.
const CODE: &str = "<code>";

/// Adds `offset` (mod 2⁶³) to every integer keyed `seed` in `value`; false when there is none.
fn offset_seeds(value: &mut toml::Value, offset: u64) -> bool {
    match value {
        toml::Value::Table(table) => {
            let mut found = false;
            for (key, v) in table.iter_mut() {
                match v {
                    toml::Value::Integer(seed) if key == "seed" => {
                        *seed = ((*seed as u64).wrapping_add(offset) & i64::MAX as u64) as i64;
                        found = true;
                    }
                    v => found |= offset_seeds(v, offset),
                }
            }
            found
        }
        toml::Value::Array(items) => items
            .iter_mut()
            .fold(false, |found, v| offset_seeds(v, offset) | found),
        _ => false,
    }
}

/// What a scenario builds into.
type Assembled = (DynClosedLoop, Vec<f64>, SimConfig, Option<GraphError>);

/// Validates and builds every section of `resolved`, recording the values derived from others
/// in it. Sections whose inputs were refused are skipped; every error found is returned.
fn assemble(cx: &Ctx<'_>, resolved: &mut ScenarioFile) -> Result<Assembled, ScenarioError> {
    let mut found = Collector::default();
    found.take(check_name(cx, &resolved.scenario.name));
    let settings = found.take(simulation::check_settings(
        cx,
        &resolved.simulation,
        &resolved.output,
    ));
    let n = found.take(cx.count("graph.nodes", resolved.graph.nodes, 1, MAX_PLAYERS));
    let Some(n) = n else {
        return Err(found.into_error());
    };
    let graph = found.take(graph::build_graph(cx, "graph", &mut resolved.graph, n));
    let sampling = found.take(sampling::build(cx, resolved, n, graph.as_ref()));
    let models = match found.take(resolve_draws(cx, resolved, n)) {
        Some(()) => models(cx, resolved, n, &mut found),
        None => None,
    };
    let order = models
        .as_ref()
        .map(|(_, d)| d.order())
        .or_else(|| dynamics::declared_order(&resolved.dynamics));
    let law = order.and_then(|order| found.take(algorithm::build_law(cx, resolved, order)));
    let observer = order.and_then(|order| {
        found.take(algorithm::build_observer(
            cx,
            &mut resolved.algorithm,
            order,
        ))
    });
    let (
        Some(graph),
        Some((game, dynamics)),
        Some(law),
        Some(observer),
        Some(settings),
        Some(sampling),
    ) = (graph, models, law, observer, settings, sampling)
    else {
        return Err(found.into_error());
    };
    found.finish()?;
    check_size(cx, n, dynamics.order(), game.dim())?;
    simulation::check_recording(cx, &settings, n, game.dim())?;
    let t_end = resolved.simulation.t_end;
    // with a switching topology the loop runs on the union, which Assumption 1 is asked of
    let graph = sampling.union().cloned().unwrap_or(graph);
    sampling::check_traffic(cx, &sampling, graph.edge_count(), n, game.dim(), t_end)?;
    let connectivity = connectivity(cx, &sampling, &graph, &*law)?;
    let mut closed_loop = ClosedLoop::with_shared_law(graph, game, dynamics, law)
        .map_err(|e| cx.caused("game.players", e))?;
    if let Some(observer) = observer {
        closed_loop = closed_loop
            .with_observer(observer)
            .map_err(|e| cx.caused("algorithm.beta", e))?;
    }
    let initial = initial::build_initial(cx, &mut resolved.initial, &closed_loop)?;
    formulas::check_initial_values(
        cx.file,
        resolved.source.as_ref(),
        &closed_loop,
        &initial,
        formula_cost_key(&resolved.game),
        matches!(resolved.dynamics, DynamicsSpec::Expr { .. }),
    )?;
    let sim = simulation::finish(
        &mut resolved.simulation,
        settings,
        &closed_loop,
        &initial,
        sampling,
    );
    sampling::check_quantise(cx, &sim)?;
    Ok((closed_loop, initial, sim, connectivity))
}

/// Why `graph` is not strongly connected (Assumption 1), if it is not. A law that reads every
/// player's true decision uses no graph, so nothing is asked of it; it sends no messages, so
/// `[network]` and `[controller]` (none to hold or sample) are refused, saying why.
fn connectivity(
    cx: &Ctx<'_>,
    sampling: &crate::sampled::Sampling,
    graph: &crate::graph::Digraph,
    law: &dyn crate::control::Law,
) -> Result<Option<crate::graph::GraphError>, ScenarioError> {
    if law.estimator() != crate::control::EstimatorKind::FullInformation {
        return Ok(graph.check_strongly_connected().err());
    }
    let law = law.name();
    let section = match (&sampling.network, &sampling.controller) {
        (Some(_), _) => "network",
        (None, Some(_)) => "controller",
        (None, None) => return Ok(None),
    };
    Err(cx.err(
        section,
        format!(
            "kind = \"{law}\" reads every player's true decision and sends no messages (it is \
             the full-information reference, not distributed): [network], [controller] and \
             agents do not apply to it; remove [{section}]"
        ),
    ))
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

/// Refuses closed loops above [`MAX_STATES`] states, or whose pseudo-gradient has a dense
/// Jacobian above [`MAX_STATES`] entries, before anything of their size is allocated.
fn check_size(cx: &Ctx<'_>, n: usize, order: usize, m: usize) -> Result<(), ScenarioError> {
    let states = (n as u64) * (n as u64 + order as u64 + 1) * m as u64;
    if states > MAX_STATES {
        return Err(cx.err(
            "graph.nodes",
            format!("the closed loop would have {states} states (N·n·m + N·m + N²·m), above the limit of {MAX_STATES}"),
        ));
    }
    // the equilibrium's Newton iteration and `check` assemble the Jacobian of F densely
    let jacobian = (n as u64 * m as u64).pow(2);
    if jacobian > MAX_STATES {
        return Err(cx.err(
            "game.dim",
            format!("N·m = {} decisions: the dense Jacobian of the pseudo-gradient would hold {jacobian} entries, above the limit of {MAX_STATES}", n * m),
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
/// the cost and the drift formulas (and of both sections) are reported together.
fn models(
    cx: &Ctx<'_>,
    spec: &mut ScenarioFile,
    n: usize,
    found: &mut Collector,
) -> Option<Models> {
    let source = spec.source.as_ref();
    let game = found.take(game::build_game(cx, &mut spec.game, n, source));
    let m = game
        .as_ref()
        .map_or_else(|| game::declared_dim(&spec.game), |g| g.dim());
    let dynamics = found.take(dynamics::build_dynamics(cx, &spec.dynamics, n, m, source));
    Some((Arc::from(game?), Arc::from(dynamics?)))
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
    /// Sets the law's gains to `g` (μ only where the law has an observer).
    pub fn set_gains(&mut self, g: &crate::tune::TunedGains) {
        let a = &mut self.algorithm;
        (a.eps, a.alpha1, a.alpha2, a.alpha3) =
            (Some(g.eps), Some(g.alpha1), Some(g.alpha2), Some(g.alpha3));
        if g.mu.is_some() {
            a.mu = g.mu;
        }
    }
}
