//! The serde types of the scenario file (the scenario format of the README). Unknown keys are errors everywhere.
//! Optional keys are `Option`s here; `scenario::build` fills them in, so the same types
//! serialise the resolved scenario.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A whole scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// `[scenario]`.
    pub scenario: MetaSpec,
    /// `[graph]`.
    pub graph: GraphSpec,
    /// `[game]`.
    pub game: GameSpec,
    /// `[dynamics]`.
    pub dynamics: DynamicsSpec,
    /// `[algorithm]`.
    pub algorithm: AlgorithmSpec,
    /// `[initial]`.
    pub initial: InitialSpec,
    /// `[simulation]`.
    pub simulation: SimulationSpec,
    /// `[output]` (optional: the defaults, a CSV trajectory without the estimates).
    #[serde(default)]
    pub output: OutputSpec,
    /// `[network]` (optional: without it, messages are continuous and instant, as in the
    /// paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkSpec>,
    /// `[controller]` (optional: without it, the controller is continuous, as in the paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerSpec>,
    /// The TOML text this was parsed from (for diagnostics that point into it), and its label.
    #[serde(skip)]
    pub source: Option<Source>,
}

/// The text a scenario was parsed from, for diagnostics with line and column.
#[derive(Clone, Debug, PartialEq)]
pub struct Source {
    /// How to call it in messages, e.g. the file name.
    pub name: String,
    /// The text.
    pub text: std::sync::Arc<str>,
    /// Where the values of the formula sections are in `text`, recorded by the parser.
    pub spans: Spans,
}

/// Byte ranges of the values of `[game]` and `[dynamics]` in a scenario's text, by dotted key
/// with 1-based entries (`game.costs[2]`, `dynamics.params.k`); a string's range is its
/// contents, without the quotes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Spans(BTreeMap<String, std::ops::Range<usize>>);

impl Spans {
    /// The spans `toml`'s parser records for the formula sections of `text` (an empty index
    /// if it does not parse).
    pub fn of(text: &str) -> Spans {
        let mut spans = Spans::default();
        if let Ok(doc) = toml::de::DeTable::parse(text) {
            for section in ["game", "dynamics"] {
                if let Some(value) = doc.get_ref().get(section) {
                    spans.record(text, section.to_owned(), value);
                }
            }
        }
        spans
    }

    fn record(&mut self, text: &str, key: String, value: &toml::Spanned<toml::de::DeValue<'_>>) {
        let span = value.span();
        match value.get_ref() {
            toml::de::DeValue::Table(table) => {
                for (name, v) in table {
                    self.record(text, format!("{key}.{}", name.get_ref()), v);
                }
            }
            toml::de::DeValue::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    self.record(text, format!("{key}[{}]", i + 1), v);
                }
            }
            toml::de::DeValue::String(_) => {
                self.0.insert(key, contents(&text[span.clone()], span));
                return;
            }
            _ => {}
        }
        self.0.insert(key, span);
    }

    /// The range of `key`'s value (`0..0` when unknown).
    pub fn at(&self, key: &str) -> std::ops::Range<usize> {
        self.0.get(key).cloned().unwrap_or(0..0)
    }

    /// The ranges of the formulas of `key`: one for a string, one per entry for a list.
    pub fn formulas(&self, key: &str) -> Vec<std::ops::Range<usize>> {
        if self.0.contains_key(&format!("{key}[1]")) {
            (1..)
                .map_while(|i| self.0.get(&format!("{key}[{i}]")).cloned())
                .collect()
        } else {
            self.0.get(key).cloned().into_iter().collect()
        }
    }
}

/// The contents of the string `literal` at `span`: inside its delimiters, without the newline
/// that may follow an opening `"""` or `'''`.
fn contents(literal: &str, span: std::ops::Range<usize>) -> std::ops::Range<usize> {
    let (open, close) = match literal.get(..3) {
        Some("\"\"\"" | "'''") => {
            let newline = ["\r\n", "\n"]
                .iter()
                .find(|nl| literal[3..].starts_with(**nl))
                .map_or(0, |nl| nl.len());
            (3 + newline, 3)
        }
        _ => (1, 1),
    };
    let start = (span.start + open).min(span.end);
    start..span.end.saturating_sub(close).max(start)
}

/// A parameter of a formula: one value for every player, or one per player (listed or drawn).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParamSpec {
    /// The same value for everyone.
    Scalar(f64),
    /// One value per player.
    PerPlayer(Vec<f64>),
    /// One value per player, drawn; the resolved scenario lists the values.
    Drawn(Draw),
    /// One value per player, drawn from a normal law (a Monte Carlo over the unknown w_i);
    /// the resolved scenario lists the values.
    Normal(NormalDraw),
}

/// `{ normal = [mean, std], seed = s }`: independent normal draws from a ChaCha8 stream
/// seeded with s (values in player order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalDraw {
    /// [mean, standard deviation], std ≥ 0.
    pub normal: [f64; 2],
    /// The seed.
    pub seed: u64,
}

/// `{ uniform = [lo, hi], seed = s }`: independent draws, uniform in [lo, hi], from a ChaCha8
/// stream seeded with s (one stream per key, values in player order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Draw {
    /// [lo, hi], lo ≤ hi.
    pub uniform: [f64; 2],
    /// The seed.
    pub seed: u64,
}

/// One value per player: listed, or drawn (the resolved scenario lists the values).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Values {
    /// The values, one per player.
    List(Vec<f64>),
    /// Drawn.
    Drawn(Draw),
}

/// N rows of m values: listed, or drawn row by row (the resolved scenario lists them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Rows {
    /// One row per player.
    Table(Vec<Vec<f64>>),
    /// Drawn, N·m values in player-major order.
    Drawn(Draw),
}

/// One formula, or one per component / player.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum FormulaSpec {
    /// A single formula.
    One(String),
    /// A list of formulas.
    Many(Vec<String>),
}

/// `[scenario]`: name (used for the output folder) and description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetaSpec {
    /// The name; letters, digits, `-`, `_` and `.` only.
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Unit of time for figure axes, e.g. `"s"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_unit: Option<String>,
    /// What a decision is, for figure axes, e.g. `"output power P_i"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision_label: Option<String>,
    /// Unit of the decisions, e.g. `"MW"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision_unit: Option<String>,
}

/// `[graph]`: `nodes` and exactly one of `edges`, `adjacency` and `generator`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    /// N.
    pub nodes: i64,
    /// A seeded generator; the resolved scenario replaces it by the edges it made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<GeneratorSpec>,
    /// Edges, `"j->i"` (i receives from j, weight 1) or `{ from, to, weight }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<Vec<EdgeSpec>>,
    /// Row i = receiver: a_ij.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adjacency: Option<Vec<Vec<f64>>>,
}

/// `graph.generator`, by `kind`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum GeneratorSpec {
    /// The directed ring 1→2→…→N→1 plus `chords` distinct random edges.
    Ring {
        /// Extra random edges (default 0).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        chords: Option<i64>,
        /// The seed of the chords.
        seed: u64,
        /// Edge weights: a number (default 1) or `{ uniform = [lo, hi], seed = s }`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        weight: Option<WeightSpec>,
    },
    /// Erdős–Rényi G(N, p), redrawn until strongly connected.
    ErdosRenyi {
        /// Edge probability.
        p: f64,
        /// The seed.
        seed: u64,
        /// Edge weights: a number (default 1) or `{ uniform = [lo, hi], seed = s }`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        weight: Option<WeightSpec>,
    },
    /// Edges from a CSV file with columns `from,to[,weight]` (1-based, header optional); the
    /// path is relative to the scenario file.
    Csv {
        /// The CSV file.
        path: String,
    },
}

/// `weight` of a generator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum WeightSpec {
    /// Every edge the same.
    Fixed(f64),
    /// Drawn per edge.
    Drawn(Draw),
}

/// One edge of `graph.edges`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum EdgeSpec {
    /// `"j->i"`.
    Arrow(String),
    /// `{ from = j, to = i, weight = a_ij }`.
    Weighted(WeightedEdge),
}

/// `{ from, to, weight }` (weight defaults to 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightedEdge {
    /// Sender j (1-based).
    pub from: i64,
    /// Receiver i (1-based).
    pub to: i64,
    /// a_ij > 0; default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f64>,
}

/// `[game]`, by `kind`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum GameSpec {
    /// J_i = (a_i + b_i x_i + c_i x_i²) − p(Σ_j x_j)·x_i, p(s) = p0 − p1·s.
    Market {
        /// N.
        players: i64,
        /// m (default 1; each component an independent market).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        dim: Option<i64>,
        /// The cost coefficients.
        cost: MarketCostSpec,
        /// The price.
        price: MarketPriceSpec,
    },
    /// J_i = ½ xᵀ Q_i x + q_iᵀ x over the full profile.
    Quadratic {
        /// N.
        players: i64,
        /// m.
        dim: i64,
        /// Q_1..Q_N, each Nm × Nm, symmetric.
        #[serde(rename = "Q")]
        q_mat: Vec<Vec<Vec<f64>>>,
        /// q_1..q_N, each of length Nm.
        q: Vec<Vec<f64>>,
    },
    /// Costs written as formulas (see `crate::expr`).
    Expr {
        /// N.
        players: i64,
        /// m (default 1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        dim: Option<i64>,
        /// Named parameters: a scalar, or one value per player.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        params: Option<BTreeMap<String, ParamSpec>>,
        /// One cost formula for every player.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cost: Option<String>,
        /// One cost formula per player.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        costs: Option<Vec<String>>,
    },
    /// J_i = 1/(2N)‖x_i − 2 d_i‖² + (1/N) x_iᵀ Σ_j x_j.
    Formation {
        /// N.
        players: i64,
        /// m (default: the length of the offsets).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        dim: Option<i64>,
        /// d_1..d_N.
        offsets: Vec<Vec<f64>>,
    },
}

/// `game.cost` of the market game.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarketCostSpec {
    /// a_i.
    pub a: Values,
    /// b_i.
    pub b: Values,
    /// c_i.
    pub c: Values,
}

/// `game.price` of the market game.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarketPriceSpec {
    /// p0.
    pub p0: f64,
    /// p1.
    pub p1: f64,
}

/// `[dynamics]`, by `kind`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum DynamicsSpec {
    /// x_i^(n) = u_i.
    Integrator {
        /// n ≥ 1.
        order: i64,
    },
    /// A drift written as formulas: x^(n) = f(x, x1, …, t) + u.
    Expr {
        /// n ≥ 1.
        order: i64,
        /// Named parameters: a scalar, or one value per player.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        params: Option<BTreeMap<String, ParamSpec>>,
        /// The paper's unknown w_i: the plant has them, the controller never reads them.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        unknown: Option<BTreeMap<String, ParamSpec>>,
        /// The drift: one formula (m = 1) or one per component.
        drift: FormulaSpec,
    },
    /// Example 1's vehicles: ṗ = v, v̇ = −(ρ A C_d/2m)·drag(v) − d_m/m + u, per axis.
    Vehicle {
        /// Must be 2 if given.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        order: Option<i64>,
        /// signed (default: c·v·|v|) | paper (c·v², as printed).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        drag: Option<DragSpec>,
        /// ρ in kg/m³, default 1.225.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        air_density: Option<f64>,
        /// One entry per player.
        players: Vec<VehicleSpec>,
    },
}

/// `dynamics.drag`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DragSpec {
    /// c·v·|v|.
    Signed,
    /// c·v².
    Paper,
}

/// One vehicle of `dynamics.players` (`tab.veh`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// m_i, kg.
    pub mass: f64,
    /// A_i, m².
    pub area: f64,
    /// C_di.
    pub drag_coeff: f64,
    /// d_mi, N.
    pub mech_drag: f64,
}

/// `algorithm.kind`: the paper's two laws, or one of the laws of
/// [`crate::control::registry::LAWS`] by its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(into = "String")]
pub enum AlgorithmKind {
    /// The state-based law (s.al).
    State,
    /// The output-based law (o.al).
    Output,
    /// A law of the registry, by its name (`"consensus-gradient"`, …).
    Registered(&'static str),
}

impl AlgorithmKind {
    /// Its name in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            AlgorithmKind::State => "state",
            AlgorithmKind::Output => "output",
            AlgorithmKind::Registered(kind) => kind,
        }
    }
}

impl TryFrom<String> for AlgorithmKind {
    type Error = String;

    fn try_from(kind: String) -> Result<Self, String> {
        match kind.as_str() {
            "state" => Ok(AlgorithmKind::State),
            "output" => Ok(AlgorithmKind::Output),
            other => match crate::control::registry::find(other) {
                Some(entry) => Ok(AlgorithmKind::Registered(entry.kind)),
                None => {
                    let known: Vec<String> = ["state", "output"]
                        .into_iter()
                        .chain(crate::control::LAWS.iter().map(|e| e.kind))
                        .map(|k| format!("`{k}`"))
                        .collect();
                    Err(format!(
                        "unknown variant `{other}`, expected one of {}",
                        known.join(", ")
                    ))
                }
            },
        }
    }
}

impl<'de> Deserialize<'de> for AlgorithmKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let kind = String::deserialize(d)?;
        AlgorithmKind::try_from(kind).map_err(serde::de::Error::custom)
    }
}

impl From<AlgorithmKind> for String {
    fn from(kind: AlgorithmKind) -> String {
        kind.name().to_owned()
    }
}

/// `[algorithm]`. Which keys a law needs and takes depends on its kind: the paper's two take
/// α1, α2, α3, ε and k (and μ, β for the output law); the others, the keys of their entry in
/// [`crate::control::registry::LAWS`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgorithmSpec {
    /// state | output | a registered law's name.
    pub kind: AlgorithmKind,
    /// How a first-order law drives players of order n: `direct` | `cascade`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub apply: Option<String>,
    /// α1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha1: Option<f64>,
    /// α2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha2: Option<f64>,
    /// α3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha3: Option<f64>,
    /// ε.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps: Option<f64>,
    /// k_1..k_{n−1}; default from (s+1)^{n−1}.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<Vec<f64>>,
    /// μ (output law).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    /// β_1..β_n (output law); default from (s+1)^n.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<Vec<f64>>,
}

/// `initial.estimates`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimateStart {
    /// x̂(0) = 0.
    Zero,
    /// x̂(0) = 1_N ⊗ x(0).
    True,
}

/// `[initial]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// x_i(0), one row of m values per player (or drawn).
    pub x: Rows,
    /// x^(l)(0) for l = 1..n−1, each N rows of m values; default zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub derivatives: Option<Vec<Vec<Vec<f64>>>>,
    /// y_i(0), N rows of m values; default zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<Vec<Vec<f64>>>,
    /// zero (default) | true.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimates: Option<EstimateStart>,
    /// Output law only: measured (default: z(0) = x(0), z^(l)(0) = 0) | zero (z(0) = 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<ObserverStart>,
}

/// `initial.observer`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObserverStart {
    /// z(0) = x(0), z^(l)(0) = 0.
    Measured,
    /// z^(l)(0) = 0 for every l (the observer peaks).
    Zero,
}

/// `[simulation]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Final time, > 0.
    pub t_end: f64,
    /// auto (default) | tsit45 | bdf | esdirk34 | tr_bdf2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<String>,
    /// Relative tolerance, default 1e-8.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtol: Option<f64>,
    /// Absolute tolerance, default 1e-10.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
    /// Output grid points, default 2001.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<i64>,
    /// Cap on integrator steps, default 10 000 000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<i64>,
    /// The run stops as diverged when any state entry exceeds this in absolute value; default
    /// 1e10 · max(1, max |initial state entry|).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub divergence_bound: Option<f64>,
}

/// `[output]`: how the trajectory is written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// `"csv"` (default: `trajectory.csv`) or `"npy"` (one NumPy file per array).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
    /// Record every player's estimates x̂ too, (T, N, N, m); default false.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimates: Option<bool>,
}

/// `[network]`: how messages travel (module `sampled`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSpec {
    /// T_s > 0: every player broadcasts every T_s.
    pub period: f64,
    /// When in the period each player sends; default `"aligned"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<PhaseSpec>,
    /// Transport delay τ ≥ 0 in seconds, or drawn per message; default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay: Option<DelaySpec>,
    /// Loss per message and link; default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<LossSpec>,
    /// Gaussian noise on every transmitted value; default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSpec>,
    /// Transmitted values rounded to the nearest multiple of q > 0; default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quantise: Option<f64>,
    /// A switching topology: `[graph]` from t = 0, then each entry's graph from its `at`
    /// (generators resolve to their edges); default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Vec<ScheduleEntrySpec>>,
    /// With a schedule: it starts again every `schedule_period` seconds (every `at` below
    /// it); default: the last graph stays.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule_period: Option<f64>,
}

/// One entry of `network.schedule`: from `at` on, the graph given as in `[graph]` (without
/// `nodes`: N is the scenario's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleEntrySpec {
    /// The switching time, > 0 and after the previous entry's.
    pub at: f64,
    /// A seeded generator; the resolved scenario replaces it by the edges it made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<GeneratorSpec>,
    /// Edges, `"j->i"` or `{ from, to, weight }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<Vec<EdgeSpec>>,
    /// Row i = receiver: a_ij.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adjacency: Option<Vec<Vec<f64>>>,
}

/// `network.phase`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "network.phase must be \"aligned\", \"staggered\", one phase per player, or { uniform = [lo, hi], seed }"
)]
pub enum PhaseSpec {
    /// `"aligned"` (every player at j·T_s) or `"staggered"` ((k − 1)·T_s/N).
    Named(String),
    /// φ_k per player, in [0, T_s] (what a drawn phase resolves to).
    List(Vec<f64>),
    /// Drawn uniformly per player.
    Drawn(Draw),
}

/// `network.delay`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "network.delay must be a delay in seconds, or { uniform = [lo, hi], seed }"
)]
pub enum DelaySpec {
    /// τ for every message.
    Fixed(f64),
    /// Drawn per message.
    Drawn(Draw),
}

/// `network.loss`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, try_from = "LossFields")]
pub enum LossSpec {
    /// `{ p, seed }`: each transmission lost with probability p.
    Bernoulli {
        /// Probability in [0, 1].
        p: f64,
        /// Seed of the draws.
        seed: u64,
    },
    /// `{ gilbert = { p_bad, p_good, loss_bad }, seed }`: a two-state chain per link.
    Gilbert {
        /// The chain.
        gilbert: GilbertSpec,
        /// Seed of the draws.
        seed: u64,
    },
}

/// `network.loss` as written, every field optional, so that what is wrong is named.
#[derive(Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "network.loss must be { p, seed } or { gilbert = { p_bad, p_good, loss_bad }, seed }"
)]
struct LossFields {
    p: Option<f64>,
    gilbert: Option<GilbertFields>,
    seed: Option<i64>,
}

/// `network.loss.gilbert` as written.
#[derive(Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "network.loss.gilbert must be { p_bad, p_good, loss_bad }"
)]
struct GilbertFields {
    p_bad: Option<f64>,
    p_good: Option<f64>,
    loss_bad: Option<f64>,
}

impl TryFrom<LossFields> for LossSpec {
    type Error = String;

    fn try_from(f: LossFields) -> Result<Self, String> {
        const FORMS: &str = "{ p, seed } or { gilbert = { p_bad, p_good, loss_bad }, seed }";
        let seed = match f.seed {
            None => {
                return Err(format!(
                    "network.loss needs its seed (every draw has one): {FORMS}"
                ));
            }
            Some(s) => u64::try_from(s)
                .map_err(|_| format!("network.loss.seed = {s}: a seed is an integer ≥ 0"))?,
        };
        match (f.p, f.gilbert) {
            (Some(p), None) => Ok(LossSpec::Bernoulli { p, seed }),
            (None, Some(g)) => {
                let field = |v: Option<f64>, name: &str| {
                    v.ok_or_else(|| {
                        format!(
                            "network.loss.gilbert needs {name} (it has p_bad, p_good and loss_bad)"
                        )
                    })
                };
                let gilbert = GilbertSpec {
                    p_bad: field(g.p_bad, "p_bad")?,
                    p_good: field(g.p_good, "p_good")?,
                    loss_bad: field(g.loss_bad, "loss_bad")?,
                };
                Ok(LossSpec::Gilbert { gilbert, seed })
            }
            (Some(_), Some(_)) => Err("network.loss has both p and gilbert: give one".into()),
            (None, None) => Err(format!("network.loss needs p or gilbert: {FORMS}")),
        }
    }
}

/// The Gilbert–Elliott chain of `network.loss`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GilbertSpec {
    /// P(good → bad) per transmission.
    pub p_bad: f64,
    /// P(bad → good) per transmission.
    pub p_good: f64,
    /// Loss probability in the bad state.
    pub loss_bad: f64,
}

/// `network.noise`: `{ std, seed }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation ≥ 0.
    pub std: f64,
    /// Seed of the draws.
    pub seed: u64,
}

/// `[controller]`: a digital controller loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// T_c > 0.
    pub period: f64,
    /// `"euler"` or `"exact"` (required: they behave very differently at high gains).
    pub method: String,
}

/// A count given in code, for a key that TOML holds as an integer (values beyond `i64` are
/// refused by validation like any out-of-range count).
fn count(n: usize) -> i64 {
    i64::try_from(n).unwrap_or(i64::MAX)
}

impl GraphSpec {
    /// `nodes` players and the edges `(from, to)` (1-based, `to` receives from `from`, weight 1).
    pub fn from_arrows(nodes: usize, arrows: &[(usize, usize)]) -> GraphSpec {
        GraphSpec {
            nodes: count(nodes),
            generator: None,
            edges: Some(
                arrows
                    .iter()
                    .map(|(from, to)| EdgeSpec::Arrow(format!("{from}->{to}")))
                    .collect(),
            ),
            adjacency: None,
        }
    }

    /// `nodes` players and the weighted edges `(from, to, a_ij)` (1-based).
    pub fn from_weighted(nodes: usize, edges: &[(usize, usize, f64)]) -> GraphSpec {
        GraphSpec {
            nodes: count(nodes),
            generator: None,
            edges: Some(
                edges
                    .iter()
                    .map(|&(from, to, weight)| {
                        EdgeSpec::Weighted(WeightedEdge {
                            from: count(from),
                            to: count(to),
                            weight: Some(weight),
                        })
                    })
                    .collect(),
            ),
            adjacency: None,
        }
    }

    /// The directed ring 1→2→…→N→1 plus `chords` random edges drawn from `seed`.
    pub fn ring(nodes: usize, chords: usize, seed: u64) -> GraphSpec {
        GraphSpec {
            nodes: count(nodes),
            generator: Some(GeneratorSpec::Ring {
                chords: Some(count(chords)),
                seed,
                weight: None,
            }),
            edges: None,
            adjacency: None,
        }
    }
}

impl GameSpec {
    /// The market game (m = 1) with cost coefficients a, b, c (one per player) and the price
    /// p(s) = p0 − p1·s.
    pub fn market(a: Vec<f64>, b: Vec<f64>, c: Vec<f64>, p0: f64, p1: f64) -> GameSpec {
        GameSpec::Market {
            players: count(a.len()),
            dim: None,
            cost: MarketCostSpec {
                a: Values::List(a),
                b: Values::List(b),
                c: Values::List(c),
            },
            price: MarketPriceSpec { p0, p1 },
        }
    }

    /// The formation game with offsets d_1..d_N (m is their length).
    pub fn formation(offsets: Vec<Vec<f64>>) -> GameSpec {
        GameSpec::Formation {
            players: count(offsets.len()),
            dim: None,
            offsets,
        }
    }

    /// The quadratic game J_i = ½ xᵀ Q_i x + q_iᵀ x, one Q_i and q_i per player.
    pub fn quadratic(dim: usize, q_mat: Vec<Vec<Vec<f64>>>, q: Vec<Vec<f64>>) -> GameSpec {
        GameSpec::Quadratic {
            players: count(q.len()),
            dim: count(dim),
            q_mat,
            q,
        }
    }

    /// One cost formula for all `players`, decisions in R^`dim`, with named parameters.
    pub fn formula(
        players: usize,
        dim: usize,
        cost: impl Into<String>,
        params: BTreeMap<String, ParamSpec>,
    ) -> GameSpec {
        GameSpec::Expr {
            players: count(players),
            dim: Some(count(dim)),
            params: (!params.is_empty()).then_some(params),
            cost: Some(cost.into()),
            costs: None,
        }
    }
}

impl DynamicsSpec {
    /// x_i^(n) = u_i.
    pub fn integrator(order: usize) -> DynamicsSpec {
        DynamicsSpec::Integrator {
            order: count(order),
        }
    }

    /// x_i^(n) = f(x_i, …, x_i^(n−1), t) + u_i, one drift formula per component.
    pub fn formula(order: usize, drift: Vec<String>) -> DynamicsSpec {
        DynamicsSpec::Expr {
            order: count(order),
            params: None,
            unknown: None,
            drift: FormulaSpec::Many(drift),
        }
    }
}

impl AlgorithmSpec {
    fn with_gains(kind: AlgorithmKind, g: crate::control::Gains, mu: Option<f64>) -> Self {
        AlgorithmSpec {
            kind,
            apply: None,
            alpha1: Some(g.alpha1),
            alpha2: Some(g.alpha2),
            alpha3: Some(g.alpha3),
            eps: Some(g.eps),
            k: None,
            mu,
            beta: None,
        }
    }

    /// The state-based law (s.al) with gains `g` (k from (s+1)^{n−1}).
    pub fn state(g: crate::control::Gains) -> AlgorithmSpec {
        AlgorithmSpec::with_gains(AlgorithmKind::State, g, None)
    }

    /// The output-based law (o.al) with gains `g` and observer gain `mu` (β from (s+1)^n).
    pub fn output(g: crate::control::Gains, mu: f64) -> AlgorithmSpec {
        AlgorithmSpec::with_gains(AlgorithmKind::Output, g, Some(mu))
    }
}

impl InitialSpec {
    /// x_i(0) = `x[i]`, everything else at its default (zero derivatives, y and estimates).
    pub fn at(x: Vec<Vec<f64>>) -> InitialSpec {
        InitialSpec {
            x: Rows::Table(x),
            derivatives: None,
            y: None,
            estimates: None,
            observer: None,
        }
    }
}

impl SimulationSpec {
    /// Simulate to `t_end`, every other setting at its default.
    pub fn until(t_end: f64) -> SimulationSpec {
        SimulationSpec {
            t_end,
            solver: None,
            rtol: None,
            atol: None,
            samples: None,
            max_steps: None,
            divergence_bound: None,
        }
    }
}
