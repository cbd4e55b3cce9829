//! Building `kind = "expr"` games and dynamics: compiling their formulas and mapping every
//! error to a span of the scenario text (file, line, column), all errors reported together.
//!
//! Spans: a second, lenient read of the text with `toml::Spanned` gives where each formula
//! string and each parameter value is; positions inside a string literal are offset from its
//! opening quote (escapes inside a formula would shift them; formulas need none).

use super::spec::{FormulaSpec, ParamSpec, Source};
use super::{Diagnostic, ScenarioError};
use crate::dynamics::{ExprDynamics, PlayerDynamics};
use crate::expr::compile::{Context, compile};
use crate::expr::{Node, ParamValue};
use crate::game::{ExprGame, Game};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use toml::Spanned;

#[derive(Deserialize, Default)]
struct SpanDoc {
    #[serde(default)]
    game: SpanSection,
    #[serde(default)]
    dynamics: SpanSection,
}

#[derive(Deserialize, Default)]
struct SpanSection {
    cost: Option<Spanned<toml::Value>>,
    costs: Option<Spanned<toml::Value>>,
    drift: Option<Spanned<toml::Value>>,
    params: Option<BTreeMap<String, Spanned<toml::Value>>>,
    unknown: Option<BTreeMap<String, Spanned<toml::Value>>>,
}

/// Where things are in the scenario text (empty when there is no text).
struct Spans<'a> {
    text: &'a str,
    doc: SpanDoc,
}

impl<'a> Spans<'a> {
    fn new(source: Option<&'a Source>) -> Self {
        let text = source.map_or("", |s| &s.text);
        Spans {
            text,
            doc: toml::from_str(text).unwrap_or_default(),
        }
    }

    /// Byte ranges of the contents of the string literals inside `span` (one for a string, one
    /// per element for an array of strings).
    fn literals(&self, span: Range<usize>) -> Vec<Range<usize>> {
        let bytes = self.text.as_bytes();
        let mut out = Vec::new();
        let mut i = span.start;
        while i < span.end.min(bytes.len()) {
            let q = bytes[i];
            if q == b'"' || q == b'\'' {
                let triple = bytes[i..].starts_with(if q == b'"' { b"\"\"\"" } else { b"'''" });
                let open = if triple { 3 } else { 1 };
                let start = i + open;
                let mut j = start;
                while j < bytes.len() {
                    if q == b'"' && bytes[j] == b'\\' {
                        j += 2;
                        continue;
                    }
                    if bytes[j] == q && (!triple || bytes[j..].starts_with(&[q, q, q])) {
                        break;
                    }
                    j += 1;
                }
                out.push(start..j.min(bytes.len()));
                i = j + open;
            } else if q == b'#' {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            } else {
                i += 1;
            }
        }
        out
    }

    /// The content spans of the formula strings of `section.field`.
    fn formulas(&self, section: &SpanSection, field: &str) -> Vec<Range<usize>> {
        let value = match field {
            "cost" => &section.cost,
            "costs" => &section.costs,
            _ => &section.drift,
        };
        value
            .as_ref()
            .map_or_else(Vec::new, |v| self.literals(v.span()))
    }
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
            }),
            diagnostics: self.diagnostics,
        })
    }
}

/// A parameter section: its key prefix, where its values are, and the values.
type ParamSource<'a> = (
    &'a str,
    Option<&'a BTreeMap<String, Spanned<toml::Value>>>,
    Option<&'a BTreeMap<String, ParamSpec>>,
);

/// Builds the parameter table (names sorted) of `params` then `unknown`, checking lengths.
fn param_table(
    report: &mut Report<'_>,
    spans: &[ParamSource<'_>],
    players: usize,
) -> (Vec<String>, Vec<ParamValue>) {
    let mut names = Vec::new();
    let mut values = Vec::new();
    for (section, located, table) in spans {
        for (name, spec) in table.iter().flat_map(|t| t.iter()) {
            let key = format!("{section}.{name}");
            let span = located.and_then(|m| m.get(name)).map_or(0..0, |s| s.span());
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
                ParamSpec::Drawn(_) => unreachable!("draws are resolved before formulas build"),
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
    fn start(&self) -> (Spans<'a>, Report<'a>) {
        (
            Spans::new(self.source),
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
    let (names, values) = param_table(
        &mut report,
        &[("game.params", spans.doc.game.params.as_ref(), params)],
        players,
    );
    let context = Context::Cost { players, dim };
    let (nodes, owner) = match (cost, costs) {
        (Some(c), None) => {
            let nodes = compile_all(
                &mut report,
                "game.cost",
                std::slice::from_ref(c),
                &spans.formulas(&spans.doc.game, "cost"),
                &context,
                &names,
            );
            (nodes, vec![0; players])
        }
        (None, Some(list)) => {
            let located = spans.formulas(&spans.doc.game, "costs");
            if list.len() != players {
                let at = spans.doc.game.costs.as_ref().map_or(0..0, |s| s.span());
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
        &[
            (
                "dynamics.params",
                spans.doc.dynamics.params.as_ref(),
                params,
            ),
            (
                "dynamics.unknown",
                spans.doc.dynamics.unknown.as_ref(),
                unknown,
            ),
        ],
        players,
    );
    let texts: Vec<String> = match drift {
        FormulaSpec::One(s) => vec![s.clone()],
        FormulaSpec::Many(v) => v.clone(),
    };
    if texts.len() != dim {
        let at = spans.doc.dynamics.drift.as_ref().map_or(0..0, |s| s.span());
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
    let located = spans.formulas(&spans.doc.dynamics, "drift");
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
        let spans = formula_spans(source, key);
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
        let spans = formula_spans(source, "dynamics.drift");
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

/// The spans of the formulas of `key` ("game.cost", "game.costs", "dynamics.drift").
pub(super) fn formula_spans(source: Option<&Source>, key: &str) -> Vec<Range<usize>> {
    let spans = Spans::new(source);
    match key {
        "game.cost" => spans.formulas(&spans.doc.game, "cost"),
        "game.costs" => spans.formulas(&spans.doc.game, "costs"),
        _ => spans.formulas(&spans.doc.dynamics, "drift"),
    }
}
