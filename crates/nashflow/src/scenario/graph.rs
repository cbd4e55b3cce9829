//! `[graph]`: explicit edges, an adjacency matrix, or a seeded generator (run here and
//! replaced by the edges it made, so the resolved scenario lists them).

use super::ScenarioError;
use super::context::Ctx;
use super::spec::*;
use crate::graph::{Digraph, Edge, Player};
use std::path::Path;

/// Builds the digraph of `[graph]` (`key` = "graph") or of a schedule entry (its key); a
/// generator is run and replaced by the edges it made, so the resolved scenario lists them.
pub(super) fn build_graph(
    cx: &Ctx<'_>,
    key: &str,
    spec: &mut GraphSpec,
    n: usize,
) -> Result<Digraph, ScenarioError> {
    if let Some(generator) = spec.generator.take() {
        if spec.edges.is_some() || spec.adjacency.is_some() {
            return Err(cx.err(
                format!("{key}.generator"),
                "give one of `edges`, `adjacency` and `generator`",
            ));
        }
        let graph = generate_graph(cx, &format!("{key}.generator"), &generator, n)?;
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
        (Some(_), Some(_)) => Err(cx.err(key, "give either `edges` or `adjacency`, not both")),
        (None, None) => Err(cx.err(key, "missing `edges` (or `adjacency`, or `generator`)")),
        (None, Some(rows)) => {
            let key = format!("{key}.adjacency");
            if rows.len() != n {
                return Err(cx.err(
                    key,
                    format!("has {} rows, expected graph.nodes = {n}", rows.len()),
                ));
            }
            Digraph::from_adjacency(rows).map_err(|e| cx.caused(key, e))
        }
        (Some(list), None) => {
            let mut edges = Vec::with_capacity(list.len());
            for (idx, e) in list.iter().enumerate() {
                let key = format!("{key}.edges[{}]", idx + 1);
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
                let player = |p: i64| Player::from_one_based(p, n).map_err(|e| cx.caused(&key, e));
                edges.push(Edge {
                    from: player(from)?,
                    to: player(to)?,
                    weight,
                });
            }
            Digraph::from_edges(n, &edges).map_err(|e| cx.caused(format!("{key}.edges"), e))
        }
    }
}

fn generate_graph(
    cx: &Ctx<'_>,
    key: &str,
    spec: &GeneratorSpec,
    n: usize,
) -> Result<Digraph, ScenarioError> {
    use crate::graph::generate::{self, Weights};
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
    let gen_err = |e: generate::GenerateError| cx.caused(key, e);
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
            let text = super::read_text(&full, super::MAX_CSV_BYTES)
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
        if record.len() == 1 && field(0).contains([';', '\t']) {
            return Err(format!(
                "line {line}: the fields are separated by `;` or a tab; the edge list uses `,` (from,to[,weight])"
            ));
        }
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
        if edges.len() >= crate::graph::generate::MAX_EDGES {
            return Err(format!(
                "line {line}: more than {} edges",
                crate::graph::generate::MAX_EDGES
            ));
        }
        edges.push(Edge {
            from: player(0)?,
            to: player(1)?,
            weight,
        });
    }
    Ok(edges)
}
