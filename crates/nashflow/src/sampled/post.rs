//! The message process of `[network]`: send times, delays, losses, noise and quantisation,
//! the messages in flight (a priority queue by arrival time), and what each receiver holds.
//!
//! Every draw comes from its own seeded stream (phases, delays, losses, noise), taken in event
//! order, so a run is reproducible bit for bit from its seeds. Nothing is allocated per
//! message once the pool of flights has grown to the number in the air at once.

use super::{Channel, Network, NetworkStats, Phase};
use crate::closed_loop::{ClosedLoop, StateLayout};
use crate::control::EstimatorKind;
use crate::dynamics::PlayerDynamics;
use crate::game::Game;
use crate::graph::{Digraph, Player};
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

/// What each receiver holds: one message per in-edge (edge order of [`Digraph::edges`]),
/// each the sender's decision then its estimates, (N + 1)·m values; and the same folded per
/// receiver into the affine form the estimator reads ([`Inbox::Held`](crate::closed_loop::Inbox::Held)), refreshed for the
/// receivers whose messages or weights changed.
///
/// A networked agent holds one too, for the whole network, and fills only its own row
/// ([`HeldInbox::receive`]).
#[derive(Clone, Debug)]
pub struct HeldInbox {
    width: usize,
    messages: Vec<f64>,
    /// The held message's sequence number per edge (0: the initial message).
    seq: Vec<u64>,
    /// Its send time.
    sent_at: Vec<f64>,
    /// Σ over active edges of `sent_at`.
    sent_sum: f64,
    /// The active graph's weight per edge, with a switching schedule (0: edge not in it).
    weights: Option<Vec<f64>>,
    /// Edges in the active graph.
    active: usize,
    /// α3 of (s.algc).
    alpha3: f64,
    /// a_ik per edge, from the graph.
    graph_weights: Vec<f64>,
    /// Sender and receiver per edge.
    ends: Vec<(usize, usize)>,
    /// Each receiver's in-edges (CSR).
    in_start: Vec<usize>,
    /// b^i and c^i of [`Inbox::Held`](crate::closed_loop::Inbox::Held), N·N·m each.
    offset: Vec<f64>,
    decay: Vec<f64>,
    /// The estimator the law keeps its estimates with.
    kind: EstimatorKind,
    /// Under the augmented estimator, per receiver i, Σ_k a_ik x̂_i^k (m values) then
    /// Σ_k a_ik (N·(m + 1) in all; empty otherwise): what its disagreement reads.
    consensus: Vec<f64>,
    /// Receivers whose b^i, c^i are out of date.
    dirty: Vec<bool>,
    /// The receivers whose b^i, c^i changed since [`HeldInbox::begin_instant`].
    changed: Vec<usize>,
    was_changed: Vec<bool>,
}

impl HeldInbox {
    /// Every receiver of `cl` holding its in-neighbours' initial messages, read from the
    /// closed-loop state `state`.
    pub fn new<G: Game, D: PlayerDynamics>(cl: &ClosedLoop<G, D>, state: &[f64]) -> HeldInbox {
        let law = cl.law();
        let estimator = (law.estimator_gain(), law.estimator());
        HeldInbox::on(cl.graph(), cl.layout(), state, estimator)
    }

    /// [`HeldInbox::new`] for `graph`, `layout` and the estimator's gain α3 and kind.
    pub(crate) fn on(
        graph: &Digraph,
        layout: &StateLayout,
        state: &[f64],
        (alpha3, kind): (f64, EstimatorKind),
    ) -> HeldInbox {
        let (n, m) = (layout.players(), layout.dim());
        let width = (n + 1) * m;
        let edges = graph.edge_count();
        let mut messages = vec![0.0; edges * width];
        for (e, edge) in graph.edges().enumerate() {
            let held = &mut messages[e * width..(e + 1) * width];
            held[..m].copy_from_slice(&state[layout.announced(edge.from)]);
            held[m..].copy_from_slice(&state[layout.estimates(edge.from)]);
        }
        let mut in_start = vec![0];
        in_start.extend(Player::all(n).map(|i| graph.in_edges(i).end));
        let mut held = HeldInbox {
            width,
            messages,
            seq: vec![0; edges],
            sent_at: vec![0.0; edges],
            sent_sum: 0.0,
            weights: None,
            active: edges,
            alpha3,
            graph_weights: graph.edges().map(|e| e.weight).collect(),
            ends: graph
                .edges()
                .map(|e| (e.from.index(), e.to.index()))
                .collect(),
            in_start,
            offset: vec![0.0; n * n * m],
            decay: vec![0.0; n * n * m],
            kind,
            consensus: match kind {
                EstimatorKind::Paper | EstimatorKind::FullInformation => Vec::new(),
                EstimatorKind::Augmented => vec![0.0; n * (m + 1)],
            },
            dirty: vec![true; n],
            changed: Vec::with_capacity(n),
            was_changed: vec![false; n],
        };
        held.refresh();
        held
    }

    /// Receiver i's b^i and c^i of [`Inbox::Held`](crate::closed_loop::Inbox::Held) (N·m each),
    /// and its consensus row (`HeldInbox::consensus`: m + 1 values, or none).
    pub fn rows(&self, i: Player) -> (&[f64], &[f64], &[f64]) {
        let m = self.width / (self.dirty.len() + 1);
        let nm = self.width - m;
        let rows = i.index() * nm..(i.index() + 1) * nm;
        let consensus = match self.consensus.is_empty() {
            true => &[][..],
            false => &self.consensus[i.index() * (m + 1)..(i.index() + 1) * (m + 1)],
        };
        (&self.offset[rows.clone()], &self.decay[rows], consensus)
    }

    /// Every receiver's consensus row under the augmented estimator, Σ_k a_ik x̂_i^k then
    /// Σ_k a_ik over the active in-edges (N·(m + 1)); empty under (s.algc).
    pub(crate) fn consensus(&self) -> &[f64] {
        &self.consensus
    }

    /// The messages receiver `to` holds, one per in-neighbour that has sent one (the initial
    /// messages left out): (sender, sequence number, send time, content). Given back to
    /// [`HeldInbox::receive`] of a fresh inbox from the same initial state, they make `to`'s
    /// row what it is here (a killed agent's checkpoint).
    pub fn held_by(&self, to: Player) -> impl Iterator<Item = (Player, u64, f64, &[f64])> {
        let w = self.width;
        (self.in_start[to.index()]..self.in_start[to.index() + 1])
            .filter(|&e| self.seq[e] > 0)
            .map(move |e| {
                let content = &self.messages[e * w..(e + 1) * w];
                (
                    Player::new(self.ends[e].0),
                    self.seq[e],
                    self.sent_at[e],
                    content,
                )
            })
    }

    /// Holds message `content` ((N + 1)·m values: x_k, then x̂^k) that `from` sent `to` at
    /// `sent_at` with sequence number `seq`, unless it holds a newer one; false when it was
    /// older (stale) or `from` is not an in-neighbour of `to`.
    pub fn receive(
        &mut self,
        from: Player,
        to: Player,
        seq: u64,
        sent_at: f64,
        content: &[f64],
    ) -> bool {
        let edges = self.in_start[to.index()]..self.in_start[to.index() + 1];
        let Some(e) = edges.clone().find(|&e| self.ends[e].0 == from.index()) else {
            return false;
        };
        if content.len() != self.width || !self.hold(e, seq, sent_at, content) {
            return false;
        }
        self.refresh();
        true
    }

    /// Holds `content` on edge e unless the message held there is as new; true when held
    /// (b^i, c^i of its receiver marked for [`HeldInbox::refresh`]).
    fn hold(&mut self, e: usize, seq: u64, sent_at: f64, content: &[f64]) -> bool {
        if seq <= self.seq[e] {
            return false;
        }
        if self.is_active(e) {
            self.sent_sum += sent_at - self.sent_at[e];
        }
        self.seq[e] = seq;
        self.sent_at[e] = sent_at;
        let w = self.width;
        self.messages[e * w..(e + 1) * w].copy_from_slice(content);
        self.dirty[self.ends[e].1] = true;
        true
    }

    /// b^i and c^i of every receiver ([`Inbox::Held`](crate::closed_loop::Inbox::Held),
    /// N·N·m each).
    pub(crate) fn rates(&self) -> (&[f64], &[f64]) {
        debug_assert!(!self.dirty.contains(&true), "refreshed after every change");
        (&self.offset, &self.decay)
    }

    /// a_ik of edge e now.
    fn weight(&self, e: usize) -> f64 {
        self.weights
            .as_ref()
            .map_or(self.graph_weights[e], |w| w[e])
    }

    /// Whether edge e is in the active graph.
    fn is_active(&self, e: usize) -> bool {
        self.weight(e) > 0.0
    }

    /// Switches to the graph with `weights` on the edges (0: not in it).
    fn set_weights(&mut self, weights: &[f64]) {
        match &mut self.weights {
            Some(w) => w.copy_from_slice(weights),
            None => self.weights = Some(weights.to_vec()),
        }
        let active = (0..self.seq.len()).filter(|&e| self.is_active(e));
        (self.active, self.sent_sum) =
            active.fold((0, 0.0), |(n, s), e| (n + 1, s + self.sent_at[e]));
        self.dirty.fill(true);
        self.refresh();
    }

    /// Recomputes b^i and c^i of every receiver marked dirty: O(in-degree · N·m) each.
    fn refresh(&mut self) {
        let m = self.width / (self.dirty.len() + 1);
        let nm = self.width - m;
        for i in 0..self.dirty.len() {
            if !std::mem::take(&mut self.dirty[i]) {
                continue;
            }
            let rows = i * nm..(i + 1) * nm;
            if !std::mem::replace(&mut self.was_changed[i], true) {
                self.changed.push(i);
            }
            self.offset[rows.clone()].fill(0.0);
            self.decay[rows.clone()].fill(0.0);
            let augmented = self.kind == EstimatorKind::Augmented;
            let consensus = i * (m + 1)..(i + 1) * (m + 1);
            if augmented {
                self.consensus[consensus.clone()].fill(0.0);
            }
            for e in self.in_start[i]..self.in_start[i + 1] {
                let w = self.alpha3 * self.weight(e);
                if w == 0.0 {
                    continue;
                }
                let held = &self.messages[e * self.width..(e + 1) * self.width];
                let (b, c) = (
                    &mut self.offset[rows.clone()],
                    &mut self.decay[rows.clone()],
                );
                for ((b, c), x) in b.iter_mut().zip(c.iter_mut()).zip(&held[m..]) {
                    *b += w * x;
                    *c += w;
                }
                let k = self.ends[e].0;
                let own_estimate = &held[m + k * m..m + (k + 1) * m];
                for ((slot, x), mine) in (k * m..(k + 1) * m).zip(&held[..m]).zip(own_estimate) {
                    if augmented {
                        // the sender's self-estimate read as its decision, nothing pinned
                        b[slot] += w * (x - mine);
                    } else {
                        b[slot] += w * x;
                        c[slot] += w;
                    }
                }
                if augmented {
                    let a = self.weight(e);
                    let row = &mut self.consensus[consensus.clone()];
                    for (r, x) in row.iter_mut().zip(&held[m + i * m..m + (i + 1) * m]) {
                        *r += a * x;
                    }
                    row[m] += a;
                }
            }
        }
    }

    /// Starts tracking which receivers' b^i, c^i change (at one event instant).
    pub(crate) fn begin_instant(&mut self) {
        for &i in &self.changed {
            self.was_changed[i] = false;
        }
        self.changed.clear();
    }

    /// The receivers whose b^i, c^i changed since [`HeldInbox::begin_instant`].
    pub(crate) fn changed(&self) -> &[usize] {
        &self.changed
    }

    /// Over receiver i's active in-edges: Σ (t − send time of the held message), the number
    /// of edges, and the largest term.
    pub fn ages_of(&self, i: Player, t: f64) -> (f64, usize, f64) {
        let edges = self.in_start[i.index()]..self.in_start[i.index() + 1];
        edges
            .filter(|&e| self.is_active(e))
            .fold((0.0, 0, 0.0f64), |(sum, n, max), e| {
                let age = t - self.sent_at[e];
                (sum + age, n + 1, max.max(age))
            })
    }

    /// Σ_e (t − send time of the message held on e) over the active edges, and the largest
    /// term.
    fn ages(&self, t: f64) -> (f64, f64) {
        let max = (0..self.seq.len())
            .filter(|&e| self.is_active(e))
            .fold(0.0f64, |a, e| a.max(t - self.sent_at[e]));
        (self.active as f64 * t - self.sent_sum, max)
    }
}

/// A message on its way.
#[derive(Clone, Debug, Default)]
struct Flight {
    sender: usize,
    seq: u64,
    sent_at: f64,
    content: Vec<f64>,
    /// Per out-link of the sender: lost on the way.
    lost: Vec<bool>,
}

/// An arrival or, for a continuous controller, a send.
#[derive(Clone, Copy, Debug)]
struct Event {
    t: f64,
    /// Order of scheduling, for ties.
    order: u64,
    /// The flight (arrivals) or the sender (sends).
    index: usize,
}

impl PartialEq for Event {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Event {}
impl PartialOrd for Event {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Event {
    fn cmp(&self, other: &Self) -> Ordering {
        self.t
            .total_cmp(&other.t)
            .then(self.order.cmp(&other.order))
    }
}

/// The message process of one run.
pub(crate) struct Post {
    network: Network,
    /// Per sender, the edges it sends on.
    out_links: Vec<Vec<usize>>,
    /// φ_k.
    phases: Vec<f64>,
    /// Per sender, the next round j of its self-scheduled sends.
    rounds: Vec<u64>,
    /// Per sender, the last sequence number sent.
    seq: Vec<u64>,
    /// Messages on their way, by arrival time.
    arrivals: BinaryHeap<Reverse<Event>>,
    /// Self-scheduled sends, by time.
    sends: BinaryHeap<Reverse<Event>>,
    scheduled: u64,
    flights: Vec<Flight>,
    free: Vec<usize>,
    /// Noise, quantisation, loss per edge and delay.
    channel: Channel,
    stats: NetworkStats,
    /// ∫ Σ_e age dt so far (continuous controller) or Σ over samples of Σ_e age, over the
    /// active edges.
    age_sum: f64,
    /// ∫ (active edges) dt, or Σ over samples of the active edges: what `age_sum` is over.
    age_weight: f64,
    /// The time the integral has reached.
    age_t: f64,
    /// Switches of the schedule applied so far.
    switches: u64,
    /// The active graph of the schedule.
    graph: usize,
    /// Sends scheduled here (a continuous controller, whose held messages are in use all the
    /// time), not at a digital controller's samples.
    self_scheduled: bool,
}

impl Post {
    /// The process for `network` on `graph`; with `self_scheduled` it schedules every
    /// player's sends itself (a continuous controller), else the controller sends at its
    /// samples ([`Post::sends_at_sample`]).
    pub fn new(network: &Network, graph: &Digraph, self_scheduled: bool) -> Post {
        let n = graph.players();
        let mut out_links = vec![Vec::new(); n];
        for (e, edge) in graph.edges().enumerate() {
            out_links[edge.from.index()].push(e);
        }
        let period = network.period;
        let phases: Vec<f64> = match &network.phase {
            Phase::Aligned => vec![0.0; n],
            Phase::Staggered => (0..n).map(|k| k as f64 * period / n as f64).collect(),
            Phase::Given(phases) => phases.clone(),
        };
        let mut post = Post {
            channel: Channel::new(network, graph.edge_count(), 0),
            network: network.clone(),
            out_links,
            rounds: vec![0; n],
            seq: vec![0; n],
            arrivals: BinaryHeap::new(),
            sends: BinaryHeap::new(),
            scheduled: 0,
            flights: Vec::new(),
            free: Vec::new(),
            stats: NetworkStats::default(),
            age_sum: 0.0,
            age_weight: 0.0,
            age_t: 0.0,
            switches: 0,
            graph: 0,
            self_scheduled,
            phases,
        };
        if self_scheduled {
            for k in 0..n {
                post.schedule_send(k);
            }
        }
        post
    }

    /// Whether player k sends at controller sample `s` (period T_c): its phase and the
    /// message period in samples, φ_k rounded down to a sample.
    pub fn sends_at_sample(&self, k: usize, s: u64, control_period: f64) -> bool {
        let every = super::samples_per_message(self.network.period, control_period);
        let first = (self.phases[k] / control_period + 1e-9).floor() as u64;
        s >= first && (s - first).is_multiple_of(every)
    }

    fn schedule_send(&mut self, k: usize) {
        let t = self.phases[k] + self.rounds[k] as f64 * self.network.period;
        self.rounds[k] += 1;
        let event = self.event(t, k);
        self.sends.push(Reverse(event));
    }

    fn event(&mut self, t: f64, index: usize) -> Event {
        self.scheduled += 1;
        Event {
            t,
            order: self.scheduled,
            index,
        }
    }

    /// The time of the next arrival, self-scheduled send or switch of the topology (∞ when
    /// none).
    pub fn next_time(&self) -> f64 {
        let first = |q: &BinaryHeap<Reverse<Event>>| q.peek().map_or(f64::INFINITY, |e| e.0.t);
        let switch = self
            .network
            .schedule
            .as_ref()
            .and_then(|s| s.switch(self.switches))
            .map_or(f64::INFINITY, |(t, _)| t);
        first(&self.arrivals).min(first(&self.sends)).min(switch)
    }

    /// Gives `held` the schedule's first graph (a no-op without a schedule).
    pub fn start(&self, held: &mut HeldInbox) {
        if let Some(schedule) = &self.network.schedule {
            held.set_weights(schedule.weights(0));
        }
    }

    /// Applies every switch of the topology due at or before `t` to `held`; true when the
    /// graph changed (the right-hand side jumps there).
    pub fn switch(&mut self, t: f64, held: &mut HeldInbox) -> bool {
        let Some(schedule) = &self.network.schedule else {
            return false;
        };
        let mut changed = false;
        while let Some((at, graph)) = schedule.switch(self.switches) {
            if at > t {
                break;
            }
            self.switches += 1;
            changed |= graph != self.graph;
            self.graph = graph;
        }
        if changed {
            held.set_weights(schedule.weights(self.graph));
        }
        changed
    }

    /// The next self-scheduled send due at or before `t`, if any (rescheduling its next one).
    pub fn pop_send(&mut self, t: f64) -> Option<Player> {
        let top = self.sends.peek()?.0;
        if top.t > t {
            return None;
        }
        self.sends.pop();
        self.schedule_send(top.index);
        Some(Player::new(top.index))
    }

    /// Broadcasts player k's message `content` ((N + 1)·m values: x_k then x̂^k) at `t`:
    /// noise and quantisation applied, a delay drawn, each link's loss drawn.
    pub fn send(&mut self, k: Player, t: f64, content: &[f64]) {
        let k = k.index();
        self.seq[k] += 1;
        let slot = self.free.pop().unwrap_or_else(|| {
            self.flights.push(Flight::default());
            self.flights.len() - 1
        });
        let mut flight = std::mem::take(&mut self.flights[slot]);
        flight.sender = k;
        flight.seq = self.seq[k];
        flight.sent_at = t;
        flight.content.clear();
        flight.content.extend_from_slice(content);
        self.channel.corrupt(&mut flight.content);
        flight.lost.clear();
        let (mut links, mut arriving) = (0, 0);
        for &e in &self.out_links[k] {
            let on =
                (self.network.schedule.as_ref()).is_none_or(|s| s.weights(self.graph)[e] > 0.0);
            if !on {
                // not in the active graph: nothing is sent on it
                flight.lost.push(true);
                continue;
            }
            links += 1;
            let lost = self.channel.lost(e);
            arriving += u64::from(!lost);
            flight.lost.push(lost);
        }
        self.stats.messages_sent += links;
        self.stats.lost += links - arriving;
        let tau = self.channel.delay();
        self.flights[slot] = flight;
        if arriving == 0 {
            self.free.push(slot);
        } else {
            let event = self.event(t + tau, slot);
            self.arrivals.push(Reverse(event));
        }
    }

    /// Delivers every message due at or before `t` into `held`; true when a held message
    /// changed (the right-hand side jumps there).
    pub fn deliver(&mut self, t: f64, held: &mut HeldInbox) -> bool {
        let mut changed = false;
        while let Some(Reverse(top)) = self.arrivals.peek().copied() {
            if top.t > t {
                break;
            }
            self.arrivals.pop();
            let flight = std::mem::take(&mut self.flights[top.index]);
            for (&e, &lost) in self.out_links[flight.sender].iter().zip(&flight.lost) {
                if lost {
                    continue;
                }
                self.stats.delivered += 1;
                let age = t - held.sent_at[e];
                if !held.hold(e, flight.seq, flight.sent_at, &flight.content) {
                    self.stats.stale += 1;
                    continue;
                }
                if self.self_scheduled && held.is_active(e) {
                    self.stats.max_age = self.stats.max_age.max(age);
                }
                changed = true;
            }
            self.flights[top.index] = flight;
            self.free.push(top.index);
        }
        held.refresh();
        changed
    }

    /// Integrates the ages of what `held` holds up to `t` (continuous controller: call before
    /// every change of `held`).
    pub fn age_until(&mut self, t: f64, held: &HeldInbox) {
        let edges = held.active as f64;
        let dt = t - self.age_t;
        self.age_sum += dt * (edges * 0.5 * (t + self.age_t) - held.sent_sum);
        self.age_weight += dt * edges;
        self.age_t = t;
    }

    /// Records the ages of what `held` holds as a digital controller reads it at `t`.
    pub fn age_sample(&mut self, t: f64, held: &HeldInbox) {
        let (sum, max) = held.ages(t);
        self.age_sum += sum;
        self.age_weight += held.active as f64;
        self.stats.max_age = self.stats.max_age.max(max);
    }

    /// Counts an instant at which the integration stopped.
    pub fn count_event(&mut self) {
        self.stats.events += 1;
    }

    /// The counters at the end of a run that reached `t` (the ages are taken up to there,
    /// or up to the last change of `held` if that is later).
    pub fn finish(mut self, t: f64, held: &HeldInbox) -> NetworkStats {
        let t = t.max(self.age_t);
        if self.self_scheduled {
            let (_, max) = held.ages(t);
            self.stats.max_age = self.stats.max_age.max(max);
            self.age_until(t, held);
        }
        self.stats.mean_age = if self.age_weight > 0.0 {
            self.age_sum / self.age_weight
        } else {
            0.0
        };
        self.stats.in_flight = self
            .arrivals
            .iter()
            .map(|e| {
                let f = &self.flights[e.0.index];
                f.lost.iter().filter(|l| !**l).count() as u64
            })
            .sum();
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampled::{Delay, Loss};

    /// 1 ⇄ 2, N = 2, m = 1: messages of 3 values.
    fn pair() -> (Digraph, StateLayout, Vec<f64>) {
        let graph = Digraph::from_arrows(2, &[(1, 2), (2, 1)]).unwrap();
        let layout = StateLayout::new(2, 1, 1);
        let state: Vec<f64> = (0..layout.len()).map(|v| v as f64).collect();
        (graph, layout, state)
    }

    fn network(delay: Delay, loss: Loss) -> Network {
        Network {
            delay,
            loss,
            ..Network::every(1.0)
        }
    }

    #[test]
    fn a_late_older_message_never_replaces_a_newer_one() {
        let (graph, layout, state) = pair();
        let mut held = HeldInbox::on(&graph, &layout, &state, (1.0, EstimatorKind::Paper));
        // the initial message of player 1, as player 2 holds it on edge 1 (edges by receiver)
        assert_eq!(held.messages[3..6], [state[0], state[4], state[5]]);
        let delay = Delay::Uniform {
            lo: 0.0,
            hi: 5.0,
            seed: 7,
        };
        let mut post = Post::new(&network(delay, Loss::None), &graph, false);
        // player 1 sends ten messages a second apart; their delays are drawn up to 5 s
        for j in 0..10 {
            post.send(Player::new(0), j as f64, &[j as f64, 0.0, 0.0]);
        }
        let mut seen = Vec::new();
        let mut t = 0.0;
        while post.next_time().is_finite() {
            t = post.next_time();
            post.deliver(t, &mut held);
            seen.push(held.messages[3]);
        }
        let stats = post.finish(t, &held);
        // what is held only ever grows (newest by send time), and ends at the last message
        assert!(seen.windows(2).all(|w| w[1] >= w[0]), "{seen:?}");
        assert_eq!(*seen.last().unwrap(), 9.0);
        assert!(stats.stale > 0, "some arrive after a newer one: {stats:?}");
        assert_eq!(stats.delivered, 10);
        assert_eq!(
            stats.messages_sent,
            stats.delivered + stats.lost + stats.in_flight
        );
    }

    /// The long-run loss rate of a Gilbert–Elliott link is π_bad·loss_bad with
    /// π_bad = p_bad/(p_bad + p_good) (the chain's stationary law); Bernoulli loses p.
    #[test]
    fn loss_rates_match_their_stationary_laws() {
        let (graph, _, _) = pair();
        let cases = [
            (Loss::Bernoulli { p: 0.2, seed: 3 }, 0.2),
            (
                Loss::Gilbert {
                    p_bad: 0.05,
                    p_good: 0.2,
                    loss_bad: 0.8,
                    seed: 5,
                },
                0.05 / 0.25 * 0.8,
            ),
        ];
        for (loss, expected) in cases {
            let mut post = Post::new(&network(Delay::Constant(0.0), loss.clone()), &graph, false);
            let sends = 200_000;
            for j in 0..sends {
                post.send(Player::new(j % 2), j as f64, &[0.0; 3]);
            }
            let rate = post.stats.lost as f64 / post.stats.messages_sent as f64;
            // binomial standard error at 2·10⁵ trials is below 10⁻³ (the chain's correlation
            // widens it a few times)
            assert!(
                (rate - expected).abs() < 5e-3,
                "{loss:?}: {rate} vs {expected}"
            );
        }
    }

    #[test]
    fn ages_integrate_the_time_since_each_held_message_was_sent() {
        let (graph, layout, state) = pair();
        let mut held = HeldInbox::on(&graph, &layout, &state, (1.0, EstimatorKind::Paper));
        let mut post = Post::new(&network(Delay::Constant(0.25), Loss::None), &graph, true);
        // both send at 0, 1, 2, … and their messages arrive 0.25 later: the age on each link
        // rises 0 → 0.25 (the initial message), then runs from 0.25 to 1.25 and back (mean
        // 0.75) for 99 periods, and rises 0.25 → 1 over the last 0.75 s
        let t_end = 100.0;
        while post.next_time() <= t_end {
            let t = post.next_time();
            post.age_until(t, &held);
            post.deliver(t, &mut held);
            while let Some(k) = post.pop_send(t) {
                post.send(k, t, &[t, 0.0, 0.0]);
            }
        }
        let stats = post.finish(t_end, &held);
        let expected = (0.25 * 0.125 + 99.0 * 0.75 + 0.75 * (0.25 + 1.0) / 2.0) / t_end;
        assert!((stats.mean_age - expected).abs() < 1e-9, "{stats:?}");
        assert!((stats.max_age - 1.25).abs() < 1e-12, "{stats:?}");
    }
}
