//! A switching topology (`network.schedule`): the graph G_0 of `[graph]` from t = 0, then
//! G_1, G_2, … from their times t_1 < t_2 < …; with a repeat period P the sequence starts
//! again at every multiple of P (G_0 at k·P, G_j at k·P + t_j, every t_j < P).
//!
//! The closed loop runs on the union graph (an edge's weight there is its largest weight in
//! any G_j); at each instant the estimator (s.algc) weighs a message on edge e by a_e(t), its
//! weight in the active graph, 0 when e is not in it, and nothing is sent on such an edge.
//! Assumption 1 is asked of the union only (a jointly connected schedule); each graph's own
//! connectivity is reported by `check`.

use crate::graph::{Digraph, Edge, GraphError};

/// A refused schedule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScheduleError {
    /// Graphs of different sizes.
    #[error("graph {index} has {found} players, the first has {expected}")]
    Players {
        /// 0-based position in the list.
        index: usize,
        /// Its N.
        found: usize,
        /// N of the first.
        expected: usize,
    },
    /// Switching times that are not positive, finite and increasing (or not below the repeat
    /// period).
    #[error("switch {index} at t = {at}: {why}")]
    Time {
        /// 1-based switch.
        index: usize,
        /// Its time.
        at: f64,
        /// What is wrong.
        why: String,
    },
    /// A repeat period that is not finite and positive.
    #[error("repeat period {0}: must be finite and > 0")]
    Repeat(f64),
    /// More graph-by-edge weights than `MAX_SCHEDULE_WEIGHTS`.
    #[error(
        "{graphs} graphs on a union of {edges} edges would take {} weights, above the limit of {MAX_SCHEDULE_WEIGHTS}",
        *graphs as u64 * *edges as u64
    )]
    TooLarge {
        /// Graphs in the schedule.
        graphs: usize,
        /// Edges of their union.
        edges: usize,
    },
    /// The union of the graphs.
    #[error(transparent)]
    Union(#[from] GraphError),
}

/// The most weights a schedule keeps (graphs × edges of the union: 160 MB of f64).
pub const MAX_SCHEDULE_WEIGHTS: u64 = 20_000_000;

/// A switching topology: which graph is active when.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    graphs: Vec<Digraph>,
    times: Vec<f64>,
    repeat: Option<f64>,
    union: Digraph,
    /// Per graph, its weight on every edge of the union (0 off the graph).
    weights: Vec<Vec<f64>>,
}

impl Schedule {
    /// G_0 from 0, then `switches[j] = (t_j, G_j)`; with `repeat`, every P.
    ///
    /// # Errors
    /// Graphs of different sizes, times not in increasing order within (0, P), a bad P.
    pub fn new(
        first: Digraph,
        switches: Vec<(f64, Digraph)>,
        repeat: Option<f64>,
    ) -> Result<Schedule, ScheduleError> {
        if let Some(p) = repeat
            && !(p > 0.0 && p.is_finite())
        {
            return Err(ScheduleError::Repeat(p));
        }
        let mut previous = 0.0;
        for (j, (at, _)) in switches.iter().enumerate() {
            let why = if !(at.is_finite() && *at > previous) {
                Some(if j == 0 {
                    "must be finite and > 0 (the first graph holds from t = 0)".to_string()
                } else {
                    format!("must come after the previous switch at t = {previous}")
                })
            } else {
                repeat
                    .filter(|p| at >= p)
                    .map(|p| format!("must be below the repeat period {p}"))
            };
            if let Some(why) = why {
                return Err(ScheduleError::Time {
                    index: j + 1,
                    at: *at,
                    why,
                });
            }
            previous = *at;
        }
        let (times, rest): (Vec<f64>, Vec<Digraph>) = switches.into_iter().unzip();
        let mut graphs = vec![first];
        graphs.extend(rest);
        let n = graphs[0].players();
        if let Some((index, g)) = graphs.iter().enumerate().find(|(_, g)| g.players() != n) {
            return Err(ScheduleError::Players {
                index,
                found: g.players(),
                expected: n,
            });
        }
        let mut all: Vec<Edge> = graphs.iter().flat_map(|g| g.edges()).collect();
        all.sort_by(|a, b| {
            (a.to, a.from)
                .cmp(&(b.to, b.from))
                .then(b.weight.total_cmp(&a.weight))
        });
        all.dedup_by(|later, kept| (later.to, later.from) == (kept.to, kept.from));
        let union = Digraph::from_edges(n, &all)?;
        if graphs.len() as u64 * union.edge_count() as u64 > MAX_SCHEDULE_WEIGHTS {
            return Err(ScheduleError::TooLarge {
                graphs: graphs.len(),
                edges: union.edge_count(),
            });
        }
        let weights = graphs
            .iter()
            .map(|g| {
                union
                    .edges()
                    .map(|e| g.weight(e.to, e.from))
                    .collect::<Vec<f64>>()
            })
            .collect();
        Ok(Schedule {
            graphs,
            times,
            repeat,
            union,
            weights,
        })
    }

    /// G_0, G_1, …
    pub fn graphs(&self) -> &[Digraph] {
        &self.graphs
    }

    /// t_1, t_2, … (within one repeat period).
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The repeat period P, if the schedule repeats.
    pub fn repeat(&self) -> Option<f64> {
        self.repeat
    }

    /// The union of every graph (the closed loop's graph).
    pub fn union(&self) -> &Digraph {
        &self.union
    }

    /// Graph j's weights on the union's edges ([`Digraph::edges`] order), 0 off graph j.
    pub fn weights(&self, graph: usize) -> &[f64] {
        &self.weights[graph]
    }

    /// The k-th switch after t = 0 (k = 0, 1, …): its time and the graph it activates, or
    /// `None` once a schedule without repeat is exhausted.
    pub fn switch(&self, k: u64) -> Option<(f64, usize)> {
        let per_cycle = self.graphs.len() as u64;
        match self.repeat {
            None => {
                let j = usize::try_from(k).ok()?;
                self.times.get(j).map(|&t| (t, j + 1))
            }
            Some(p) => {
                let (cycle, j) = (k / per_cycle, (k % per_cycle) as usize);
                let offset = if j + 1 < per_cycle as usize {
                    self.times[j]
                } else {
                    p
                };
                Some((cycle as f64 * p + offset, (j + 1) % per_cycle as usize))
            }
        }
    }

    /// The first `at_most` switching instants up to `t_end` (for figures), in order.
    pub fn instants(&self, t_end: f64, at_most: usize) -> Vec<f64> {
        (0u64..)
            .map_while(|k| self.switch(k).filter(|&(t, _)| t <= t_end))
            .map(|(t, _)| t)
            .take(at_most)
            .collect()
    }

    /// How many switches happen up to `t_end` (saturating at 10¹⁵ repeat periods).
    pub fn count_until(&self, t_end: f64) -> u64 {
        let per_cycle = self.graphs.len() as u64;
        let whole = match self.repeat {
            // cycles that end before t_end, less one for rounding at their boundary
            Some(p) => ((t_end / p).floor().max(1.0) - 1.0).min(1e15) as u64 * per_cycle,
            None => 0,
        };
        whole
            + (whole..)
                .map_while(|k| self.switch(k).filter(|&(t, _)| t <= t_end))
                .take(2 * self.graphs.len())
                .count() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arrows(pairs: &[(usize, usize)]) -> Digraph {
        Digraph::from_arrows(3, pairs).unwrap()
    }

    #[test]
    fn the_union_keeps_every_edge_once_with_its_largest_weight() {
        let heavy = Digraph::from_edges(
            3,
            &[Edge {
                from: crate::graph::Player::new(0),
                to: crate::graph::Player::new(1),
                weight: 5.0,
            }],
        )
        .unwrap();
        let s = Schedule::new(arrows(&[(1, 2), (2, 3)]), vec![(1.0, heavy)], None).unwrap();
        let union: Vec<(usize, usize, f64)> = s
            .union()
            .edges()
            .map(|e| (e.from.one_based(), e.to.one_based(), e.weight))
            .collect();
        assert_eq!(union, [(1, 2, 5.0), (2, 3, 1.0)]);
        assert_eq!(s.weights(0), [1.0, 1.0]);
        assert_eq!(s.weights(1), [5.0, 0.0]);
    }

    #[test]
    fn a_repeating_schedule_cycles_through_its_graphs() {
        let s = Schedule::new(
            arrows(&[(1, 2)]),
            vec![(0.5, arrows(&[(2, 3)])), (1.5, arrows(&[(3, 1)]))],
            Some(2.0),
        )
        .unwrap();
        let switches: Vec<(f64, usize)> = (0..6).map(|k| s.switch(k).unwrap()).collect();
        assert_eq!(
            switches,
            [(0.5, 1), (1.5, 2), (2.0, 0), (2.5, 1), (3.5, 2), (4.0, 0)]
        );
        assert_eq!(s.instants(2.5, 10), [0.5, 1.5, 2.0, 2.5]);
        assert_eq!(s.instants(2.5, 2), [0.5, 1.5]);
        for t_end in [0.0, 0.5, 2.0, 2.4, 7.9, 8.0, 1e3] {
            let counted = (0..)
                .take_while(|&k| s.switch(k).unwrap().0 <= t_end)
                .count();
            assert_eq!(s.count_until(t_end), counted as u64, "t_end = {t_end}");
        }
        // an absurd horizon is answered at once (the count saturates)
        assert!(s.count_until(1e300) >= 3_000_000_000_000_000);
        let once = Schedule::new(arrows(&[(1, 2)]), vec![(0.5, arrows(&[(2, 3)]))], None).unwrap();
        assert_eq!(once.switch(0), Some((0.5, 1)));
        assert_eq!(once.switch(1), None);
    }

    #[test]
    fn times_out_of_order_or_past_the_repeat_period_are_refused() {
        let g = || arrows(&[(1, 2)]);
        let err = Schedule::new(g(), vec![(1.0, g()), (0.5, g())], None).unwrap_err();
        assert!(matches!(err, ScheduleError::Time { index: 2, .. }), "{err}");
        let err = Schedule::new(g(), vec![(0.0, g())], None).unwrap_err();
        assert!(matches!(err, ScheduleError::Time { index: 1, .. }), "{err}");
        let err = Schedule::new(g(), vec![(3.0, g())], Some(2.0)).unwrap_err();
        assert!(err.to_string().contains("repeat period 2"), "{err}");
        assert!(matches!(
            Schedule::new(g(), vec![], Some(-1.0)),
            Err(ScheduleError::Repeat(_))
        ));
    }
}
