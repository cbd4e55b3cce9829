//! Your own game and dynamics in Rust: implement [`Game`] and [`PlayerDynamics`], assemble the
//! closed loop, and simulate it. Run with `cargo run --release -p nashflow --example custom_game`.
//!
//! The game: J_i = ½ q_i x_i² + β x_i tanh(Σ_{j≠i} x_j) − r_i x_i (a smooth coupling no built-in
//! kind covers). The players: damped oscillators x'' = −k x − c_i x' + u with an unknown
//! damping c_i that only the plant knows.

use nashflow::closed_loop::ClosedLoop;
use nashflow::control::{Gains, HurwitzPolynomial, StateLaw};
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::{Game, NewtonOptions, View, solve_equilibrium};
use nashflow::graph::{Digraph, Edge, Player};
use nashflow::sim::{SimConfig, simulate};
use nashflow::solve::{Method, SolverConfig};

struct TanhCoupled {
    q: Vec<f64>,
    r: Vec<f64>,
    beta: f64,
}

impl TanhCoupled {
    /// Σ_{j≠i} x_j as player i sees it (its estimates of the others).
    fn others(view: &View<'_>, players: usize) -> f64 {
        (0..players)
            .map(Player::new)
            .filter(|&j| j != view.player())
            .map(|j| view.decision(j)[0])
            .sum()
    }
}

impl Game for TanhCoupled {
    fn players(&self) -> usize {
        self.q.len()
    }
    fn dim(&self) -> usize {
        1
    }
    fn kind(&self) -> &'static str {
        "tanh-coupled"
    }
    fn cost(&self, view: &View<'_>) -> f64 {
        let i = view.player().index();
        let x = view.own()[0];
        0.5 * self.q[i] * x * x + self.beta * x * Self::others(view, self.players()).tanh()
            - self.r[i] * x
    }
    fn gradient_into(&self, view: &View<'_>, out: &mut [f64]) {
        let i = view.player().index();
        out[0] = self.q[i] * view.own()[0] + self.beta * Self::others(view, self.players()).tanh()
            - self.r[i];
    }
    fn gradient_jvp_into(&self, view: &View<'_>, direction: &View<'_>, out: &mut [f64]) {
        let i = view.player().index();
        let sech2 = 1.0 / Self::others(view, self.players()).cosh().powi(2);
        out[0] = self.q[i] * direction.own()[0]
            + self.beta * sech2 * Self::others(direction, self.players());
    }
}

struct DampedOscillators {
    stiffness: f64,
    damping: Vec<f64>, // the unknown w_i: never shown to the controller
}

impl PlayerDynamics for DampedOscillators {
    fn order(&self) -> usize {
        2
    }
    fn kind(&self) -> &'static str {
        "damped-oscillator"
    }
    fn drift_into(&self, player: Player, _t: f64, state: &[f64], out: &mut [f64]) {
        out[0] = -self.stiffness * state[0] - self.damping[player.index()] * state[1];
    }
    fn drift_jvp_into(
        &self,
        player: Player,
        _t: f64,
        _state: &[f64],
        dir: &[f64],
        out: &mut [f64],
    ) {
        out[0] = -self.stiffness * dir[0] - self.damping[player.index()] * dir[1];
    }
}

/// Builds, simulates and checks the example.
pub fn main() {
    let n = 4;
    // a directed ring 1→2→3→4→1 plus 1→3: strongly connected, weight-unbalanced
    let mut edges: Vec<Edge> = (0..n)
        .map(|i| Edge {
            from: Player::new(i),
            to: Player::new((i + 1) % n),
            weight: 1.0,
        })
        .collect();
    edges.push(Edge {
        from: Player::new(0),
        to: Player::new(2),
        weight: 0.5,
    });
    let graph = Digraph::from_edges(n, &edges).expect("valid graph");
    graph.check_strongly_connected().expect("Assumption 1");

    let game = TanhCoupled {
        q: vec![2.0, 1.5, 3.0, 2.5],
        r: vec![1.0, -0.5, 2.0, 0.3],
        beta: 0.8,
    };
    let eq = solve_equilibrium(&game, &NewtonOptions::default()).expect("a Nash equilibrium");
    let plants = DampedOscillators {
        stiffness: 0.5,
        damping: vec![0.1, 0.3, 0.2, 0.05],
    };
    let law = StateLaw::new(
        Gains {
            alpha1: 3.0,
            alpha2: 2.2,
            alpha3: 18.0,
            eps: 2.0,
        },
        HurwitzPolynomial::binomial(1, 1.0), // k_1 = 1: p(s) = s + 1
    )
    .expect("valid gains");
    let cl = ClosedLoop::new(graph, game, plants, law).expect("pieces fit");

    // start at x = (1, -1, 2, 0), at rest, estimates and integral states zero
    let l = *cl.layout();
    let mut x0 = vec![0.0; l.len()];
    for (i, v) in [1.0, -1.0, 2.0, 0.0].into_iter().enumerate() {
        x0[l.decision(Player::new(i)).start] = v;
    }
    let config = SimConfig {
        t_end: 200.0,
        samples: 401,
        solver: SolverConfig {
            method: Method::Tsit45,
            rtol: 1e-9,
            atol: vec![1e-11],
            max_steps: 1_000_000,
        },
        divergence_bound: 1e12,
    };
    let run = simulate(&cl, &x0, &eq.x, &config).expect("solver set up");
    let last = run.times.len() - 1;
    println!("Nash equilibrium: {:?} (‖F‖ = {:.1e})", eq.x, eq.residual);
    println!("x(t_end):         {:?}", run.decisions_at(last));
    println!(
        "relative distance {:.2e} after {} steps ({})",
        run.relative_distance()[last],
        run.stats.steps,
        run.stop
    );
    assert!(run.relative_distance()[last] < 1e-6, "converged");
}
