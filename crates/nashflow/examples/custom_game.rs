//! Your own game and plants in Rust, written once: the gradient and every Jacobian-vector
//! product are derived by dual numbers. Run: `cargo run --release -p nashflow --example custom_game`.
//!
//! J_i = ½ q_i x_i² + β x_i tanh(Σ_{j≠i} x_j) − r_i x_i; plants x'' = −k x − c_i x' + u with an
//! unknown damping c_i that only the plant knows.

use nashflow::prelude::*;

struct TanhCoupled {
    q: Vec<f64>,
    r: Vec<f64>,
    beta: f64,
}

impl SmoothGame for TanhCoupled {
    fn players(&self) -> usize {
        self.q.len()
    }
    fn dim(&self) -> usize {
        1
    }
    fn cost<D: Scalar>(&self, x: &Profile<'_, D>) -> D {
        let (i, own) = (x.player(), x.own(0));
        let others = Player::all(x.players()).filter(|&j| j != i);
        let sum = others.fold(D::from(0.0), |s, j| s + x.x(j, 0));
        let (q, r) = (self.q[i.index()], self.r[i.index()]);
        own * own * (0.5 * q) + own * sum.tanh() * self.beta - own * r
    }
}

/// Stiffness k and the dampings c_i (the unknown w_i: never shown to the controller).
struct DampedOscillators(f64, Vec<f64>);

impl SmoothDynamics for DampedOscillators {
    fn order(&self) -> usize {
        2
    }
    fn drift<D: Scalar>(&self, i: Player, _t: f64, x: &PlantState<'_, D>, out: &mut [D]) {
        out[0] = x.x(0, 0) * -self.0 - x.x(1, 0) * self.1[i.index()];
    }
}

/// Builds, simulates and reports the example.
pub fn main() -> Result<(), Error> {
    // a directed ring 1→2→3→4→1 plus 1→3: strongly connected, weight-unbalanced
    let w = 1.0;
    let graph = Digraph::from_weighted_arrows(
        4,
        &[(1, 2, w), (2, 3, w), (3, 4, w), (4, 1, w), (1, 3, 0.5)],
    )?;
    graph.check_strongly_connected()?;
    let (q, r) = (vec![2.0, 1.5, 3.0, 2.5], vec![1.0, -0.5, 2.0, 0.3]);
    let game = Smooth(TanhCoupled { q, r, beta: 0.8 });
    let eq = solve_equilibrium(&game, &NewtonOptions::default())?;
    let plants = Smooth(DampedOscillators(0.5, vec![0.1, 0.3, 0.2, 0.05]));
    let k = HurwitzPolynomial::binomial(1, 1.0); // k_1 = 1: p(s) = s + 1
    let law = StateLaw::new(Gains::new(3.0, 2.2, 18.0, 2.0), k)?;
    let cl = ClosedLoop::new(graph, game, plants, law)?;
    // start at x = (1, -1, 2, 0), at rest, estimates and integral states zero
    let x = [1.0, -1.0, 2.0, 0.0];
    let x0 = cl.initial_state().decisions(&x)?.build();
    let config = SimConfig::new(200.0).samples(401).method(Method::Tsit45);
    let run = simulate(&cl, &x0, &eq.x, &config.tolerances(1e-9, 1e-11))?;
    let last = run.times.len() - 1;
    println!("Nash equilibrium: {:?} (‖F‖ = {:.1e})", eq.x, eq.residual);
    println!("x(t_end):         {:?}", run.decisions_at(last));
    let (rel, steps, stop) = (run.relative_distance()[last], run.stats.steps, &run.stop);
    println!("relative distance {rel:.2e} after {steps} steps ({stop})");
    Ok(())
}
