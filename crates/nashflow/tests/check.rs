//! The checker against independent numbers: the closed-form Jacobian of Example 2's market
//! game, Lyapunov residuals, an eigen-decomposition of the explicitly assembled closed loop,
//! and a measured run.

use nalgebra::DMatrix;
use nashflow::check::{CheckId, CheckOptions, check};
use nashflow::closed_loop::ClosedLoop;
use nashflow::control::{Gains, HurwitzPolynomial, StateLaw};
use nashflow::dynamics::Integrator;
use nashflow::game::{NewtonOptions, QuadraticGame, solve_equilibrium};
use nashflow::graph::{Digraph, Edge, Player};
use nashflow::scenario::Problem;
use nashflow::sim::{metrics, simulate};
use std::path::PathBuf;

mod common;

fn shipped(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name)
}

const B: [f64; 6] = [36.80, 13.73, 17.14, 20.41, 15.28, 14.07];
const C: [f64; 6] = [0.27, 0.15, 0.23, 0.10, 0.18, 0.32];

/// Example 2's Jacobian of F in closed form: diag(2c_i + p1) + p1·1 1ᵀ.
fn market_jacobian() -> DMatrix<f64> {
    DMatrix::from_fn(6, 6, |i, j| if i == j { 2.0 * C[i] + 0.2 } else { 0.1 })
}

#[test]
fn example2_omega_theta_and_lyapunov_residuals() {
    let jac = market_jacobian();
    let eig = jac.clone().symmetric_eigenvalues();
    for file in ["paper-example2-state.toml", "paper-example2-output.toml"] {
        let sc = Problem::load(&shipped(file), &[]).unwrap();
        let r = check(sc.closed_loop(), &CheckOptions::default());
        assert!((r.omega.unwrap() - eig.min()).abs() < 1e-12, "{file}: ω");
        assert!((r.theta.unwrap() - eig.max()).abs() < 1e-12, "{file}: θ");
        assert!(!r.monotonicity_estimated);
        assert!(r.p_residual.unwrap() <= 1e-10 && r.q_residual.unwrap() <= 1e-10);
        assert!(r.strongly_connected && !r.balanced);
        assert_eq!(
            r.guideline,
            Some(false),
            "the paper's own gains violate the guideline"
        );
        assert_eq!(r.rho.unwrap().len(), 4);
        if file.contains("output") {
            assert!(r.r_residual.unwrap() <= 1e-10);
            assert_eq!(r.rho_hat.unwrap().len(), 5);
        } else {
            assert!(r.rho_hat.is_none() && r.r_residual.is_none());
        }
    }
}

#[test]
fn example1_residuals_both_laws() {
    for file in ["paper-example1-state.toml", "paper-example1-output.toml"] {
        let sc = Problem::load(&shipped(file), &[]).unwrap();
        let r = check(sc.closed_loop(), &CheckOptions::default());
        assert!(
            r.p_residual.unwrap() <= 1e-10 && r.q_residual.unwrap() <= 1e-10,
            "{file}"
        );
        if file.contains("output") {
            assert!(r.r_residual.unwrap() <= 1e-10, "{file}");
        }
        // formation game: ω = 2/N, θ = (N + 2)/N
        assert!((r.omega.unwrap() - 0.2).abs() < 1e-12 && (r.theta.unwrap() - 1.2).abs() < 1e-12);
        assert!(r.predicted_rate.unwrap() > 0.0);
        assert!(
            r.lipschitz_region.is_some(),
            "vehicle drag is only locally Lipschitz"
        );
    }
}

/// Example 2's market game written as a quadratic game: row i of Q_i gives ∇_{x_i}J_i.
fn market_as_quadratic() -> QuadraticGame {
    let (p0, p1) = (200.0, 0.1);
    let q_mat: Vec<Vec<Vec<f64>>> = (0..6)
        .map(|i| {
            (0..6)
                .map(|r| {
                    (0..6)
                        .map(|c| match (r == i, c == i) {
                            (true, true) => 2.0 * C[i] + 2.0 * p1,
                            (true, false) | (false, true) => p1,
                            _ => 0.0,
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    let q: Vec<Vec<f64>> = (0..6)
        .map(|i| {
            (0..6)
                .map(|j| if i == j { B[i] - p0 } else { 0.0 })
                .collect()
        })
        .collect();
    QuadraticGame::new(1, &q_mat, &q).unwrap()
}

#[test]
fn spectral_abscissa_matches_the_explicitly_assembled_closed_loop() {
    let sc = Problem::load(&shipped("paper-example2-state.toml"), &[]).unwrap();
    let r = check(sc.closed_loop(), &CheckOptions::default());
    // the same closed loop assembled in the paper's stacked coordinates and eigen-decomposed
    // unbalanced; that the abscissa is an eigenvalue is confirmed independently by the
    // smallest singular value of A − λI (nalgebra's SVD)
    let graph = sc.closed_loop().graph().clone();
    let law = sc.closed_loop().law().clone();
    let (a, _) = common::stacked_matrix(&graph, &market_as_quadratic(), &law);
    let n = a.nrows();
    let fa = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    let ev = fa.eigenvalues().expect("eigenvalues");
    let top = ev
        .iter()
        .copied()
        .max_by(|x, y| x.re.partial_cmp(&y.re).unwrap())
        .unwrap();
    assert!(top.im.abs() < 1e-9, "the slowest mode is real: {top:?}");
    let sa = top.re;
    let shifted = &a - DMatrix::<f64>::identity(n, n) * sa;
    let sigma_min = shifted.singular_values().min();
    assert!(
        sigma_min <= 1e-9 * a.amax(),
        "σ_min(A − λI) = {sigma_min:e}"
    );
    let got = r.spectral_abscissa.unwrap();
    assert!((got - sa).abs() < 1e-9 * sa.abs().max(1.0), "{got} vs {sa}");
}

#[test]
fn measured_rate_is_within_10_percent_of_the_predicted_one() {
    for file in ["paper-example2-state.toml", "paper-example2-output.toml"] {
        let sc = Problem::load(&shipped(file), &[]).unwrap();
        let r = check(sc.closed_loop(), &CheckOptions::default());
        let predicted = r.predicted_rate.unwrap();
        let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
        let run = simulate(sc.closed_loop(), sc.initial(), &eq.x, sc.sim()).unwrap();
        let measured = metrics::convergence_rate(&run.times, &run.distance).unwrap();
        let rel = (measured - predicted).abs() / predicted;
        assert!(
            rel < 0.10,
            "{file}: measured {measured}, predicted {predicted}"
        );
    }
}

#[test]
fn disconnected_graph_fails_naming_the_unreachable_players() {
    let path = shipped("paper-example2-state.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace(r#""6->1", "#, "");
    let spec = nashflow::scenario::parse(&text, &path, &[]).unwrap();
    let (sc, _) = Problem::build_unconnected(spec.clone(), &path).unwrap();
    let r = check(sc.closed_loop(), &CheckOptions::default());
    assert!(!r.strongly_connected);
    let item = r.item(CheckId::StronglyConnected).unwrap();
    assert!(item.verdict.fails());
    assert!(
        item.reason()
            .contains("players [1] cannot be reached from player 2"),
        "{}",
        item.reason()
    );
    assert!(Problem::build(spec, &path).is_err(), "run must refuse it");
}

#[test]
fn non_monotone_game_fails_with_a_witness() {
    // F(x) = G x with G = [[1, 0], [0, −0.5]] + skew: J_2 concave direction → not monotone
    let q1 = vec![vec![1.0, 0.3], vec![0.3, 0.0]];
    let q2 = vec![vec![0.0, 0.4], vec![0.4, -0.5]];
    let game = QuadraticGame::new(1, &[q1, q2], &[vec![1.0, 0.0], vec![0.0, 1.0]]).unwrap();
    let edges = [
        Edge {
            from: Player::new(0),
            to: Player::new(1),
            weight: 1.0,
        },
        Edge {
            from: Player::new(1),
            to: Player::new(0),
            weight: 1.0,
        },
    ];
    let graph = Digraph::from_edges(2, &edges).unwrap();
    let law = StateLaw::new(
        Gains {
            alpha1: 1.0,
            alpha2: 1.0,
            alpha3: 1.0,
            eps: 1.0,
        },
        HurwitzPolynomial::binomial(1, 1.0),
    )
    .unwrap();
    let cl = ClosedLoop::new(graph, game, Integrator::new(2).unwrap(), law).unwrap();
    let r = check(&cl, &CheckOptions::default());
    let item = r.item(CheckId::StrongMonotonicity).unwrap();
    assert!(item.verdict.fails());
    let w = r.monotonicity_witness.as_ref().expect("a witness pair");
    // verify the witness independently: (x − y)ᵀ(F(x) − F(y)) < 0
    let f = |x: &[f64]| [x[0] + 0.3 * x[1] + 1.0, 0.4 * x[0] - 0.5 * x[1] + 1.0];
    let (fx, fy) = (f(&w.x), f(&w.y));
    let ip: f64 = (0..2).map(|k| (w.x[k] - w.y[k]) * (fx[k] - fy[k])).sum();
    assert!(ip < 0.0 && (ip - w.inner_product).abs() < 1e-12);
    assert!(item.reason().contains("witness"));
    // J_2 is concave in x_2: Assumption 3 fails too
    assert!(r.item(CheckId::Convexity).unwrap().verdict.fails());
}

#[test]
fn tune_finds_faster_gains_and_certified_gains_for_example2() {
    use nashflow::tune::{Bounds, Goal, tune};
    let path = shipped("paper-example2-state.toml");
    let sc = Problem::load(&path, &[]).unwrap();
    let own = sc.gains();
    // the default box: a decade either side
    let fast = tune(sc.tuner(), own, &Bounds::around(&own), Goal::Rate, 200).unwrap();
    let (p0, p1) = (
        fast.original.predicted_rate.unwrap(),
        fast.best.predicted_rate.unwrap(),
    );
    assert!(p1 > 10.0 * p0, "tuned predicted rate {p1} vs {p0}");
    // measured: the tuned scenario really converges faster
    let measured = |g: &nashflow::tune::TunedGains| {
        let sc = sc.with_gains(g).unwrap();
        let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
        let r = simulate(sc.closed_loop(), sc.initial(), &eq.x, sc.sim()).unwrap();
        metrics::convergence_rate(&r.times, &r.distance).unwrap()
    };
    assert!(measured(&fast.best.gains) > 10.0 * measured(&own));
    // certificate: impossible near the paper's gains? reported either way; with a wide box found
    use nashflow::tune::GainAxis::*;
    let wide = Bounds(vec![
        (Eps, 1.0, 200.0),
        (Alpha1, 1.0, 1e4),
        (Alpha2, 0.1, 1e4),
        (Alpha3, 1.0, 1e5),
    ]);
    let cert = tune(sc.tuner(), own, &wide, Goal::Certificate, 200).unwrap();
    assert!(cert.certificate_found);
    assert!(cert.best.certificate_margin.unwrap() > 0.0);
    // and the certified gains really pass the checker
    let sc = sc.with_gains(&cert.best.gains).unwrap();
    let r = check(sc.closed_loop(), &CheckOptions::default());
    assert!(r.item(CheckId::StateCertificate).unwrap().verdict.holds());
}
