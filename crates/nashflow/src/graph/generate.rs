//! Seeded digraph generators for scalable scenarios.
//!
//! - [`ring_with_chords`]: the directed ring 1→2→…→N→1 plus `chords` distinct random edges
//!   j→i (i ≠ j, not already present). The ring alone makes the digraph strongly connected
//!   (Assumption 1) whatever the chords; in-degrees then differ, so it is weight-unbalanced.
//! - [`erdos_renyi_strong`]: every ordered pair (j, i), i ≠ j, is an edge independently with
//!   probability p; draws are repeated until the digraph is strongly connected.
//!
//! The random stream is ChaCha8 seeded with the scenario's `seed` (rand's portable generator),
//! so a seed names one graph; the resolved scenario lists the edges anyway.

use super::{Digraph, Edge, GraphError, Player};
use rand::{RngExt, SeedableRng, rngs::ChaCha8Rng};
use std::collections::HashSet;

/// A generator's failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GenerateError {
    /// More chords were asked for than the complete digraph has room for.
    #[error("{chords} chords do not fit: a ring of {players} players has room for {room}")]
    TooManyChords {
        /// Chords asked for.
        chords: usize,
        /// N.
        players: usize,
        /// N(N − 1) − N.
        room: usize,
    },
    /// More edges than [`MAX_EDGES`] would be made (expected edges for Erdős–Rényi).
    #[error("{edges} edges are above the limit of {limit}")]
    TooManyEdges {
        /// Edges asked for (or expected).
        edges: f64,
        /// [`MAX_EDGES`].
        limit: usize,
    },
    /// p is not a probability.
    #[error("p = {0} must be in (0, 1]")]
    BadProbability(f64),
    /// No strongly connected draw within the attempts.
    #[error(
        "no strongly connected digraph in {attempts} draws with p = {p} (N = {players}); raise p (about ln(N)/N or more)"
    )]
    NotConnected {
        /// Draws made.
        attempts: usize,
        /// p.
        p: f64,
        /// N.
        players: usize,
    },
    /// The edges did not form a digraph.
    #[error(transparent)]
    Graph(#[from] GraphError),
}

/// The weight given to each generated edge: fixed, or uniform in [lo, hi] from its own seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Weights {
    /// Every edge has this weight.
    Fixed(f64),
    /// Uniform in [lo, hi], drawn from a ChaCha8 stream with this seed, in edge order.
    Uniform {
        /// lo > 0.
        lo: f64,
        /// hi ≥ lo.
        hi: f64,
        /// The seed.
        seed: u64,
    },
}

impl Weights {
    fn assign(self, pairs: Vec<(usize, usize)>, players: usize) -> Result<Digraph, GraphError> {
        let mut rng = match self {
            Weights::Uniform { seed, .. } => Some(ChaCha8Rng::seed_from_u64(seed)),
            Weights::Fixed(_) => None,
        };
        let edges: Vec<Edge> = pairs
            .into_iter()
            .map(|(from, to)| Edge {
                from: Player::new(from),
                to: Player::new(to),
                weight: match (self, rng.as_mut()) {
                    (Weights::Uniform { lo, hi, .. }, Some(r)) if hi > lo => {
                        r.random_range(lo..=hi)
                    }
                    (Weights::Uniform { lo, .. }, _) => lo,
                    (Weights::Fixed(w), _) => w,
                },
            })
            .collect();
        Digraph::from_edges(players, &edges)
    }
}

/// The most edges a generator makes: refused before anything of that size is allocated.
pub const MAX_EDGES: usize = 10_000_000;

/// The most candidate pairs [`erdos_renyi_strong`] draws in all its attempts together, so that
/// a p too small to connect the digraph fails in seconds, not hours.
pub const MAX_PAIR_DRAWS: usize = 2_000_000_000;

/// The directed ring over `players` plus `chords` random extra edges, seeded.
///
/// # Errors
/// More chords than the complete digraph has room for, more than [`MAX_EDGES`] edges, or
/// one player (a digraph without edges).
pub fn ring_with_chords(
    players: usize,
    chords: usize,
    seed: u64,
    weights: Weights,
) -> Result<Digraph, GenerateError> {
    if players.saturating_add(chords) > MAX_EDGES {
        return Err(GenerateError::TooManyEdges {
            edges: players as f64 + chords as f64,
            limit: MAX_EDGES,
        });
    }
    let room = players * players.saturating_sub(1) - if players > 1 { players } else { 0 };
    if chords > room {
        return Err(GenerateError::TooManyChords {
            chords,
            players,
            room,
        });
    }
    let mut pairs: Vec<(usize, usize)> = (0..players)
        .filter(|_| players > 1)
        .map(|j| (j, (j + 1) % players))
        .collect();
    let ring = pairs.len();
    let mut seen: HashSet<(usize, usize)> = pairs.iter().copied().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Rejection sampling is fast while the chords fill less than half the room; beyond that,
    // draw from the list of free pairs instead.
    if 2 * chords <= room {
        while pairs.len() < ring + chords {
            let from = rng.random_range(0..players);
            let to = rng.random_range(0..players);
            if from != to && seen.insert((from, to)) {
                pairs.push((from, to));
            }
        }
    } else {
        let mut free: Vec<(usize, usize)> = (0..players)
            .flat_map(|f| (0..players).map(move |t| (f, t)))
            .filter(|&(f, t)| f != t && !seen.contains(&(f, t)))
            .collect();
        for k in 0..chords {
            let pick = rng.random_range(k..free.len());
            free.swap(k, pick);
            pairs.push(free[k]);
        }
    }
    Ok(weights.assign(pairs, players)?)
}

/// At most this many draws are made by [`erdos_renyi_strong`].
pub const MAX_ATTEMPTS: usize = 1000;

/// A directed Erdős–Rényi digraph G(N, p) conditioned on strong connectivity, seeded.
///
/// # Errors
/// A p outside (0, 1], more than [`MAX_EDGES`] edges expected, or no strongly connected draw
/// within [`MAX_ATTEMPTS`] draws (fewer when N(N − 1) is large: [`MAX_PAIR_DRAWS`] in all);
/// one player (a digraph without edges).
pub fn erdos_renyi_strong(
    players: usize,
    p: f64,
    seed: u64,
    weights: Weights,
) -> Result<Digraph, GenerateError> {
    if !(p > 0.0 && p <= 1.0) {
        return Err(GenerateError::BadProbability(p));
    }
    let pairs_per_draw = players.saturating_mul(players.saturating_sub(1));
    let expected = p * pairs_per_draw as f64;
    if expected > MAX_EDGES as f64 {
        return Err(GenerateError::TooManyEdges {
            edges: expected,
            limit: MAX_EDGES,
        });
    }
    if players <= 1 {
        return Ok(weights.assign(Vec::new(), players)?);
    }
    let attempts = (MAX_PAIR_DRAWS / pairs_per_draw).clamp(1, MAX_ATTEMPTS);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..attempts {
        let pairs: Vec<(usize, usize)> = (0..players)
            .flat_map(|to| (0..players).map(move |from| (from, to)))
            .filter(|&(from, to)| from != to)
            .filter(|_| rng.random_bool(p))
            .collect();
        if pairs.len() < players {
            continue; // fewer than N edges cannot be strongly connected
        }
        let graph = weights.assign(pairs, players)?;
        if graph.check_strongly_connected().is_ok() {
            return Ok(graph);
        }
    }
    Err(GenerateError::NotConnected {
        attempts,
        p,
        players,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_with_chords_is_strongly_connected_seeded_and_unbalanced() {
        let g = ring_with_chords(50, 50, 7, Weights::Fixed(1.0)).unwrap();
        assert_eq!(g.edges().count(), 100);
        assert!(g.check_strongly_connected().is_ok());
        let again = ring_with_chords(50, 50, 7, Weights::Fixed(1.0)).unwrap();
        assert_eq!(
            g.edges().collect::<Vec<_>>(),
            again.edges().collect::<Vec<_>>()
        );
        let other = ring_with_chords(50, 50, 8, Weights::Fixed(1.0)).unwrap();
        assert_ne!(
            g.edges().collect::<Vec<_>>(),
            other.edges().collect::<Vec<_>>()
        );
        let in_degrees: HashSet<usize> =
            Player::all(50).map(|i| g.in_neighbours(i).len()).collect();
        assert!(in_degrees.len() > 1, "chords should unbalance the ring");
        // every ring edge is present
        for j in 0..50 {
            let to = Player::new((j + 1) % 50);
            assert!(g.in_neighbours(to).any(|(k, _)| k.index() == j));
        }
    }

    #[test]
    fn ring_with_chords_fills_the_complete_digraph_and_refuses_more() {
        let g = ring_with_chords(5, 15, 1, Weights::Fixed(1.0)).unwrap();
        assert_eq!(g.edges().count(), 20);
        assert!(matches!(
            ring_with_chords(5, 16, 1, Weights::Fixed(1.0)),
            Err(GenerateError::TooManyChords { room: 15, .. })
        ));
    }

    #[test]
    fn uniform_weights_stay_in_range() {
        let w = Weights::Uniform {
            lo: 0.5,
            hi: 2.0,
            seed: 3,
        };
        let g = ring_with_chords(20, 10, 1, w).unwrap();
        assert!(g.edges().all(|e| (0.5..=2.0).contains(&e.weight)));
        assert!(
            g.edges()
                .any(|e| e.weight != g.edges().next().unwrap().weight)
        );
    }

    #[test]
    fn erdos_renyi_is_strongly_connected_with_about_p_edges() {
        let n = 200;
        let p = 0.05;
        let g = erdos_renyi_strong(n, p, 11, Weights::Fixed(1.0)).unwrap();
        assert!(g.check_strongly_connected().is_ok());
        let expected = p * (n * (n - 1)) as f64;
        let got = g.edges().count() as f64;
        // binomial: sd = sqrt(np(1-p)) ≈ 44; allow 5 sd
        assert!(
            (got - expected).abs() < 5.0 * (expected * (1.0 - p)).sqrt(),
            "{got} vs {expected}"
        );
        assert!(matches!(
            erdos_renyi_strong(50, 0.001, 1, Weights::Fixed(1.0)),
            Err(GenerateError::NotConnected { .. })
        ));
        assert!(matches!(
            erdos_renyi_strong(5, 1.5, 1, Weights::Fixed(1.0)),
            Err(GenerateError::BadProbability(_))
        ));
    }

    #[test]
    fn one_player_terminates_and_huge_sizes_are_refused() {
        // one player has no edge to make: a digraph refuses that (it once looped forever)
        let no_edges = |r: Result<Digraph, GenerateError>| {
            matches!(r, Err(GenerateError::Graph(GraphError::NoEdges)))
        };
        assert!(no_edges(ring_with_chords(1, 0, 7, Weights::Fixed(1.0))));
        assert!(matches!(
            ring_with_chords(1, 1, 7, Weights::Fixed(1.0)),
            Err(GenerateError::TooManyChords { room: 0, .. })
        ));
        assert!(no_edges(erdos_renyi_strong(1, 0.5, 7, Weights::Fixed(1.0))));
        assert!(matches!(
            erdos_renyi_strong(100_000, 1.0, 7, Weights::Fixed(1.0)),
            Err(GenerateError::TooManyEdges { .. })
        ));
        assert!(matches!(
            ring_with_chords(100_000, usize::MAX, 7, Weights::Fixed(1.0)),
            Err(GenerateError::TooManyEdges { .. })
        ));
    }
}
