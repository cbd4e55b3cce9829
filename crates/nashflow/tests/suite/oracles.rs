//! Tests of the closed loop against independent oracles: the matrix exponential of the linear
//! estimator, the stacked Kronecker form (csys) assembled explicitly, closed-form equilibria,
//! and cross-checks between integration methods.

use nalgebra::{DMatrix, DVector};
use nashflow::closed_loop::{ClosedLoop, DynClosedLoop};
use nashflow::control::{Gains, HurwitzPolynomial, Message, StateLaw, estimator_rhs_into};
use nashflow::dynamics::Integrator;
use nashflow::game::{NewtonOptions, QuadraticGame, solve_equilibrium};
use nashflow::graph::{Digraph, Edge, Player};
use nashflow::sim::SimConfig;
use nashflow::solve::{Method, OdeSystem, SolverConfig, with_integrator};
use proptest::prelude::*;

use crate::common;
use common::{affine_pseudo_gradient, stacked_matrix, to_stacked};
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// A seeded runner: the same cases on every machine.
pub(crate) fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(
        Config {
            cases,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
    )
}

/// A directed ring 1→2→…→N→1 (strongly connected) plus random chords, random weights in
/// [0.2, 3): weight-unbalanced in general.
pub(crate) fn digraph_strategy(n_range: std::ops::Range<usize>) -> impl Strategy<Value = Digraph> {
    n_range
        .prop_flat_map(|n| {
            (
                Just(n),
                prop::collection::vec(0.2f64..3.0, n),
                prop::collection::vec((0..n, 0..n, 0.2f64..3.0), 0..2 * n),
            )
        })
        .prop_map(|(n, ring_w, chords)| {
            let mut edges: Vec<Edge> = (0..n)
                .map(|i| Edge {
                    from: Player::new(i),
                    to: Player::new((i + 1) % n),
                    weight: ring_w[i],
                })
                .collect();
            for (a, b, w) in chords {
                let exists = edges
                    .iter()
                    .any(|e| e.from.index() == a && e.to.index() == b);
                if a != b && !exists {
                    edges.push(Edge {
                        from: Player::new(a),
                        to: Player::new(b),
                        weight: w,
                    });
                }
            }
            Digraph::from_edges(n, &edges).unwrap()
        })
}

/// A random quadratic game with symmetric Q_i; `monotone` adds a multiple of the identity large
/// enough to make the pseudo-gradient Jacobian strongly monotone.
pub(crate) fn quadratic_strategy(n: usize, m: usize) -> impl Strategy<Value = QuadraticGame> {
    let nm = n * m;
    (
        prop::collection::vec(prop::collection::vec(-0.3f64..0.3, nm * nm), n),
        prop::collection::vec(prop::collection::vec(-2.0f64..2.0, nm), n),
    )
        .prop_map(move |(raw, q)| {
            let mats: Vec<Vec<Vec<f64>>> = raw
                .iter()
                .map(|r| {
                    (0..nm)
                        .map(|a| {
                            (0..nm)
                                .map(|b| {
                                    let s = 0.5 * (r[a * nm + b] + r[b * nm + a]);
                                    if a == b { s + 1.0 + 0.3 * nm as f64 } else { s }
                                })
                                .collect()
                        })
                        .collect()
                })
                .collect();
            QuadraticGame::new(m, &mats, &q).unwrap()
        })
}

/// The estimator (s.algc) alone with the decisions x frozen.
struct FrozenEstimator<'a> {
    graph: &'a Digraph,
    x: &'a [f64],
    zero: &'a [f64],
    m: usize,
    alpha3: f64,
}

impl FrozenEstimator<'_> {
    fn eval(&self, y: &[f64], x: &[f64], out: &mut [f64]) {
        let s = self.graph.players() * self.m;
        for i in Player::all(self.graph.players()) {
            let inbox = self.graph.in_neighbours(i).map(|(k, w)| Message {
                from: k,
                weight: w,
                estimates: &y[k.index() * s..(k.index() + 1) * s],
                decision: &x[k.index() * self.m..(k.index() + 1) * self.m],
            });
            estimator_rhs_into(
                self.alpha3,
                &y[i.index() * s..(i.index() + 1) * s],
                inbox,
                &mut out[i.index() * s..(i.index() + 1) * s],
            );
        }
    }
}

impl OdeSystem for FrozenEstimator<'_> {
    type Preconditioner = nashflow::solve::Unpreconditioned;
    fn preconditioner(&self) -> Self::Preconditioner {
        nashflow::solve::Unpreconditioned
    }
    fn len(&self) -> usize {
        let n = self.graph.players();
        n * n * self.m
    }
    fn rhs_into(&self, _t: f64, y: &[f64], out: &mut [f64]) {
        self.eval(y, self.x, out);
    }
    fn jvp_into(&self, _t: f64, _y: &[f64], v: &[f64], out: &mut [f64]) {
        // affine in y: the JVP is the map with the frozen decisions set to zero
        self.eval(v, self.zero, out);
    }
}

#[test]
fn estimator_with_frozen_decisions_equals_the_matrix_exponential() {
    let mut runner = runner(8);
    runner
        .run(&(digraph_strategy(2..6), 1usize..3), |(graph, m)| {
            let n = graph.players();
            let alpha3 = 1.7;
            let x: Vec<f64> = (0..n * m).map(|k| (k as f64 * 0.37).sin() * 3.0).collect();
            let y0: Vec<f64> = (0..n * n * m).map(|k| (k as f64 * 0.91).cos()).collect();
            let t = 1.3;
            let zero = vec![0.0; n * m];
            let sys = FrozenEstimator {
                graph: &graph,
                x: &x,
                zero: &zero,
                m,
                alpha3,
            };
            let config = SolverConfig {
                method: Method::Tsit45,
                rtol: 1e-11,
                atol: vec![1e-13],
                max_steps: 1_000_000,
                ..SolverConfig::default()
            };
            let y_num = with_integrator(&sys, &y0, &config, |integ| {
                integ.set_stop_time(t).unwrap();
                while integ.t() < t {
                    integ.step().unwrap();
                }
                integ.state().to_vec()
            })
            .unwrap();
            // Oracle: x̂(t) = 1⊗x + exp(−α3 ((L⊗I_N + M)⊗I_m) t)(x̂0 − 1⊗x)
            let l = graph.laplacian();
            let a = graph.adjacency();
            let mut big = l.kronecker(&DMatrix::identity(n, n));
            for i in 0..n {
                for j in 0..n {
                    big[(i * n + j, i * n + j)] += a[(i, j)];
                }
            }
            let big = big.kronecker(&DMatrix::identity(m, m));
            let ones_x = DVector::from_iterator(n * n * m, (0..n).flat_map(|_| x.iter().copied()));
            let e = (big * (-alpha3 * t)).exp();
            let y_exact = &ones_x + e * (DVector::from_vec(y0.clone()) - &ones_x);
            let err = (DVector::from_vec(y_num) - &y_exact).amax();
            prop_assert!(err < 1e-8, "N = {n}, m = {m}: max error {err}");
            Ok(())
        })
        .unwrap();
}

#[test]
fn assembled_rhs_and_jvp_equal_the_stacked_kronecker_form() {
    let mut runner = runner(24);
    let strategy = (digraph_strategy(2..6), 1usize..3, 1usize..5).prop_flat_map(|(g, m, order)| {
        let n = g.players();
        (Just(g), quadratic_strategy(n, m), Just(order), 0.5f64..3.0)
    });
    runner
        .run(&strategy, |(graph, game, order, eps)| {
            let law = StateLaw::new(
                Gains {
                    alpha1: 1.3,
                    alpha2: 0.7,
                    alpha3: 2.1,
                    eps,
                },
                HurwitzPolynomial::binomial(order - 1, 1.5),
            )
            .unwrap();
            let (a, c) = stacked_matrix(&graph, &game, &law);
            let cl = ClosedLoop::new(graph, game, Integrator::new(order).unwrap(), law)
                .unwrap()
                .into_dyn();
            let matched = common::matches_stacked(&cl, &a, &c);
            prop_assert!(matched.is_ok(), "{:?}", matched);
            Ok(())
        })
        .unwrap();
}

/// Our layout (plant, y, x̂, scaled observer errors ẽ) → the raw stacked coordinates of
/// (csys1): x^(0..n−1), y, x̂, then z^(0..n−1) = x^(l) + (ε/μ)^l ẽ^(l), each stacked over
/// players. Linear and constant, so it maps states, derivatives and directions alike.
fn to_raw(cl: &DynClosedLoop, ratio: f64, state: &[f64]) -> DVector<f64> {
    let l = cl.layout();
    let (n, m, order) = (l.players(), l.dim(), l.order());
    let mut v = to_stacked(cl, state).as_slice().to_vec();
    for lvl in 0..order {
        for i in Player::all(n) {
            let x = &state[l.derivative(i, lvl)];
            let e = &state[l.observer(i)][lvl * m..(lvl + 1) * m];
            v.extend(x.iter().zip(e).map(|(x, e)| x + ratio.powi(lvl as i32) * e));
        }
    }
    DVector::from_vec(v)
}

/// The inverse of [`to_raw`].
fn from_raw(cl: &DynClosedLoop, ratio: f64, raw: &DVector<f64>) -> Vec<f64> {
    let l = cl.layout();
    let (n, m, order) = (l.players(), l.dim(), l.order());
    let nm = n * m;
    let mut state = vec![0.0; l.len()];
    let mut at = 0;
    let mut take = |range: std::ops::Range<usize>, state: &mut [f64]| {
        let len = range.len();
        state[range].copy_from_slice(&raw.as_slice()[at..at + len]);
        at += len;
    };
    for lvl in 0..order {
        for i in Player::all(n) {
            take(l.derivative(i, lvl), &mut state);
        }
    }
    for i in Player::all(n) {
        take(l.integral(i), &mut state);
    }
    for i in Player::all(n) {
        take(l.estimates(i), &mut state);
    }
    let z0 = order * nm + nm + n * nm;
    for lvl in 0..order {
        for i in Player::all(n) {
            for c in 0..m {
                let z = raw[z0 + lvl * nm + i.index() * m + c];
                let x = state[l.derivative(i, lvl)][c];
                state[l.observer(i).start + lvl * m + c] = (z - x) / ratio.powi(lvl as i32);
            }
        }
    }
    state
}

#[test]
fn output_law_rhs_and_jacobian_equal_the_raw_observer_form() {
    // non-palindromic k and β, so that a reversed coefficient order shows
    let polys = |order: usize| match order {
        2 => (vec![1.5], vec![2.0, 3.0]), // k: s + 1.5; β: (s+1)(s+2)
        _ => (vec![3.0, 4.0], vec![8.0, 14.0, 7.0]), // k: (s+1)(s+3); β: (s+1)(s+2)(s+4)
    };
    let cases = std::cell::Cell::new(0);
    for order in [2, 3] {
        for m in [1, 2] {
            let strategy = (digraph_strategy(3..4), 0.6f64..2.5, 0.05f64..0.5).prop_flat_map(
                move |(g, eps, mu)| (Just(g), quadratic_strategy(3, m), Just(eps), Just(mu)),
            );
            runner(4)
                .run(&strategy, |(graph, game, eps, mu)| {
                    let (k, b) = polys(order);
                    let law = StateLaw::new(
                        Gains {
                            alpha1: 1.3,
                            alpha2: 0.7,
                            alpha3: 2.1,
                            eps,
                        },
                        HurwitzPolynomial::new(k).unwrap(),
                    )
                    .unwrap();
                    let beta = HurwitzPolynomial::new(b).unwrap();
                    let (a, c) = common::raw_output_matrix(&graph, &game, &law, mu, &beta);
                    let observer = nashflow::control::Observer::new(eps, mu, beta).unwrap();
                    let cl = ClosedLoop::new(graph, game, Integrator::new(order).unwrap(), law)
                        .unwrap()
                        .with_observer(observer)
                        .unwrap()
                        .into_dyn();
                    let ratio = eps / mu;
                    let len = cl.layout().len();
                    prop_assert_eq!(a.nrows(), len);
                    // a state given in raw coordinates (z near x, as in a run)
                    let raw = DVector::from_fn(len, |k, _| ((k * 31 % 17) as f64 - 8.0) * 0.21);
                    let state = from_raw(&cl, ratio, &raw);
                    let mut out = vec![0.0; len];
                    cl.rhs_into(0.0, &state, &mut out);
                    let expected = &a * &raw + &c;
                    let got = to_raw(&cl, ratio, &out);
                    let err = (&got - &expected).amax();
                    prop_assert!(
                        err < 1e-10 * (1.0 + expected.amax()),
                        "n = {order}, m = {m}: rhs error {err}"
                    );
                    // the Jacobian, column by column through the JVP
                    let mut unit = DVector::zeros(len);
                    for col in 0..len {
                        unit[col] = 1.0;
                        let dir = from_raw(&cl, ratio, &unit);
                        unit[col] = 0.0;
                        cl.jvp_into(0.0, &state, &dir, &mut out);
                        let got = to_raw(&cl, ratio, &out);
                        let err = (&got - a.column(col)).amax();
                        prop_assert!(
                            err < 1e-10 * (1.0 + a.column(col).amax()),
                            "n = {order}, m = {m}: Jacobian column {col} error {err}"
                        );
                    }
                    cases.set(cases.get() + 1);
                    Ok(())
                })
                .unwrap();
        }
    }
    assert_eq!(cases.get(), 16);
}

#[test]
fn quadratic_games_converge_to_their_closed_form_equilibrium() {
    let cases = std::cell::Cell::new(0);
    for order in 1..=3 {
        for m in 1..=2 {
            let strategy = (digraph_strategy(3..5), 0u8..1).prop_flat_map(move |(g, _)| {
                let n = g.players();
                (Just(g), quadratic_strategy(n, m))
            });
            runner(1)
                .run(&strategy, |(graph, game)| {
                    let (g, g0) = affine_pseudo_gradient(&game);
                    let x_star = g.lu().solve(&(-g0)).unwrap();
                    let newton = solve_equilibrium(&game, &NewtonOptions::default()).unwrap();
                    prop_assert!((DVector::from_vec(newton.x.clone()) - &x_star).amax() < 1e-10);
                    let law = StateLaw::new(
                        Gains {
                            alpha1: 3.0,
                            alpha2: 2.2,
                            alpha3: 18.0,
                            eps: 2.0,
                        },
                        HurwitzPolynomial::binomial(order - 1, 1.0),
                    )
                    .unwrap();
                    let cl = ClosedLoop::new(graph, game, Integrator::new(order).unwrap(), law)
                        .unwrap()
                        .into_dyn();
                    let l = *cl.layout();
                    let mut init = vec![0.0; l.len()];
                    for i in Player::all(l.players()) {
                        for (k, v) in init[l.decision(i)].iter_mut().enumerate() {
                            *v = 2.0 + i.index() as f64 - k as f64;
                        }
                    }
                    let config = SimConfig {
                        t_end: 150.0,
                        samples: 301,
                        solver: SolverConfig {
                            method: Method::Tsit45,
                            rtol: 1e-9,
                            atol: vec![1e-11],
                            max_steps: 1_000_000,
                            ..SolverConfig::default()
                        },
                        divergence_bound: 1e12,
                        ..SimConfig::default()
                    };
                    let r = cl.simulate(&init, x_star.as_slice(), &config).unwrap();
                    prop_assert!(r.stop.is_finished());
                    let rel = *r.relative_distance().last().unwrap();
                    prop_assert!(
                        rel < 1e-6,
                        "order {order}, m = {m}: relative distance {rel}"
                    );
                    cases.set(cases.get() + 1);
                    Ok(())
                })
                .unwrap();
        }
    }
    assert_eq!(cases.get(), 6);
}

#[test]
fn random_digraphs_give_lemma_m_spectra_and_a_valid_q() {
    runner(48)
        .run(&digraph_strategy(2..9), |graph| {
            let n = graph.players();
            let (lap, adj) = (graph.laplacian(), graph.adjacency());
            for j in 0..n {
                // block j of L ⊗ I_N + M: L + diag(a_1j, …, a_Nj)
                let mut h = lap.clone();
                for i in 0..n {
                    h[(i, i)] += adj[(i, j)];
                }
                // every player receives from someone on a ring, and some player pins j
                let ev = nashflow::check::local::eigenvalues(&h).unwrap();
                let min_re = ev.iter().map(|z| z.re).fold(f64::INFINITY, f64::min);
                prop_assert!(min_re > 0.0, "block {j}: min Re λ = {min_re}");
                let eye = DMatrix::identity(n, n);
                let q = nashflow::check::lyapunov::solve(&h, &eye).unwrap();
                prop_assert!(nashflow::check::lyapunov::residual(&h, &q, &eye) < 1e-10);
                prop_assert!(
                    q.symmetric_eigenvalues().min() > 0.0,
                    "Q not positive definite"
                );
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn reference_ne_of_random_monotone_quadratic_games_zeroes_f() {
    let strategy = (2usize..6, 1usize..3).prop_flat_map(|(n, m)| quadratic_strategy(n, m));
    runner(32)
        .run(&strategy, |game| {
            let eq = solve_equilibrium(&game, &NewtonOptions::default()).unwrap();
            let f = nashflow::game::pseudo_gradient(&game, &eq.x);
            let norm = f.iter().map(|v| v * v).sum::<f64>().sqrt();
            prop_assert!(norm < 1e-10, "‖F(x*)‖ = {norm}");
            Ok(())
        })
        .unwrap();
}
