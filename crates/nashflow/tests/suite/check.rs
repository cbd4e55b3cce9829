//! The checker against independent numbers: the closed-form Jacobian of Example 2's market
//! game, Lyapunov residuals, an eigen-decomposition of the explicitly assembled closed loop,
//! and a measured run.

use nalgebra::DMatrix;
use nashflow::check::{CheckId, CheckOptions};
use nashflow::closed_loop::ClosedLoop;
use nashflow::control::{Gains, HurwitzPolynomial, StateLaw};
use nashflow::dynamics::Integrator;
use nashflow::game::{NewtonOptions, QuadraticGame, solve_equilibrium};
use nashflow::graph::{Digraph, Edge, Player};
use nashflow::scenario::Problem;
use nashflow::sim::metrics;
use std::path::PathBuf;

use crate::common;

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
        let r = sc.closed_loop().check(&CheckOptions::default());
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
        // pinned (to 1e-6 relative): the same law gains, so the same ρ for both files
        let rho_pins = [
            -0.01485336685773278,
            11.090194418270682,
            0.00625,
            -0.23604841825268869,
        ];
        for (got, pin) in r.rho.unwrap().into_iter().zip(rho_pins) {
            assert!(close(got, pin, 1e-6), "{file}: ρ {got} vs {pin}");
        }
        if file.contains("output") {
            assert!(r.r_residual.unwrap() <= 1e-10);
            let pins = [
                -6.0398533668577326,
                -1.717325112979317,
                0.015625,
                -0.38017568554465747,
                -1021964.8972490114,
            ];
            for (got, pin) in r.rho_hat.unwrap().into_iter().zip(pins) {
                assert!(close(got, pin, 1e-6), "{file}: ρ̂ {got} vs {pin}");
            }
        } else {
            assert!(r.rho_hat.is_none() && r.r_residual.is_none());
        }
    }
}

#[test]
fn example1_residuals_both_laws() {
    for file in ["paper-example1-state.toml", "paper-example1-output.toml"] {
        let sc = Problem::load(&shipped(file), &[]).unwrap();
        let r = sc.closed_loop().check(&CheckOptions::default());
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

/// Re λ of a dense matrix, by faer's eigen-decomposition.
fn real_parts(a: &DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let fa = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)]);
    fa.eigenvalues()
        .expect("eigenvalues")
        .iter()
        .map(|z| z.re)
        .collect()
}

/// `got` within `rel` of `want`, relatively.
fn close(got: f64, want: f64, rel: f64) -> bool {
    (got - want).abs() <= rel * want.abs()
}

/// Example 1's numbers, pinned (to 1e-6 relative) and each recomputed here from the paper's
/// data without the checker: Lemma lem.M's spectrum of L ⊗ I_N + M, the spectral abscissa of
/// both closed loops linearised at the equilibrium (v = 0: the drag's derivative vanishes, so
/// the players are double integrators there), and ρ1..ρ4 / ρ̂1..ρ̂5 of the printed formulas
/// specialised to n = 2 with the inputs in closed form.
#[test]
fn example1_numbers_are_pinned_and_recomputed() {
    // table tab.veh: mass, frontal area, drag coefficient
    const VEHICLES: [(f64, f64, f64); 10] = [
        (1800.0, 2.180, 1.526),
        (1775.0, 2.165, 1.649),
        (825.0, 1.634, 1.052),
        (1025.0, 1.746, 1.281),
        (1200.0, 1.844, 1.359),
        (1450.0, 1.983, 1.420),
        (970.0, 1.715, 1.138),
        (1500.0, 2.011, 1.409),
        (1320.0, 1.911, 1.389),
        (1670.0, 2.107, 1.514),
    ];
    let state = Problem::load(&shipped("paper-example1-state.toml"), &[]).unwrap();
    let output = Problem::load(&shipped("paper-example1-output.toml"), &[]).unwrap();
    let rs = state.closed_loop().check(&CheckOptions::default());
    let ro = output.closed_loop().check(&CheckOptions::default());
    let pinned = |what: &str, got: f64, recomputed: f64, pin: f64| {
        assert!(
            close(got, recomputed, 1e-9),
            "{what}: {got} vs recomputed {recomputed}"
        );
        assert!(close(got, pin, 1e-6), "{what}: {got} vs pinned {pin}");
    };

    // Lemma lem.M: min Re λ(L ⊗ I_N + M), M = diag over (i, j) of a_ij
    let graph = state.closed_loop().graph();
    let (lap, adj) = (graph.laplacian(), graph.adjacency());
    let n = graph.players();
    let mut h = lap.kronecker(&DMatrix::identity(n, n));
    for i in 0..n {
        for j in 0..n {
            h[(i * n + j, i * n + j)] += adj[(i, j)];
        }
    }
    let lemma_m = real_parts(&h).into_iter().fold(f64::INFINITY, f64::min);
    pinned(
        "lemma M",
        rs.lemma_m_min_real_eig,
        lemma_m,
        4.788909307708837e-2,
    );

    // spectral abscissae of (csys) and (csys1) linearised at the equilibrium
    let law = state.closed_loop().law();
    let game = state.closed_loop().game();
    let (a, _) = common::stacked_matrix(graph, game, law.paper().unwrap());
    let abscissa = |a: &DMatrix<f64>| real_parts(a).into_iter().fold(f64::NEG_INFINITY, f64::max);
    pinned(
        "state abscissa",
        rs.spectral_abscissa.unwrap(),
        abscissa(&a),
        -0.21679954242326177,
    );
    let (mu, beta) = (0.02, HurwitzPolynomial::binomial(2, 1.0));
    let (a, _) = common::raw_output_matrix(
        graph,
        output.closed_loop().game(),
        output.closed_loop().law().paper().unwrap(),
        mu,
        &beta,
    );
    pinned(
        "output abscissa",
        ro.spectral_abscissa.unwrap(),
        abscissa(&a),
        -0.2282278575956817,
    );

    // the certificates for n = 2, k1 = 1 (p(s) = s + 1), in closed form:
    // P = 1/2 (A = −1), p̄ = (2·P + 2)² = 9; formation game ω = 2/N, θ = (N + 2)/N; l_x = 0;
    // l_x^(1) = max_i ρ A_i C_d,i · v_max / m_i (the derivative of ρAC_d v|v|/(2m) on |v| ≤ 10)
    let (nf, big_n, k1, e) = (2.0, 10.0, 1.0, 2.0);
    let (a1, a2, a3) = (3.0, 2.2, 18.0);
    let (w, th, lx) = (2.0 / big_n, (big_n + 2.0) / big_n, 0.0);
    let l1 = VEHICLES
        .iter()
        .map(|(m, area, cd)| 1.225 * area * cd * 10.0 / m)
        .fold(0.0, f64::max);
    let (pb, s, en1, en) = (9.0, l1 * e, e, e * e);
    let lmax = l1.max(lx);
    let rho = [
        (k1 * w * a1 - k1 * k1 * a2 - lx * (2.0 * k1 + nf) - k1 * s) / (2.0 * en1),
        (2.0 * en - 2.0 * big_n * en1 - lmax * en1 * (nf + k1) - pb * (lx + s + th * a1 + nf * a2))
            / (2.0 * en1),
        (a2 / nf - lx - s) / (2.0 * en1),
        a3 - e * e - th * a1 / (2.0 * en1) * (nf - 1.0 + k1 * th / w),
    ];
    let rho_pins = [
        -0.4133652041463417,
        -26.160382449756103,
        0.26163479585365856,
        7.6999999999999895,
    ];
    for (k, (got, (want, pin))) in rs
        .rho
        .unwrap()
        .iter()
        .zip(rho.iter().zip(rho_pins))
        .enumerate()
    {
        pinned(&format!("rho{}", k + 1), *got, *want, pin);
    }
    // ρ̂ with μ̄ = k1 = 1 (n = 2) and R from RB + BᵀR = −I, B of (ct.sys) for β = (2, 1)
    // ((s + 1)²): B = [[−β1, 1], [−β2, 0]] gives R = [[1/2, −1/2], [−1/2, 3/2]] and
    // r̄ = max_i 4 r_i2² + 1 = 4·(3/2)² + 1 = 10
    let b = DMatrix::from_row_slice(2, 2, &[-2.0, 1.0, -1.0, 0.0]);
    let r = DMatrix::from_row_slice(2, 2, &[0.5, -0.5, -0.5, 1.5]);
    assert!((&r * &b + b.transpose() * &r + DMatrix::identity(2, 2)).amax() < 1e-15);
    let (mb, rb) = (1.0, 10.0);
    let sum_k2 = 2.0 * nf * en * k1 * k1;
    let rho_hat = [
        (k1 * w * a1 - 2.0 * k1 * k1 * a2 - 2.0 * lx * (nf + k1) - k1 * s - nf * k1 * mb * en1)
            / (2.0 * en1),
        (en - en1 * (pb / 16.0 + 2.0 * big_n + (k1 + 2.0 * nf) * lmax)
            - pb * (th * a1 + 2.0 * nf * a2 + lx + s))
            / (2.0 * en1),
        ((nf + 1.0) / (2.0 * nf) * a2 - lx - s) / (2.0 * en1),
        a3 - e * e - th * a1 / (2.0 * en1) * (2.0 * nf - 1.0 + k1 * th / w),
        e / mu
            - e * e * mb / 2.0 * (k1 + nf * rb / e + 8.0 * nf * (nf - 1.0) * mb)
            - rb / (2.0 * en1) * (th * a1 + 2.0 * nf * a2 + sum_k2 + lx + s),
    ];
    let rho_hat_pins = [
        -1.9633652041463416,
        -37.36836285804878,
        0.3991347958536586,
        5.899999999999988,
        -25.133652041463456,
    ];
    let got = ro.rho_hat.unwrap();
    for (k, (got, (want, pin))) in got.iter().zip(rho_hat.iter().zip(rho_hat_pins)).enumerate() {
        pinned(&format!("rho_hat{}", k + 1), *got, *want, pin);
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
    let r = sc.closed_loop().check(&CheckOptions::default());
    // the same closed loop assembled in the paper's stacked coordinates and eigen-decomposed
    // unbalanced; that the abscissa is an eigenvalue is confirmed independently by the
    // smallest singular value of A − λI (nalgebra's SVD)
    let graph = sc.closed_loop().graph().clone();
    let law = sc.closed_loop().law().paper().unwrap().clone();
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
        let r = sc.closed_loop().check(&CheckOptions::default());
        let predicted = r.predicted_rate.unwrap();
        let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
        let run = sc
            .closed_loop()
            .simulate(sc.initial(), &eq.x, sc.sim())
            .unwrap();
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
    let r = sc.closed_loop().check(&CheckOptions::default());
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
    let cl = ClosedLoop::new(graph, game, Integrator::new(2).unwrap(), law)
        .unwrap()
        .into_dyn();
    let r = cl.check(&CheckOptions::default());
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
    let own = sc.gains().unwrap();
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
        let r = sc
            .closed_loop()
            .simulate(sc.initial(), &eq.x, sc.sim())
            .unwrap();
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
    let r = sc.closed_loop().check(&CheckOptions::default());
    assert!(r.item(CheckId::StateCertificate).unwrap().verdict.holds());
}
