//! The communication digraph G = {V, E, A} of the paper's Section 2.1.
//!
//! a_ij > 0 iff player i *receives* information from player j (edge (i, j) ∈ E, written
//! `"j->i"` in scenario files: information flows from j to i). a_ii = 0 (no self-loops).
//! Weighted in-degree d_in^i = Σ_j a_ij (row sums), out-degree d_out^i = Σ_j a_ji (column sums);
//! on weight-unbalanced digraphs the two differ. Laplacian L = D_in − A, so L·1_N = 0.
//! The pinning matrix of the estimator (s.algc) is M = blockdiag(M_1, …, M_N) with
//! M_i = diag(a_i1, …, a_iN), i.e. row i of A. Assumption 1 (`ass.G`): G is strongly connected.
//!
//! Storage is CSR over receivers: for each player i the list of its in-neighbours j with a_ij,
//! which is exactly what the estimator of player i reads.

pub mod generate;

use nalgebra::DMatrix;
use petgraph::graph::{DiGraph, NodeIndex};
use petgraph::visit::{Bfs, Reversed};

/// A player (node) index, 0-based inside the library.
///
/// Files and messages are 1-based like the paper; [`Player::from_one_based`] and
/// [`Player::one_based`] are the only conversions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Player(usize);

impl Player {
    /// Player `index` (0-based).
    pub const fn new(index: usize) -> Self {
        Player(index)
    }

    /// Converts a 1-based index from a file or a message, checking it against `players`.
    /// # Errors
    /// [`GraphError::PlayerOutOfRange`] outside 1..=`players`.
    ///
    /// # Examples
    ///
    /// ```
    /// use nashflow::graph::Player;
    ///
    /// assert_eq!(Player::from_one_based(3, 5)?.index(), 2);
    /// assert!(Player::from_one_based(0, 5).is_err() && Player::from_one_based(6, 5).is_err());
    /// # Ok::<(), nashflow::graph::GraphError>(())
    /// ```
    pub fn from_one_based(index: i64, players: usize) -> Result<Self, GraphError> {
        if index < 1 || index as u64 > players as u64 {
            return Err(GraphError::PlayerOutOfRange { index, players });
        }
        Ok(Player(index as usize - 1))
    }

    /// The 0-based index.
    pub const fn index(self) -> usize {
        self.0
    }

    /// The 1-based index used in files and messages.
    pub const fn one_based(self) -> usize {
        self.0 + 1
    }

    /// All players 0..n.
    pub fn all(n: usize) -> impl Iterator<Item = Player> + Clone {
        (0..n).map(Player)
    }
}

impl std::fmt::Display for Player {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.one_based())
    }
}

/// One directed, weighted edge: `to` receives from `from` with weight a_{to,from}.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// The sender j.
    pub from: Player,
    /// The receiver i.
    pub to: Player,
    /// a_ij > 0.
    pub weight: f64,
}

/// Errors building or checking a digraph. Player numbers in messages are 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GraphError {
    /// The graph has no players.
    #[error("the graph has no players")]
    NoPlayers,
    /// The graph has players but no edges.
    #[error("the graph has no edges")]
    NoEdges,
    /// A player index outside 1..=N.
    #[error("player {index} is out of range: players are numbered 1 to {players}")]
    PlayerOutOfRange {
        /// The offending 1-based index.
        index: i64,
        /// N.
        players: usize,
    },
    /// An edge from a player to itself.
    #[error("self-loop at player {player}: a_ii must be 0")]
    SelfLoop {
        /// The player, 1-based.
        player: usize,
    },
    /// The same edge given twice.
    #[error("duplicate edge {from}->{to}")]
    DuplicateEdge {
        /// Sender, 1-based.
        from: usize,
        /// Receiver, 1-based.
        to: usize,
    },
    /// A weight that is zero, negative or not finite.
    #[error("edge {from}->{to} has weight {weight}: weights must be finite and > 0")]
    BadWeight {
        /// Sender, 1-based.
        from: usize,
        /// Receiver, 1-based.
        to: usize,
        /// The weight given.
        weight: f64,
    },
    /// An adjacency matrix that is not N×N.
    #[error("adjacency matrix row {row} has {found} entries, expected {expected}")]
    AdjacencyShape {
        /// Row, 1-based.
        row: usize,
        /// Entries found.
        found: usize,
        /// N.
        expected: usize,
    },
    /// Assumption 1 fails.
    #[error(
        "graph is not strongly connected (Assumption 1): players {unreached:?} cannot be reached from player {from}"
    )]
    NotStronglyConnected {
        /// 1-based players that no directed path from `from` reaches.
        unreached: Vec<usize>,
        /// The 1-based start player.
        from: usize,
    },
}

/// A weighted digraph stored as in-neighbour lists (CSR over receivers).
#[derive(Clone, Debug, PartialEq)]
pub struct Digraph {
    players: usize,
    /// `in_start[i]..in_start[i+1]` indexes the in-neighbours of player i.
    in_start: Vec<usize>,
    in_from: Vec<Player>,
    in_weight: Vec<f64>,
}

impl Digraph {
    /// Builds a digraph of `players` nodes from its edges, rejecting self-loops, duplicate
    /// edges, bad weights and an empty edge set. Connectivity is checked separately by
    /// [`Digraph::check_strongly_connected`].
    /// # Errors
    /// [`GraphError`] for no players or edges, a self-loop, a duplicate edge, a weight that is not
    /// finite and positive, or a player out of range.
    ///
    /// # Examples
    ///
    /// ```
    /// use nashflow::graph::{Digraph, Edge, Player};
    ///
    /// let e = |from, to, weight| Edge { from: Player::new(from), to: Player::new(to), weight };
    /// let g = Digraph::from_edges(3, &[e(0, 1, 1.0), e(1, 2, 2.0), e(2, 0, 0.5)])?;
    /// assert_eq!(g.in_degree(Player::new(2)), 2.0); // d_in^3 = a_32
    /// assert!(Digraph::from_edges(2, &[e(0, 0, 1.0)]).is_err()); // a self-loop
    /// # Ok::<(), nashflow::graph::GraphError>(())
    /// ```
    pub fn from_edges(players: usize, edges: &[Edge]) -> Result<Self, GraphError> {
        if players == 0 {
            return Err(GraphError::NoPlayers);
        }
        if edges.is_empty() {
            return Err(GraphError::NoEdges);
        }
        let mut sorted: Vec<Edge> = Vec::with_capacity(edges.len());
        for e in edges {
            for p in [e.from, e.to] {
                if p.index() >= players {
                    return Err(GraphError::PlayerOutOfRange {
                        index: p.one_based() as i64,
                        players,
                    });
                }
            }
            if e.from == e.to {
                return Err(GraphError::SelfLoop {
                    player: e.from.one_based(),
                });
            }
            if !(e.weight.is_finite() && e.weight > 0.0) {
                return Err(GraphError::BadWeight {
                    from: e.from.one_based(),
                    to: e.to.one_based(),
                    weight: e.weight,
                });
            }
            sorted.push(*e);
        }
        sorted.sort_by_key(|e| (e.to, e.from));
        if let Some(w) = sorted
            .windows(2)
            .find(|w| w[0].to == w[1].to && w[0].from == w[1].from)
        {
            return Err(GraphError::DuplicateEdge {
                from: w[0].from.one_based(),
                to: w[0].to.one_based(),
            });
        }
        let mut in_start = vec![0; players + 1];
        for e in &sorted {
            in_start[e.to.index() + 1] += 1;
        }
        for i in 0..players {
            in_start[i + 1] += in_start[i];
        }
        Ok(Digraph {
            players,
            in_start,
            in_from: sorted.iter().map(|e| e.from).collect(),
            in_weight: sorted.iter().map(|e| e.weight).collect(),
        })
    }

    /// Builds a digraph from 1-based arrows `(j, i)`, "j → i": i receives from j with weight
    /// 1, as in scenario files' `"j->i"`.
    ///
    /// # Errors
    /// As [`Digraph::from_edges`], and a player number of 0 or above `players`.
    ///
    /// # Examples
    ///
    /// ```
    /// use nashflow::graph::{Digraph, Player};
    ///
    /// let ring = Digraph::from_arrows(3, &[(1, 2), (2, 3), (3, 1)])?;
    /// assert_eq!(ring.weight(Player::new(1), Player::new(0)), 1.0); // a_21
    /// assert!(ring.check_strongly_connected().is_ok());
    /// # Ok::<(), nashflow::graph::GraphError>(())
    /// ```
    pub fn from_arrows(players: usize, arrows: &[(usize, usize)]) -> Result<Self, GraphError> {
        let weighted: Vec<(usize, usize, f64)> = arrows.iter().map(|&(j, i)| (j, i, 1.0)).collect();
        Digraph::from_weighted_arrows(players, &weighted)
    }

    /// Builds a digraph from 1-based weighted arrows `(j, i, a_ij)`.
    ///
    /// # Errors
    /// As [`Digraph::from_arrows`].
    pub fn from_weighted_arrows(
        players: usize,
        arrows: &[(usize, usize, f64)],
    ) -> Result<Self, GraphError> {
        let player = |p: usize| Player::from_one_based(p as i64, players);
        let edges = arrows
            .iter()
            .map(|&(j, i, weight)| {
                Ok(Edge {
                    from: player(j)?,
                    to: player(i)?,
                    weight,
                })
            })
            .collect::<Result<Vec<_>, GraphError>>()?;
        Digraph::from_edges(players, &edges)
    }

    /// Builds a digraph from its adjacency matrix, row i = receiver: `adjacency[i][j]` = a_ij.
    /// Zeros mean "no edge"; negative or non-finite entries and a non-zero diagonal are errors.
    pub fn from_adjacency(adjacency: &[Vec<f64>]) -> Result<Self, GraphError> {
        let players = adjacency.len();
        let mut edges = Vec::new();
        for (i, row) in adjacency.iter().enumerate() {
            if row.len() != players {
                return Err(GraphError::AdjacencyShape {
                    row: i + 1,
                    found: row.len(),
                    expected: players,
                });
            }
            for (j, &a) in row.iter().enumerate() {
                if a != 0.0 {
                    edges.push(Edge {
                        from: Player(j),
                        to: Player(i),
                        weight: a,
                    });
                }
            }
        }
        Self::from_edges(players, &edges)
    }

    /// N, the number of players.
    pub fn players(&self) -> usize {
        self.players
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.in_from.len()
    }

    /// The in-neighbours j of `receiver` with their weights a_ij, in increasing j.
    #[inline]
    pub fn in_neighbours(&self, receiver: Player) -> impl ExactSizeIterator<Item = (Player, f64)> {
        let range = self.in_start[receiver.index()]..self.in_start[receiver.index() + 1];
        self.in_from[range.clone()]
            .iter()
            .copied()
            .zip(self.in_weight[range].iter().copied())
    }

    /// The positions of `receiver`'s in-edges in [`Digraph::edges`]' order (edge e of the
    /// graph is the e-th edge listed), in the order of [`Digraph::in_neighbours`].
    #[inline]
    pub fn in_edges(&self, receiver: Player) -> std::ops::Range<usize> {
        self.in_start[receiver.index()]..self.in_start[receiver.index() + 1]
    }

    /// All edges, grouped by receiver.
    pub fn edges(&self) -> impl Iterator<Item = Edge> + '_ {
        Player::all(self.players).flat_map(move |to| {
            self.in_neighbours(to)
                .map(move |(from, weight)| Edge { from, to, weight })
        })
    }

    /// a_ij (0 when i does not receive from j).
    pub fn weight(&self, receiver: Player, sender: Player) -> f64 {
        self.in_neighbours(receiver)
            .find(|&(j, _)| j == sender)
            .map_or(0.0, |(_, w)| w)
    }

    /// d_in^i = Σ_j a_ij.
    #[inline]
    pub fn in_degree(&self, player: Player) -> f64 {
        self.in_neighbours(player).map(|(_, w)| w).sum()
    }

    /// d_out^i = Σ_j a_ji.
    pub fn out_degree(&self, player: Player) -> f64 {
        self.edges()
            .filter(|e| e.from == player)
            .map(|e| e.weight)
            .sum()
    }

    /// The dense adjacency matrix A = (a_ij).
    pub fn adjacency(&self) -> DMatrix<f64> {
        let mut a = DMatrix::zeros(self.players, self.players);
        for e in self.edges() {
            a[(e.to.index(), e.from.index())] = e.weight;
        }
        a
    }

    /// The Laplacian L = D_in − A (dense; for checks and tests, not for the hot loop).
    /// # Examples
    ///
    /// ```
    /// use nashflow::graph::Digraph;
    ///
    /// let g = Digraph::from_weighted_arrows(3, &[(1, 2, 1.0), (2, 3, 2.0), (3, 1, 0.5), (1, 3, 1.0)])?;
    /// let l = g.laplacian();
    /// for i in 0..3 {
    ///     assert!((0..3).map(|j| l[(i, j)]).sum::<f64>().abs() < 1e-15); // rows sum to zero
    /// }
    /// assert_eq!(l[(2, 2)], 3.0); // d_in^3 = a_32 + a_31
    /// # Ok::<(), nashflow::graph::GraphError>(())
    /// ```
    pub fn laplacian(&self) -> DMatrix<f64> {
        let mut l = -self.adjacency();
        for i in 0..self.players {
            l[(i, i)] = self.in_degree(Player(i));
        }
        l
    }

    /// Per-player weighted in- and out-degrees: the balance report.
    pub fn balance(&self) -> Vec<Balance> {
        Player::all(self.players)
            .map(|p| Balance {
                player: p,
                in_degree: self.in_degree(p),
                out_degree: self.out_degree(p),
            })
            .collect()
    }

    /// True when d_in^i = d_out^i for every player (to 1e-12 relative).
    pub fn is_weight_balanced(&self) -> bool {
        self.balance().iter().all(Balance::is_balanced)
    }

    /// Checks Assumption 1: a directed path between any two players.
    ///
    /// On failure, names a start player and the players it cannot reach (petgraph BFS over
    /// the information-flow direction j → i).
    /// # Errors
    /// [`GraphError::NotStronglyConnected`] naming the players that cannot be reached.
    ///
    /// # Examples
    ///
    /// ```
    /// use nashflow::graph::Digraph;
    ///
    /// assert!(Digraph::from_arrows(3, &[(1, 2), (2, 3), (3, 1)])?.check_strongly_connected().is_ok());
    /// let chain = Digraph::from_arrows(3, &[(1, 2), (2, 3)])?;
    /// assert!(chain.check_strongly_connected().is_err());
    /// # Ok::<(), nashflow::graph::GraphError>(())
    /// ```
    pub fn check_strongly_connected(&self) -> Result<(), GraphError> {
        let mut g = DiGraph::<(), ()>::with_capacity(self.players, self.edge_count());
        let nodes: Vec<NodeIndex> = (0..self.players).map(|_| g.add_node(())).collect();
        for e in self.edges() {
            g.add_edge(nodes[e.from.index()], nodes[e.to.index()], ());
        }
        let reached_from = |start: NodeIndex, reversed: bool| -> Vec<bool> {
            let mut seen = vec![false; self.players];
            if reversed {
                let mut bfs = Bfs::new(Reversed(&g), start);
                while let Some(v) = bfs.next(Reversed(&g)) {
                    seen[v.index()] = true;
                }
            } else {
                let mut bfs = Bfs::new(&g, start);
                while let Some(v) = bfs.next(&g) {
                    seen[v.index()] = true;
                }
            }
            seen
        };
        let unreached = |seen: &[bool]| -> Vec<usize> {
            (0..self.players)
                .filter(|&i| !seen[i])
                .map(|i| i + 1)
                .collect()
        };
        let from_first = reached_from(nodes[0], false);
        let missing = unreached(&from_first);
        if !missing.is_empty() {
            return Err(GraphError::NotStronglyConnected {
                unreached: missing,
                from: 1,
            });
        }
        // Everyone is reachable from player 1; if someone cannot reach player 1, report what
        // that player cannot reach.
        let to_first = reached_from(nodes[0], true);
        if let Some(k) = (0..self.players).find(|&i| !to_first[i]) {
            let seen = reached_from(nodes[k], false);
            return Err(GraphError::NotStronglyConnected {
                unreached: unreached(&seen),
                from: k + 1,
            });
        }
        Ok(())
    }
}

/// One row of the balance report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Balance {
    /// The player.
    pub player: Player,
    /// d_in.
    pub in_degree: f64,
    /// d_out.
    pub out_degree: f64,
}

impl Balance {
    /// d_in = d_out to 1e-12 relative.
    pub fn is_balanced(&self) -> bool {
        (self.in_degree - self.out_degree).abs()
            <= 1e-12 * self.in_degree.abs().max(self.out_degree.abs()).max(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge(from: usize, to: usize) -> Edge {
        Edge {
            from: Player(from - 1),
            to: Player(to - 1),
            weight: 1.0,
        }
    }

    fn example2() -> Digraph {
        let e: Vec<Edge> = [
            (1, 2),
            (2, 3),
            (3, 4),
            (4, 5),
            (5, 6),
            (6, 1),
            (1, 5),
            (4, 2),
        ]
        .iter()
        .map(|&(f, t)| edge(f, t))
        .collect();
        Digraph::from_edges(6, &e).unwrap()
    }

    #[test]
    fn laplacian_rows_sum_to_zero_and_degrees_are_row_and_column_sums() {
        let g = example2();
        let l = g.laplacian();
        for i in 0..6 {
            assert_eq!(l.row(i).sum(), 0.0);
        }
        // player 2 receives from 1 and 4; player 5 receives from 4 and 1
        assert_eq!(g.in_degree(Player(1)), 2.0);
        assert_eq!(g.weight(Player(1), Player(3)), 1.0);
        assert_eq!(g.weight(Player(3), Player(1)), 0.0);
        // player 1 sends to 2 and 5, receives from 6 only: unbalanced
        assert_eq!(g.out_degree(Player(0)), 2.0);
        assert_eq!(g.in_degree(Player(0)), 1.0);
        assert!(!g.is_weight_balanced());
        g.check_strongly_connected().unwrap();
    }

    #[test]
    fn not_strongly_connected_names_the_unreached_players() {
        // 1->2->3, nothing back to 1: from 1 all reachable, but 2 cannot reach 1
        let g = Digraph::from_edges(3, &[edge(1, 2), edge(2, 3)]).unwrap();
        let err = g.check_strongly_connected().unwrap_err();
        assert_eq!(
            err,
            GraphError::NotStronglyConnected {
                unreached: vec![1],
                from: 2
            }
        );
        // 2<->3 only: player 1 isolated
        let g = Digraph::from_edges(3, &[edge(2, 3), edge(3, 2)]).unwrap();
        let err = g.check_strongly_connected().unwrap_err();
        assert_eq!(
            err,
            GraphError::NotStronglyConnected {
                unreached: vec![2, 3],
                from: 1
            }
        );
    }

    #[test]
    fn bad_edges_are_rejected() {
        assert!(matches!(
            Digraph::from_edges(3, &[edge(2, 2)]),
            Err(GraphError::SelfLoop { player: 2 })
        ));
        assert!(matches!(
            Digraph::from_edges(3, &[edge(1, 2), edge(1, 2)]),
            Err(GraphError::DuplicateEdge { from: 1, to: 2 })
        ));
        let mut e = edge(1, 2);
        e.weight = f64::NAN;
        assert!(matches!(
            Digraph::from_edges(3, &[e]),
            Err(GraphError::BadWeight { .. })
        ));
        assert!(matches!(
            Player::from_one_based(0, 3),
            Err(GraphError::PlayerOutOfRange { index: 0, .. })
        ));
        assert!(matches!(
            Digraph::from_edges(3, &[]),
            Err(GraphError::NoEdges)
        ));
    }

    #[test]
    fn adjacency_round_trips() {
        let g = example2();
        let a = g.adjacency();
        let rows: Vec<Vec<f64>> = (0..6).map(|i| a.row(i).iter().copied().collect()).collect();
        assert_eq!(Digraph::from_adjacency(&rows).unwrap(), g);
    }
}
