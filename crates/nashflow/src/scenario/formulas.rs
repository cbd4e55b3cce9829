//! Building `kind = "expr"` games and dynamics: compiling their formulas and mapping every
//! error to a span of the scenario text (file, line, column), all errors reported together.
//!
//! Spans: the parser records where each formula string and each parameter value is
//! ([`Spans`]); positions inside a formula are offset from the start of its contents (escapes
//! inside a formula would shift them; formulas need none).

use super::spec::{FormulaSpec, ParamSpec, Source, Spans};
use super::{Diagnostic, ScenarioError};
use crate::dynamics::{ExprDynamics, PlayerDynamics};
use crate::expr::compile::{Context, compile};
use crate::expr::{Node, ParamValue};
use crate::game::{ExprGame, Game};
use std::collections::BTreeMap;
use std::ops::Range;

/// The spans the parser recorded (none for a scenario without text).
fn spans_of(source: Option<&Source>) -> &Spans {
    static NONE: std::sync::OnceLock<Spans> = std::sync::OnceLock::new();
    source.map_or_else(|| NONE.get_or_init(Spans::default), |s| &s.spans)
}

/// Collects diagnostics against a source.
struct Report<'a> {
    source: Option<&'a Source>,
    file: &'a std::path::Path,
    diagnostics: Vec<Diagnostic>,
}

impl Report<'_> {
    fn push(&mut self, key: impl Into<String>, span: Range<usize>, message: impl Into<String>) {
        self.diagnostics.push(Diagnostic {
            key: key.into(),
            span,
            message: message.into(),
        });
    }

    fn finish(self) -> Result<(), ScenarioError> {
        if self.diagnostics.is_empty() {
            return Ok(());
        }
        Err(ScenarioError::Formula {
            origin: self.source.cloned().unwrap_or_else(|| Source {
                name: self.file.display().to_string(),
                text: "".into(),
                spans: Spans::default(),
            }),
            diagnostics: self.diagnostics,
        })
    }
}

/// A parameter section: its key prefix and its values.
type ParamSource<'a> = (&'a str, Option<&'a BTreeMap<String, ParamSpec>>);

/// Builds the parameter table (names sorted) of `params` then `unknown`, checking lengths.
fn param_table(
    report: &mut Report<'_>,
    spans: &Spans,
    sections: &[ParamSource<'_>],
    players: usize,
) -> (Vec<String>, Vec<ParamValue>) {
    let mut names = Vec::new();
    let mut values = Vec::new();
    for (section, table) in sections {
        for (name, spec) in table.iter().flat_map(|t| t.iter()) {
            let key = format!("{section}.{name}");
            let span = spans.at(&key);
            if names.contains(name) {
                report.push(&key, span, format!("`{name}` is defined twice"));
                continue;
            }
            let bad_name = name.is_empty()
                || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                || name.starts_with(|c: char| c.is_ascii_digit())
                || ["x", "N", "i", "t", "sum"].contains(&name.as_str());
            if bad_name {
                report.push(
                    &key,
                    span.clone(),
                    format!("`{name}` cannot be a parameter name"),
                );
            }
            let value = match spec {
                ParamSpec::Scalar(v) => ParamValue::Scalar(*v),
                ParamSpec::PerPlayer(v) => {
                    if v.len() != players {
                        report.push(
                            &key,
                            span,
                            format!("has {} values, expected one per player ({players}) or a single number", v.len()),
                        );
                    }
                    ParamValue::PerPlayer(v.clone())
                }
                ParamSpec::Drawn(_) | ParamSpec::Normal(_) => {
                    unreachable!("draws are resolved before formulas build")
                }
            };
            names.push(name.clone());
            values.push(value);
        }
    }
    (names, values)
}

/// Compiles formulas `texts` (with their content spans) under `key`.
fn compile_all(
    report: &mut Report<'_>,
    key: &str,
    texts: &[String],
    spans: &[Range<usize>],
    context: &Context,
    names: &[String],
) -> Vec<Node> {
    texts
        .iter()
        .enumerate()
        .map(|(idx, text)| {
            let k = if texts.len() > 1 {
                format!("{key}[{}]", idx + 1)
            } else {
                key.to_owned()
            };
            let base = spans.get(idx).map_or(0, |r| r.start);
            match compile(text, context, names) {
                Ok(node) => node,
                Err(errors) => {
                    for e in errors {
                        report.push(
                            &k,
                            base + e.span.start..base + e.span.end.max(e.span.start + 1),
                            e.message,
                        );
                    }
                    Node::Const(f64::NAN)
                }
            }
        })
        .collect()
}

/// Where the formulas come from and their sizes.
pub(super) struct Origin<'a> {
    /// The scenario file, for messages.
    pub file: &'a std::path::Path,
    /// Its text, for spans.
    pub source: Option<&'a Source>,
    /// N.
    pub players: usize,
    /// m.
    pub dim: usize,
}

impl<'a> Origin<'a> {
    /// The span index of the text and an empty report against it.
    fn start(&self) -> (&'a Spans, Report<'a>) {
        (
            spans_of(self.source),
            Report {
                source: self.source,
                file: self.file,
                diagnostics: Vec::new(),
            },
        )
    }
}

/// A formula game.
pub(super) fn expr_game(
    origin: &Origin<'_>,
    params: Option<&BTreeMap<String, ParamSpec>>,
    cost: Option<&String>,
    costs: Option<&Vec<String>>,
) -> Result<Box<dyn Game>, ScenarioError> {
    let (players, dim) = (origin.players, origin.dim);
    let (spans, mut report) = origin.start();
    let (names, values) = param_table(&mut report, spans, &[("game.params", params)], players);
    let context = Context::Cost { players, dim };
    let (nodes, owner) = match (cost, costs) {
        (Some(c), None) => {
            let nodes = compile_all(
                &mut report,
                "game.cost",
                std::slice::from_ref(c),
                &spans.formulas("game.cost"),
                &context,
                &names,
            );
            (nodes, vec![0; players])
        }
        (None, Some(list)) => {
            let located = spans.formulas("game.costs");
            if list.len() != players {
                let at = spans.at("game.costs");
                report.push(
                    "game.costs",
                    at,
                    format!(
                        "has {} formulas, expected one per player ({players})",
                        list.len()
                    ),
                );
            }
            let nodes = compile_all(&mut report, "game.costs", list, &located, &context, &names);
            let n = nodes.len();
            (
                nodes,
                (0..players).map(|i| i.min(n.saturating_sub(1))).collect(),
            )
        }
        _ => {
            report.push(
                "game",
                0..0,
                "give exactly one of `cost` (every player) and `costs` (one per player)",
            );
            (vec![Node::Const(f64::NAN)], vec![0; players])
        }
    };
    report.finish()?;
    Ok(Box::new(ExprGame::new(players, dim, nodes, owner, values)))
}

/// Formula dynamics.
pub(super) fn expr_dynamics(
    origin: &Origin<'_>,
    order: usize,
    params: Option<&BTreeMap<String, ParamSpec>>,
    unknown: Option<&BTreeMap<String, ParamSpec>>,
    drift: &FormulaSpec,
) -> Result<Box<dyn PlayerDynamics>, ScenarioError> {
    let (players, dim) = (origin.players, origin.dim);
    let (spans, mut report) = origin.start();
    let (names, values) = param_table(
        &mut report,
        spans,
        &[("dynamics.params", params), ("dynamics.unknown", unknown)],
        players,
    );
    let texts: Vec<String> = match drift {
        FormulaSpec::One(s) => vec![s.clone()],
        FormulaSpec::Many(v) => v.clone(),
    };
    if texts.len() != dim {
        let at = spans.at("dynamics.drift");
        report.push(
            "dynamics.drift",
            at,
            format!(
                "has {} formulas, expected one per component (m = {dim})",
                texts.len()
            ),
        );
    }
    let context = Context::Drift {
        players,
        dim,
        order,
    };
    let located = spans.formulas("dynamics.drift");
    let nodes = compile_all(
        &mut report,
        "dynamics.drift",
        &texts,
        &located,
        &context,
        &names,
    );
    report.finish()?;
    Ok(Box::new(ExprDynamics::new(order, players, nodes, values)))
}

/// A formula that evaluates to NaN or ±inf at the initial state is an error pointing at it:
/// the cost's gradient on the true initial profile, the drift at each player's initial state.
pub(super) fn check_initial_values(
    file: &std::path::Path,
    source: Option<&Source>,
    cl: &crate::closed_loop::DynClosedLoop,
    initial: &[f64],
    game_key: Option<&str>,
    drift: bool,
) -> Result<(), ScenarioError> {
    let l = *cl.layout();
    let (n, m) = (l.players(), l.dim());
    let mut report = Report {
        source,
        file,
        diagnostics: Vec::new(),
    };
    let x0: Vec<f64> = crate::graph::Player::all(n)
        .flat_map(|i| initial[l.decision(i)].to_vec())
        .collect();
    if let Some(key) = game_key {
        let spans = spans_of(source).formulas(key);
        for i in crate::graph::Player::all(n) {
            let view = crate::game::View::of_profile(i, &x0, m);
            let g = cl.game().gradient(&view);
            let j = cl.game().cost(&view);
            if !j.is_finite() || g.iter().any(|v| !v.is_finite()) {
                let idx = if key == "game.costs" { i.index() } else { 0 };
                let k = if key == "game.costs" {
                    format!("{key}[{i}]")
                } else {
                    key.to_owned()
                };
                let span = spans.get(idx).cloned().unwrap_or(0..0);
                report.push(
                    k,
                    span,
                    format!(
                        "evaluates to {j} (gradient {g:?}) for player {i} at the initial state"
                    ),
                );
                break;
            }
        }
    }
    if drift {
        let spans = spans_of(source).formulas("dynamics.drift");
        let mut f = vec![0.0; m];
        'players: for i in crate::graph::Player::all(n) {
            cl.dynamics()
                .drift_into(i, 0.0, &initial[l.plant(i)], &mut f);
            for (k, v) in f.iter().enumerate() {
                if !v.is_finite() {
                    let key = if m > 1 {
                        format!("dynamics.drift[{}]", k + 1)
                    } else {
                        "dynamics.drift".into()
                    };
                    let span = spans.get(k).cloned().unwrap_or(0..0);
                    report.push(
                        key,
                        span,
                        format!("evaluates to {v} for player {i} at the initial state"),
                    );
                    break 'players;
                }
            }
        }
    }
    report.finish()
}
