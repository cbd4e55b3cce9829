//! The layout of the closed-loop state vector of (csys), with named blocks.
//!
//! Order (all 0-based, each block m values):
//! 1. the plants, player-major: x_i, x_i^(1), …, x_i^(n−1) for i = 1..N (N·n·m values), so a
//!    player's physical state is contiguous, as [`crate::dynamics::PlayerDynamics`] reads it;
//! 2. the law's own states, player by player: the integral states y_1, …, y_N (N·m) of
//!    (s.al), or as many per player as the law keeps ([`crate::control::Law::own_len`]);
//! 3. the estimates, holder-major: x̂^i = (x̂_1^i, …, x̂_N^i) for i = 1..N (N²·m), as in (csys),
//!    so the vector a holder's neighbours read is contiguous; none under a full-information
//!    law, whose gradient reads the true decisions in place;
//! 4. for the output-based law (o.al) only, the observers in scaled error coordinates
//!    ẽ_i^(0), …, ẽ_i^(n−1) for i = 1..N (N·n·m; see [`crate::control::observer`]).
//!
//! The paper's stacked vectors x^(l) = col(x_1^(l), …, x_N^(l)) are a permutation of block 1.

use crate::graph::Player;
use std::ops::Range;

/// Sizes and offsets of the closed-loop state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateLayout {
    players: usize,
    dim: usize,
    order: usize,
    /// The law's own states per player.
    own: usize,
    /// The first m of them are the decision the law plays and sends (a virtual decision r_i
    /// of a cascade), not the plant's x_i.
    announce_own: bool,
    /// No estimates: the gradient reads everyone's announced decision (gradient play).
    full_information: bool,
    observer: bool,
}

/// What one entry of the state vector is, for messages (1-based like the paper).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Block {
    /// x_i^(l), component k.
    Plant {
        /// The player.
        player: Player,
        /// Derivative order l (0 = the decision itself).
        derivative: usize,
        /// Component.
        component: usize,
    },
    /// The law's own state k of player i (y_i, component k, for (s.al)).
    Integral {
        /// The player.
        player: Player,
        /// Component.
        component: usize,
    },
    /// The observer's scaled error ẽ_i^(l), component k.
    Observer {
        /// The player.
        player: Player,
        /// Derivative order l.
        derivative: usize,
        /// Component.
        component: usize,
    },
    /// x̂_about^holder, component k.
    Estimate {
        /// Who holds the estimate.
        holder: Player,
        /// Whom it estimates.
        about: Player,
        /// Component.
        component: usize,
    },
}

impl std::fmt::Display for Block {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Block::Plant {
                player,
                derivative: 0,
                component,
            } => {
                write!(f, "decision x_{player} (component {})", component + 1)
            }
            Block::Plant {
                player,
                derivative,
                component,
            } => write!(
                f,
                "derivative x_{player}^({derivative}) (component {})",
                component + 1
            ),
            Block::Integral { player, component } => {
                write!(f, "integral state y_{player} (component {})", component + 1)
            }
            Block::Observer {
                player,
                derivative,
                component,
            } => write!(
                f,
                "observer error of x_{player}^({derivative}) (component {})",
                component + 1
            ),
            Block::Estimate {
                holder,
                about,
                component,
            } => write!(
                f,
                "estimate of player {about} held by player {holder} (component {})",
                component + 1
            ),
        }
    }
}

impl StateLayout {
    /// The layout for N players of order n with decisions in R^m under the paper's law
    /// (m own states per player, y_i).
    pub fn new(players: usize, dim: usize, order: usize) -> Self {
        StateLayout {
            players,
            dim,
            order,
            own: dim,
            announce_own: false,
            full_information: false,
            observer: false,
        }
    }

    /// The same layout for a law that keeps `own` states per player.
    pub fn with_own(self, own: usize) -> Self {
        StateLayout { own, ..self }
    }

    /// The same layout for a law whose first m own states are the decision it plays and
    /// sends ([`crate::control::Law::announces_own`]; needs at least m own states).
    pub fn with_announced_own(self) -> Self {
        debug_assert!(self.own >= self.dim);
        StateLayout {
            announce_own: true,
            ..self
        }
    }

    /// Player i's announced decision: what its gradient reads as its own decision and what
    /// it sends its out-neighbours, x_i itself or the law's virtual decision r_i.
    pub fn announced(&self, i: Player) -> Range<usize> {
        if self.announce_own {
            let start = self.integral(i).start;
            start..start + self.dim
        } else {
            self.decision(i)
        }
    }

    /// The same layout without estimates, for a law whose gradient reads the true profile
    /// ([`crate::control::EstimatorKind::FullInformation`]).
    pub fn with_full_information(self) -> Self {
        StateLayout {
            full_information: true,
            ..self
        }
    }

    /// Whether there are no estimates (see [`StateLayout::with_full_information`]).
    pub fn full_information(&self) -> bool {
        self.full_information
    }

    /// How many estimates each player holds: N·m, or 0 under full information.
    pub fn held(&self) -> usize {
        if self.full_information {
            0
        } else {
            self.players * self.dim
        }
    }

    /// What player i's gradient reads as the others' decisions: its estimates (m apart), or
    /// under full information the announced decisions of all players where they lie in
    /// `state`, a fixed stride apart, as (values, stride): N = ⌈values.len() / stride⌉ either
    /// way.
    #[inline]
    pub(crate) fn profile<'a>(&self, i: Player, state: &'a [f64]) -> (&'a [f64], usize) {
        if !self.full_information {
            return (&state[self.estimates(i)], self.dim);
        }
        let first = self.announced(Player::new(0)).start;
        let stride = if self.announce_own {
            self.own
        } else {
            self.order * self.dim
        };
        // from the first announced decision to the end of the last, so N = ⌈len/stride⌉
        let last = self.announced(Player::new(self.players - 1)).end;
        (&state[first..last], stride)
    }

    /// Whether the announced decision is the law's own state (see [`StateLayout::announced`]).
    pub fn announces_own(&self) -> bool {
        self.announce_own
    }

    /// The law's own states per player (m for (s.al)).
    pub fn own(&self) -> usize {
        self.own
    }

    /// The same layout with the observer block of the output-based law appended.
    pub fn with_observer(self) -> Self {
        StateLayout {
            observer: true,
            ..self
        }
    }

    /// Whether the layout has observer states.
    pub fn has_observer(&self) -> bool {
        self.observer
    }

    /// N.
    pub fn players(&self) -> usize {
        self.players
    }

    /// m.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// n.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Total number of states, N·n·m + N·(own states) + N²·m (none under full information)
    /// (+ N·n·m with an observer).
    pub fn len(&self) -> usize {
        let obs = if self.observer {
            self.players * self.order * self.dim
        } else {
            0
        };
        self.observer_offset() + obs
    }

    /// Where the observer states start (the end of the estimates).
    pub fn observer_offset(&self) -> usize {
        self.estimates_offset() + self.players * self.held()
    }

    /// Player i's parts of `state` (a closed-loop state or a direction).
    #[inline]
    pub(crate) fn parts<'a>(&self, i: Player, state: &'a [f64]) -> PlayerParts<'a> {
        PlayerParts {
            plant: &state[self.plant(i)],
            integral: &state[self.integral(i)],
            estimates: &state[self.estimates(i)],
            observer: &state[self.observer(i)],
            announced: &state[self.announced(i)],
            profile: self.profile(i, state),
        }
    }

    /// Player i's observer states ẽ_i^(0..n−1) (empty without an observer).
    pub fn observer(&self, i: Player) -> Range<usize> {
        if !self.observer {
            return self.observer_offset()..self.observer_offset();
        }
        let s = self.order * self.dim;
        let start = self.observer_offset() + i.index() * s;
        start..start + s
    }

    /// Always false: a layout has at least one player.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Player i's physical state x_i, …, x_i^(n−1).
    pub fn plant(&self, i: Player) -> Range<usize> {
        let s = self.order * self.dim;
        i.index() * s..(i.index() + 1) * s
    }

    /// x_i^(l), l = 0..n−1.
    pub fn derivative(&self, i: Player, l: usize) -> Range<usize> {
        let start = self.plant(i).start + l * self.dim;
        start..start + self.dim
    }

    /// x_i.
    pub fn decision(&self, i: Player) -> Range<usize> {
        self.derivative(i, 0)
    }

    /// x_i^(1), …, x_i^(n−1) (empty when n = 1).
    pub fn derivatives(&self, i: Player) -> Range<usize> {
        self.plant(i).start + self.dim..self.plant(i).end
    }

    /// Raises `extent[l]` to the largest |x_i^(l)| component of `state` over the players,
    /// l = 0..n−1 (`extent` holds n values): how far a run reaches, level by level.
    pub fn fold_plant_extent(&self, state: &[f64], extent: &mut [f64]) {
        let plant = &state[..self.players * self.order * self.dim];
        for (k, v) in plant.iter().enumerate() {
            let l = (k / self.dim) % self.order;
            extent[l] = extent[l].max(v.abs());
        }
    }

    /// Where the law's own states (the integral states of (s.al)) start.
    pub fn integral_offset(&self) -> usize {
        self.players * self.order * self.dim
    }

    /// Player i's own states of the law (y_i for (s.al)).
    pub fn integral(&self, i: Player) -> Range<usize> {
        let start = self.integral_offset() + i.index() * self.own;
        start..start + self.own
    }

    /// Where the estimates start.
    pub fn estimates_offset(&self) -> usize {
        self.integral_offset() + self.players * self.own
    }

    /// x̂^i, all N·m estimates held by player i (empty under full information).
    pub fn estimates(&self, holder: Player) -> Range<usize> {
        let s = self.held();
        let start = self.estimates_offset() + holder.index() * s;
        start..start + s
    }

    /// x̂_about^holder.
    pub fn estimate(&self, holder: Player, about: Player) -> Range<usize> {
        let start = self.estimates(holder).start + about.index() * self.dim;
        start..start + self.dim
    }

    /// Names entry `index` of the state vector.
    pub fn block_of(&self, index: usize) -> Block {
        let (n, m) = (self.order, self.dim);
        if index < self.integral_offset() {
            let player = Player::new(index / (n * m));
            let r = index % (n * m);
            Block::Plant {
                player,
                derivative: r / m,
                component: r % m,
            }
        } else if index < self.estimates_offset() {
            let r = index - self.integral_offset();
            Block::Integral {
                player: Player::new(r / self.own),
                component: r % self.own,
            }
        } else if index >= self.observer_offset() {
            let r = index - self.observer_offset();
            let player = Player::new(r / (n * m));
            let r = r % (n * m);
            Block::Observer {
                player,
                derivative: r / m,
                component: r % m,
            }
        } else {
            let r = index - self.estimates_offset();
            let s = self.players * m;
            Block::Estimate {
                holder: Player::new(r / s),
                about: Player::new((r % s) / m),
                component: r % m,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_tile_the_state_and_are_named() {
        let l = StateLayout::new(3, 2, 4);
        assert_eq!(l.len(), 3 * 4 * 2 + 3 * 2 + 9 * 2);
        let mut seen = vec![0; l.len()];
        for i in Player::all(3) {
            for r in [l.plant(i), l.integral(i), l.estimates(i)] {
                for k in r {
                    seen[k] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        let idx = l.estimate(Player::new(2), Player::new(1)).start + 1;
        assert_eq!(
            l.block_of(idx).to_string(),
            "estimate of player 2 held by player 3 (component 2)"
        );
        assert_eq!(
            l.block_of(l.derivative(Player::new(1), 3).start)
                .to_string(),
            "derivative x_2^(3) (component 1)"
        );
    }
}

/// Player i's parts of a closed-loop state, or of a direction: x_i, …, x_i^(n−1); y_i; x̂^i;
/// the observer's scaled errors (empty without an observer).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PlayerParts<'a> {
    /// x_i, …, x_i^(n−1).
    pub(crate) plant: &'a [f64],
    /// y_i.
    pub(crate) integral: &'a [f64],
    /// x̂^i.
    pub(crate) estimates: &'a [f64],
    /// ẽ_i^(0..n−1).
    pub(crate) observer: &'a [f64],
    /// The announced decision: x_i, or the law's r_i ([`StateLayout::announced`]).
    pub(crate) announced: &'a [f64],
    /// What the gradient reads as the others' decisions ([`StateLayout::profile`]).
    pub(crate) profile: (&'a [f64], usize),
}

impl<'a> PlayerParts<'a> {
    /// Player i's view for its gradient: its announced decision and [`PlayerParts::profile`].
    #[inline]
    pub(crate) fn view(&self, i: Player) -> crate::game::View<'a> {
        let (values, stride) = self.profile;
        let players = values.len().div_ceil(stride.max(1));
        crate::game::View::strided(i, self.announced, values, stride, players)
    }
}
