//! The TOML scenario format (see the README): strict parse → overrides → resolve → validate
//! and build, into a [`Problem`].
//!
//! 1. [`parse`] reads the text (unknown keys and wrong types are errors with line and column,
//!    from `toml`), applies `--set KEY=VALUE` overrides, and rejects NaN/inf literals naming
//!    their key;
//! 2. [`resolve`] fills in every default that does not depend on other values, in one place;
//! 3. [`build`](Problem::build) validates each section in its own module (sizes, ranges,
//!    Hurwitz polynomials, strong connectivity), records the values derived from others (k,
//!    β, draws, generated edges, the method `auto` picks), and assembles the closed loop, the
//!    initial state and the simulation settings. Every error is collected and reported at
//!    once.
//!
//! Errors carry the file and the dotted key (1-based entries, e.g. `initial.x[3]`).

mod algorithm;
mod context;
mod draw;
mod dynamics;
mod formulas;
mod game;
mod graph;
mod initial;
mod law_choice;
mod locate;
mod problem;
pub mod resolve;
mod sampling;
mod simulation;
pub mod spec;

pub use crate::closed_loop::DynClosedLoop;
pub use dynamics::MAX_ORDER;
pub use law_choice::{LawChoice, distinct_laws};
pub use locate::{Location, key_at, key_line};
pub use problem::{MAX_PLAYERS, MAX_STATES, Problem, ProblemBuilder};
pub use simulation::{MAX_RECORDED, OutputFormat};
pub use spec::ScenarioFile;

use std::path::{Path, PathBuf};

/// A scenario that cannot be used, with where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("{file}: cannot read: {message}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        message: String,
    },
    /// TOML syntax, an unknown key or a wrong type (the message has line and column).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// toml's message, with the location and the offending key.
        message: String,
    },
    /// A value that is wrong given the rest of the scenario.
    #[error("{file}: `{key}`: {message}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The dotted key.
        key: String,
        /// What is wrong.
        message: String,
        /// The typed error of the layer that refused the value (a graph, gains, a
        /// polynomial…), when one did; `message` is its text. Not a `#[source]`, so that
        /// printing the error chain does not say the same thing twice.
        cause: Option<Box<crate::Error>>,
    },
    /// More than one error, each as it would be alone, in the order found.
    #[error("{}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n"))]
    Several(Vec<ScenarioError>),
    /// Errors inside formulas (or their parameters), each at a place in the scenario text.
    #[error("{}", render_diagnostics(origin, diagnostics))]
    Formula {
        /// The text the spans point into.
        origin: spec::Source,
        /// Every error found, in order.
        diagnostics: Vec<Diagnostic>,
    },
    /// A malformed `--set`.
    #[error("--set {argument}: {message}")]
    Override {
        /// The argument as given.
        argument: String,
        /// What is wrong.
        message: String,
    },
}

/// One error at a byte span of a scenario's text.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// The dotted key, e.g. `game.cost`.
    pub key: String,
    /// Byte range in the scenario text.
    pub span: std::ops::Range<usize>,
    /// What is wrong.
    pub message: String,
}

/// 1-based line and column (in characters) of byte `offset` of `text`.
/// # Examples
///
/// ```
/// assert_eq!(nashflow::scenario::line_column("a = 1\nb = 2", 6), (2, 1));
/// ```
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

fn render_diagnostics(source: &spec::Source, diagnostics: &[Diagnostic]) -> String {
    diagnostics
        .iter()
        .map(|d| {
            let (line, col) = line_column(&source.text, d.span.start);
            format!("{}:{line}:{col}: `{}`: {}", source.name, d.key, d.message)
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The largest scenario file read, in bytes.
pub const MAX_SCENARIO_BYTES: u64 = 16 << 20;

/// The largest edge-list CSV read, in bytes.
pub const MAX_CSV_BYTES: u64 = 256 << 20;

/// Reads the UTF-8 text of the regular file at `path`, refusing more than `limit` bytes
/// before reading them (and anything but a regular file before opening it: a FIFO would
/// block, a device never end).
///
/// # Errors
/// The message says why: not a regular file, too large, unreadable or not UTF-8.
pub fn read_text(path: &Path, limit: u64) -> Result<String, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    if meta.len() > limit {
        return Err(format!(
            "{} bytes, above the limit of {limit} bytes",
            meta.len()
        ));
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(limit + 1).read_to_end(&mut bytes))
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > limit {
        return Err(format!("more than the limit of {limit} bytes")); // it grew since
    }
    String::from_utf8(bytes).map_err(|_| "stream did not contain valid UTF-8".into())
}

/// Reads and parses a scenario file, applying `overrides` (`KEY=VALUE`, dotted keys).
///
/// # Errors
/// A file that cannot be read (or is not a regular file, or is above
/// [`MAX_SCENARIO_BYTES`]), bad TOML or a bad override.
pub fn load(path: &Path, overrides: &[String]) -> Result<ScenarioFile, ScenarioError> {
    parse(&read_scenario(path)?, path, overrides)
}

/// The text of the scenario file at `path`, bounded by [`MAX_SCENARIO_BYTES`].
fn read_scenario(path: &Path) -> Result<String, ScenarioError> {
    read_text(path, MAX_SCENARIO_BYTES).map_err(|message| ScenarioError::Io {
        file: path.to_owned(),
        message,
    })
}

/// Parses scenario text (`file` is for messages), applying `overrides`.
pub fn parse(text: &str, file: &Path, overrides: &[String]) -> Result<ScenarioFile, ScenarioError> {
    parse_edited(text, file, overrides, None)
}

/// [`load`] for the law `law` in place of the file's: `algorithm.kind` (and `apply`) set after
/// the overrides, and the keys of `[algorithm]` and `[initial]` the law does not read left out
/// ([`LawChoice`]), so that one scenario runs under several laws (`nashflow compare --laws`).
///
/// # Errors
/// As [`load`].
pub fn load_for_law(
    path: &Path,
    overrides: &[String],
    law: &LawChoice,
) -> Result<ScenarioFile, ScenarioError> {
    let text = read_scenario(path)?;
    parse_edited(&text, path, overrides, Some(&|t| law.rewrite(t)))
}

/// [`parse`] of scenario text for the law `law` (see [`load_for_law`]).
pub(crate) fn parse_for_law(
    text: &str,
    file: &Path,
    law: &LawChoice,
) -> Result<ScenarioFile, ScenarioError> {
    parse_edited(text, file, &[], Some(&|t| law.rewrite(t)))
}

/// [`parse`], then `edit` applied to the table after the overrides.
fn parse_edited(
    text: &str,
    file: &Path,
    overrides: &[String],
    edit: Option<&dyn Fn(&mut toml::Table)>,
) -> Result<ScenarioFile, ScenarioError> {
    let parse_err = |e: toml::de::Error, suffix: &str| ScenarioError::Parse {
        file: file.to_owned(),
        message: format!("{}{suffix}", clip_lines(e.to_string().trim_end())),
    };
    // Parse the text as written first, so that errors point into the file.
    let mut table: toml::Table = toml::from_str(text).map_err(|e| parse_err(e, ""))?;
    let direct: Result<ScenarioFile, _> = toml::from_str(text);
    let name = file.display().to_string();
    if overrides.is_empty() && edit.is_none() {
        let mut spec = direct.map_err(|e| parse_err(e, ""))?;
        reject_non_finite(&toml::Value::Table(table), "", file)?;
        spec.source = Some(spec::Source {
            name,
            text: text.into(),
            spans: spec::Spans::of(text),
        });
        return Ok(spec);
    }
    for arg in overrides {
        apply_override(&mut table, arg)?;
    }
    if let Some(edit) = edit {
        edit(&mut table);
    }
    reject_non_finite(&toml::Value::Table(table.clone()), "", file)?;
    let merged = toml::to_string(&table).map_err(|e| ScenarioError::Parse {
        file: file.to_owned(),
        message: e.to_string(),
    })?;
    let mut spec: ScenarioFile = toml::from_str(&merged)
        .map_err(|e| parse_err(e, "\n(in the scenario after applying --set overrides)"))?;
    spec.source = Some(spec::Source {
        name: format!("{name} (after --set overrides)"),
        spans: spec::Spans::of(&merged),
        text: merged.into(),
    });
    Ok(spec)
}

/// The most dotted parts a `--set` key may have (scenario keys have at most 4).
const MAX_KEY_DEPTH: usize = 16;

/// `text` with every line cut to [`MAX_LINE`] characters: toml quotes the offending line,
/// which in a hostile file can be megabytes long.
fn clip_lines(text: &str) -> String {
    text.lines()
        .map(|line| match line.char_indices().nth(MAX_LINE) {
            Some((cut, _)) => format!("{} …", &line[..cut]),
            None => line.to_owned(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The longest line of a parse error shown, in characters.
const MAX_LINE: usize = 240;

/// Applies one `KEY=VALUE`: VALUE is a TOML value (`10`, `1e-6`, `"bdf"`, `[1, 2]`), or a bare
/// word taken as a string (`bdf`).
fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ScenarioError> {
    let err = |message: String| ScenarioError::Override {
        argument: arg.to_owned(),
        message,
    };
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected KEY=VALUE, e.g. algorithm.eps=10".into()))?;
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(err(format!(
            "`{key}` is not a dotted key like simulation.t_end"
        )));
    }
    if parts.len() > MAX_KEY_DEPTH {
        return Err(err(format!(
            "the key has {} parts, more than the {MAX_KEY_DEPTH} any scenario key has",
            parts.len()
        )));
    }
    let raw = raw.trim();
    if raw.contains(['\n', '\r']) {
        return Err(err("the value must be on one line".into()));
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) if t.len() == 1 => t.remove("v").expect("parsed key"),
        Ok(_) => return Err(err(format!("{raw:?} is more than one value"))),
        Err(_) => toml::Value::String(raw.to_owned()),
    };
    let (last, sections) = parts.split_last().expect("non-empty");
    let mut node = table;
    for (depth, part) in sections.iter().enumerate() {
        let entry = node
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = entry
            .as_table_mut()
            .ok_or_else(|| err(format!("`{}` is not a table", parts[..=depth].join("."))))?;
    }
    node.insert(last.to_string(), value);
    Ok(())
}

/// NaN and infinities are valid TOML but never valid here.
fn reject_non_finite(value: &toml::Value, key: &str, file: &Path) -> Result<(), ScenarioError> {
    match value {
        toml::Value::Float(f) if !f.is_finite() => Err(ScenarioError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            message: format!("{f} is not allowed: every number must be finite"),
            cause: None,
        }),
        toml::Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, v)| reject_non_finite(v, &format!("{key}[{}]", i + 1), file)),
        toml::Value::Table(t) => t.iter().try_for_each(|(k, v)| {
            let child = if key.is_empty() {
                k.clone()
            } else {
                format!("{key}.{k}")
            };
            reject_non_finite(v, &child, file)
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[scenario]
name = "t"
[graph]
nodes = 2
edges = ["1->2", "2->1"]
[game]
kind = "market"
players = 2
cost = { a = [0, 0], b = [1, 2], c = [1, 1] }
price = { p0 = 10.0, p1 = 0.1 }
[dynamics]
kind = "integrator"
order = 2
[algorithm]
kind = "state"
alpha1 = 1.0
alpha2 = 1.0
alpha3 = 1.0
eps = 1.0
[initial]
x = [[1.0], [2.0]]
[simulation]
t_end = 1.0
"#;

    fn p(text: &str, overrides: &[&str]) -> Result<ScenarioFile, ScenarioError> {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        parse(text, Path::new("s.toml"), &o)
    }

    /// Every `seed` of the scenario, nested at any depth, moves by the offset (and the draws
    /// are made anew); a scenario without seeds has nothing to re-seed.
    #[test]
    fn reseeding_offsets_every_seed_and_redraws() {
        let text = MINIMAL.replace(
            "t_end = 1.0",
            "t_end = 1.0\n[network]\nperiod = 0.1\nloss = { p = 0.2, seed = 1 }\nphase = { uniform = [0.0, 0.1], seed = 7 }",
        );
        let problem = Problem::build(
            parse(&text, Path::new("s.toml"), &[]).unwrap(),
            Path::new("s.toml"),
        )
        .unwrap();
        let again = problem.reseeded(3).unwrap().unwrap();
        let net = |p: &Problem| p.sim().sampling.network.clone().unwrap();
        assert!(matches!(
            net(&again).loss,
            crate::sampled::Loss::Bernoulli { seed: 4, .. }
        ));
        assert_ne!(
            net(&again).phase,
            net(&problem).phase,
            "the phases are drawn anew"
        );
        let same = problem.reseeded(0).unwrap().unwrap();
        assert_eq!(net(&same), net(&problem));
        let plain = Problem::from_toml(MINIMAL).unwrap();
        assert!(plain.reseeded(1).is_none());
    }

    #[test]
    fn unknown_keys_are_rejected_with_their_name() {
        let bad = MINIMAL.replace("eps = 1.0", "eps = 1.0\nepsilon = 2.0");
        let msg = p(&bad, &[]).unwrap_err().to_string();
        assert!(msg.contains("epsilon") && msg.contains("s.toml"), "{msg}");
        let bad = MINIMAL.replace("order = 2", "order = 2\nfoo = 1");
        let msg = p(&bad, &[]).unwrap_err().to_string();
        assert!(msg.contains("foo"), "{msg}");
    }

    #[test]
    fn nan_is_rejected_with_its_key() {
        let bad = MINIMAL.replace("c = [1, 1]", "c = [1, nan]");
        let msg = p(&bad, &[]).unwrap_err().to_string();
        assert!(msg.contains("game.cost.c[2]"), "{msg}");
    }

    #[test]
    fn overrides_set_scalars_and_create_keys() {
        let s = p(
            MINIMAL,
            &[
                "algorithm.eps=10",
                "simulation.solver=bdf",
                "algorithm.k=[2.0]",
            ],
        )
        .unwrap();
        assert_eq!(s.algorithm.eps, Some(10.0));
        assert_eq!(s.simulation.solver.as_deref(), Some("bdf"));
        assert_eq!(s.algorithm.k, Some(vec![2.0]));
        let msg = p(MINIMAL, &["algorithm.epz=10"]).unwrap_err().to_string();
        assert!(msg.contains("epz") && msg.contains("--set"), "{msg}");
        assert!(p(MINIMAL, &["noequals"]).is_err());
    }

    #[test]
    fn every_independent_error_is_reported_at_once() {
        let bad = MINIMAL
            .replace("name = \"t\"", "name = \"a b\"")
            .replace("alpha1 = 1.0", "alpha1 = -1.0")
            .replace("t_end = 1.0", "t_end = -1.0")
            .replace("players = 2", "players = 3");
        let spec = p(&bad, &[]).unwrap();
        let e = Problem::build(spec, Path::new("s.toml")).unwrap_err();
        let ScenarioError::Several(list) = &e else {
            panic!("expected several errors, got {e}")
        };
        let keys: Vec<&str> = list
            .iter()
            .map(|e| match e {
                ScenarioError::Invalid { key, .. } => key.as_str(),
                other => panic!("unexpected {other}"),
            })
            .collect();
        assert_eq!(
            keys,
            [
                "scenario.name",
                "simulation.t_end",
                "game.players",
                "algorithm.alpha1"
            ]
        );
        // one line per error, each naming the file and its key
        assert_eq!(e.to_string().lines().count(), 4, "{e}");
    }

    #[test]
    fn a_refused_value_keeps_its_typed_cause() {
        let bad = MINIMAL.replace(
            "edges = [\"1->2\", \"2->1\"]",
            "edges = [\"1->2\", \"2->2\"]",
        );
        let e = Problem::build(p(&bad, &[]).unwrap(), Path::new("s.toml")).unwrap_err();
        let ScenarioError::Invalid { key, cause, .. } = &e else {
            panic!("{e}")
        };
        assert_eq!(key, "graph.edges");
        assert!(
            matches!(cause.as_deref(), Some(crate::Error::Graph(_))),
            "{cause:?}"
        );
        // a single error is itself, not a list of one
        let bad = MINIMAL.replace("t_end = 1.0", "t_end = 0.0");
        let e = Problem::build(p(&bad, &[]).unwrap(), Path::new("s.toml")).unwrap_err();
        assert!(
            matches!(e, ScenarioError::Invalid { cause: None, .. }),
            "{e}"
        );
    }

    #[test]
    fn a_builder_names_every_missing_section() {
        let e = Problem::builder("b")
            .graph(spec::GraphSpec::from_arrows(2, &[(1, 2), (2, 1)]))
            .build()
            .unwrap_err();
        let text = e.to_string();
        for key in ["game", "dynamics", "algorithm", "initial", "simulation"] {
            assert!(text.contains(&format!("`{key}`: missing")), "{text}");
        }
        assert!(!text.contains("`graph`"), "{text}");
    }

    #[test]
    fn the_parser_records_formula_spans_inside_their_quotes() {
        let text = "[game]\ncost = \"x + 1\"\ncosts = ['a', \"\"\"\nb*2\"\"\"]\n\
                    params = { k = 1.0 }\n[dynamics]\ndrift = [\"-x\", 'x1']\n";
        let spans = spec::Spans::of(text);
        let at = |key: &str| &text[spans.at(key)];
        assert_eq!(at("game.cost"), "x + 1");
        assert_eq!(at("game.costs[1]"), "a");
        assert_eq!(at("game.costs[2]"), "b*2");
        assert_eq!(at("game.params.k"), "1.0");
        let drift: Vec<&str> = spans
            .formulas("dynamics.drift")
            .into_iter()
            .map(|r| &text[r])
            .collect();
        assert_eq!(drift, ["-x", "x1"]);
        assert_eq!(spans.formulas("game.cost").len(), 1);
        assert_eq!(spans.at("graph.nodes"), 0..0);
    }
}
