//! Oracles shared by the integration tests.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use nashflow::closed_loop::ClosedLoop;
use nashflow::control::{HurwitzPolynomial, StateLaw};
use nashflow::dynamics::PlayerDynamics;
use nashflow::game::Game;
use nashflow::graph::Digraph;
use nashflow::graph::Player;

/// The Jacobian of F for a quadratic game, G (constant), and g = F(0).
pub fn affine_pseudo_gradient<G: Game + ?Sized>(game: &G) -> (DMatrix<f64>, DVector<f64>) {
    let nm = game.players() * game.dim();
    let g = nashflow::game::pseudo_gradient_jacobian(game, &vec![0.0; nm]);
    let f0 = nashflow::game::pseudo_gradient(game, &vec![0.0; nm]);
    (g, DVector::from_vec(f0))
}

/// F(d, x̂) = G_own d + G_est x̂ + g0 for an affine game, split by what player i reads: its own
/// decision d_i (own columns) and its estimates x̂^i of the others (N·m columns per player).
pub fn split_pseudo_gradient<G: Game + ?Sized>(
    game: &G,
) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>) {
    let (n, m) = (game.players(), game.dim());
    let nm = n * m;
    let (g_full, g0) = affine_pseudo_gradient(game);
    let mut g_own = DMatrix::zeros(nm, nm);
    let mut g_est = DMatrix::zeros(nm, n * nm);
    for i in 0..n {
        for j in 0..n {
            for a in 0..m {
                for b in 0..m {
                    let v = g_full[(i * m + a, j * m + b)];
                    if i == j {
                        g_own[(i * m + a, j * m + b)] = v;
                    } else {
                        g_est[(i * m + a, i * nm + j * m + b)] = v;
                    }
                }
            }
        }
    }
    (g_own, g_est, g0)
}

/// The estimator (s.algc) stacked, dx̂/dt = −α3 (E x̂ − P d) with E = (L⊗I_N)⊗I_m + M⊗I_m and
/// P = (M⊗I_m)(1_N ⊗ I_{Nm}), from the decisions d its pinning terms read: (E, P).
pub fn estimator_blocks(graph: &Digraph, m: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = graph.players();
    let nm = n * m;
    let lap = graph.laplacian();
    let adj = graph.adjacency();
    let im = DMatrix::<f64>::identity(m, m);
    let l_big = lap.kronecker(&DMatrix::identity(n, n)).kronecker(&im);
    let mut m_diag = DMatrix::zeros(n * n, n * n);
    for i in 0..n {
        for j in 0..n {
            m_diag[(i * n + j, i * n + j)] = adj[(i, j)];
        }
    }
    let m_big = m_diag.kronecker(&im);
    let ones = DMatrix::from_fn(n, 1, |_, _| 1.0).kronecker(&DMatrix::<f64>::identity(nm, nm));
    (&l_big + &m_big, m_big * ones)
}

/// The closed loop of an affine game (a quadratic one) with integrator players, assembled explicitly in the
/// paper's stacked coordinates (x, x^(1), …, x^(n−1), y, x̂) as one matrix: (csys) is linear.
pub fn stacked_matrix<G: Game + ?Sized>(
    graph: &Digraph,
    game: &G,
    law: &StateLaw,
) -> (DMatrix<f64>, DVector<f64>) {
    let (n, m, order) = (graph.players(), game.dim(), law.order());
    let nm = n * m;
    let size = order * nm + nm + n * n * m;
    let (g_own, g_est, g0) = split_pseudo_gradient(game);
    let gains = law.gains();
    let k = law.polynomial().coefficients();
    let eps = gains.eps;
    let mut a = DMatrix::zeros(size, size);
    let mut c = DVector::zeros(size);
    let x_block = |l: usize| l * nm; // x^(l)
    let y0 = order * nm;
    let e0 = y0 + nm;
    let eye = DMatrix::<f64>::identity(nm, nm);
    for l in 0..order - 1 {
        a.view_mut((x_block(l), x_block(l + 1)), (nm, nm))
            .copy_from(&eye);
    }
    let xn = x_block(order - 1);
    // x^(n) = −Σ ε^{n−l} k_l x^(l) − α1 F − α2 y
    for l in 1..order {
        let coef = -eps.powi((order - l) as i32) * k[l - 1];
        a.view_mut((xn, x_block(l)), (nm, nm))
            .copy_from(&(&eye * coef));
    }
    a.view_mut((xn, 0), (nm, nm))
        .copy_from(&(&g_own * -gains.alpha1));
    a.view_mut((xn, e0), (nm, n * nm))
        .copy_from(&(&g_est * -gains.alpha1));
    a.view_mut((xn, y0), (nm, nm))
        .copy_from(&(&eye * -gains.alpha2));
    c.rows_mut(xn, nm).copy_from(&(&g0 * -gains.alpha1));
    // ẏ = Σ ε^{1−l} k_l x^(l) + α1/ε^{n−1} F
    let fy = gains.alpha1 / eps.powi(order as i32 - 1);
    for l in 1..order {
        a.view_mut((y0, x_block(l)), (nm, nm))
            .copy_from(&(&eye * (eps.powi(1 - l as i32) * k[l - 1])));
    }
    a.view_mut((y0, 0), (nm, nm)).copy_from(&(&g_own * fy));
    a.view_mut((y0, e0), (nm, n * nm)).copy_from(&(&g_est * fy));
    c.rows_mut(y0, nm).copy_from(&(&g0 * fy));
    // dx̂/dt = −α3 (((L⊗I_N)⊗I_m) x̂ + (M⊗I_m)(x̂ − 1_N⊗x))
    let (e, p) = estimator_blocks(graph, m);
    a.view_mut((e0, e0), (n * nm, n * nm))
        .copy_from(&(e * -gains.alpha3));
    a.view_mut((e0, 0), (n * nm, nm))
        .copy_from(&(p * gains.alpha3));
    (a, c)
}

/// (csys1) for an affine game (F with a constant Jacobian) with integrator players in raw coordinates, assembled from
/// the paper's equations: the state law's stacked form with its x^(l) (l ≥ 1) feedback moved
/// to the observer's z^(l), and the printed observer
/// dz^(l−1)/dt = z^(l) + (ε^l β_l/μ^l)(x − z), dz^(n−1)/dt = (ε^n β_n/μ^n)(x − z).
pub fn raw_output_matrix<G: Game + ?Sized>(
    graph: &Digraph,
    game: &G,
    law: &StateLaw,
    mu: f64,
    beta: &HurwitzPolynomial,
) -> (DMatrix<f64>, DVector<f64>) {
    let (a_state, c_state) = stacked_matrix(graph, game, law);
    let (n, m, order) = (graph.players(), game.dim(), law.order());
    let nm = n * m;
    let s = a_state.nrows();
    let size = s + order * nm;
    let mut a = DMatrix::zeros(size, size);
    a.view_mut((0, 0), (s, s)).copy_from(&a_state);
    let mut c = DVector::zeros(size);
    c.rows_mut(0, s).copy_from(&c_state);
    let (xn, y0, z0) = ((order - 1) * nm, order * nm, s);
    for row in [xn, y0] {
        for lvl in 1..order {
            let block = a.view((row, lvl * nm), (nm, nm)).clone_owned();
            a.view_mut((row, z0 + lvl * nm), (nm, nm)).copy_from(&block);
            a.view_mut((row, lvl * nm), (nm, nm)).fill(0.0);
        }
    }
    let eps = law.gains().eps;
    let eye = DMatrix::<f64>::identity(nm, nm);
    let b = beta.coefficients(); // β_n..β_1, constant term first
    for lvl in 1..=order {
        let gain = (eps / mu).powi(lvl as i32) * b[order - lvl];
        let row = z0 + (lvl - 1) * nm;
        if lvl < order {
            a.view_mut((row, z0 + lvl * nm), (nm, nm)).copy_from(&eye);
        }
        a.view_mut((row, 0), (nm, nm)).copy_from(&(&eye * gain));
        a.view_mut((row, z0), (nm, nm)).copy_from(&(&eye * -gain));
    }
    (a, c)
}

/// Our layout → the paper's stacked coordinates.
pub fn to_stacked<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    state: &[f64],
) -> DVector<f64> {
    let l = cl.layout();
    let (n, order) = (l.players(), l.order());
    let mut v = Vec::with_capacity(l.len());
    for lvl in 0..order {
        for i in Player::all(n) {
            v.extend_from_slice(&state[l.derivative(i, lvl)]);
        }
    }
    for i in Player::all(n) {
        v.extend_from_slice(&state[l.integral(i)]);
    }
    for i in Player::all(n) {
        v.extend_from_slice(&state[l.estimates(i)]);
    }
    DVector::from_vec(v)
}

/// Whether the closed loop's right-hand side and Jacobian-vector product equal the stacked
/// affine form ż = A z + c at a fixed state and direction (to 1e-11 relative), and if not, by
/// how much they differ.
pub fn matches_stacked<G: Game, D: PlayerDynamics>(
    cl: &ClosedLoop<G, D>,
    a: &DMatrix<f64>,
    c: &DVector<f64>,
) -> Result<(), String> {
    let len = cl.layout().len();
    let state: Vec<f64> = (0..len)
        .map(|k| ((k * 31 % 17) as f64 - 8.0) * 0.21)
        .collect();
    let dir: Vec<f64> = (0..len)
        .map(|k| ((k * 13 % 11) as f64 - 5.0) * 0.3)
        .collect();
    let mut out = vec![0.0; len];
    cl.rhs_into(0.0, &state, &mut out);
    let expected = a * to_stacked(cl, &state) + c;
    let err = (to_stacked(cl, &out) - &expected).amax();
    if err >= 1e-11 * (1.0 + expected.amax()) {
        return Err(format!("rhs error {err}"));
    }
    cl.jvp_into(0.0, &state, &dir, &mut out);
    let expected = a * to_stacked(cl, &dir);
    let err = (to_stacked(cl, &out) - &expected).amax();
    if err >= 1e-11 * (1.0 + expected.amax()) {
        return Err(format!("jvp error {err}"));
    }
    Ok(())
}

/// A scenario's run, from its reference Nash equilibrium.
pub fn simulate_problem(problem: &nashflow::scenario::Problem) -> nashflow::sim::SimResult {
    use nashflow::game::{NewtonOptions, solve_equilibrium};
    let eq = solve_equilibrium(problem.closed_loop().game(), &NewtonOptions::default()).unwrap();
    problem
        .closed_loop()
        .simulate(problem.initial(), &eq.x, problem.sim())
        .unwrap()
}
