//! The baseline laws on the law seam, against oracles assembled by hand: the stacked linear
//! closed loop of a first-order law (direct and cascade) on random quadratic games and
//! weight-unbalanced digraphs, the matrix exponential of that closed loop against a run,
//! and the scenario keys each kind takes.

use nalgebra::{DMatrix, DVector};
use nashflow::closed_loop::ClosedLoop;
use nashflow::control::{
    Apply, AugmentedGradient, ConsensusGradient, FirstOrder, GradientPlay, Law,
};
use nashflow::dynamics::Integrator;
use nashflow::game::{Game, NewtonOptions, solve_equilibrium};
use nashflow::graph::Digraph;
use nashflow::scenario::Problem;
use nashflow::sim::SimConfig;
use proptest::prelude::*;
use std::sync::Arc;

use crate::common::{
    self, affine_pseudo_gradient, estimator_blocks, split_pseudo_gradient, to_stacked,
};
use crate::oracles::{digraph_strategy, quadratic_strategy, runner};

/// C(n, l).
fn binomial(n: usize, l: usize) -> f64 {
    (0..l).fold(1.0, |c, j| c * (n - j) as f64 / (j + 1) as f64)
}

/// The baselines, as the oracle below names them.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Baseline {
    /// consensus-gradient: estimates by (s.algc).
    Consensus,
    /// augmented-gradient: estimates by the augmented estimator, and the disagreement term.
    Augmented,
    /// gradient-play: no estimates, the gradient at the true profile.
    Full,
}

impl Baseline {
    const ALL: [Baseline; 3] = [Baseline::Consensus, Baseline::Augmented, Baseline::Full];

    fn kind(self) -> &'static str {
        match self {
            Baseline::Consensus => "consensus-gradient",
            Baseline::Augmented => "augmented-gradient",
            Baseline::Full => "gradient-play",
        }
    }
}

/// A baseline on integrator players of order `order` for an affine game, in the stacked
/// coordinates (x^(0..n−1) | r (cascade only) | x̂ (none for gradient-play)), from the
/// equations of docs/maths.md ("Baseline laws"):
/// - direct: x^(n) = v(x, x̂);
/// - cascade: ṙ = v(r, x̂), x^(n) = −Σ_l C(n,l) ε^{n−l} x^(l) + ε^n r;
///
/// with v(d, x̂) = −α1 (G_own d + G_est x̂ + g0) and dx̂/dt = −α3 (E x̂ − P d) for
/// consensus-gradient, entry by entry for augmented-gradient, and v(d) = −α1 (G d + g0) with
/// the whole Jacobian G of F for gradient-play.
fn baseline_matrix<G: Game>(
    graph: &Digraph,
    game: &G,
    order: usize,
    (alpha1, alpha3): (f64, f64),
    (cascade, baseline): (Option<f64>, Baseline),
) -> (DMatrix<f64>, DVector<f64>) {
    let nm = game.players() * game.dim();
    let own = if cascade.is_some() { nm } else { 0 };
    let (x0, r0, e0) = (0, order * nm, order * nm + own);
    let held = if baseline == Baseline::Full { 0 } else { nm };
    let size = e0 + game.players() * held;
    let (g_own, g_est, g0) = split_pseudo_gradient(game);
    let (e, p) = estimator_blocks(graph, game.dim());
    let eye = DMatrix::<f64>::identity(nm, nm);
    let mut a = DMatrix::zeros(size, size);
    let mut c = DVector::zeros(size);
    for l in 0..order - 1 {
        a.view_mut((l * nm, (l + 1) * nm), (nm, nm)).copy_from(&eye);
    }
    let xn = (order - 1) * nm;
    // where v lands, and the decision d it and the estimator's pinning read
    let (v_row, d_col) = match cascade {
        None => (xn, x0),
        Some(eps) => {
            for l in 0..order {
                let k = binomial(order, l) * eps.powi((order - l) as i32);
                a.view_mut((xn, l * nm), (nm, nm)).copy_from(&(&eye * -k));
            }
            let k0 = eps.powi(order as i32);
            a.view_mut((xn, r0), (nm, nm)).copy_from(&(&eye * k0));
            (r0, r0)
        }
    };
    if baseline == Baseline::Full {
        let (g, g0) = affine_pseudo_gradient(game);
        a.view_mut((v_row, d_col), (nm, nm))
            .copy_from(&(&g * -alpha1));
        c.rows_mut(v_row, nm).copy_from(&(&g0 * -alpha1));
        return (a, c);
    }
    a.view_mut((v_row, d_col), (nm, nm))
        .copy_from(&(&g_own * -alpha1));
    a.view_mut((v_row, e0), (nm, game.players() * nm))
        .copy_from(&(&g_est * -alpha1));
    c.rows_mut(v_row, nm).copy_from(&(&g0 * -alpha1));
    let ne = game.players() * nm;
    if baseline == Baseline::Consensus {
        a.view_mut((e0, e0), (ne, ne)).copy_from(&(e * -alpha3));
        a.view_mut((e0, d_col), (ne, nm)).copy_from(&(p * alpha3));
        return (a, c);
    }
    // Gadjov & Pavel, entry by entry: dx̂_j^i = −α3 Σ_k a_ik (x̂_j^i − x̂_j^k), x̂_k^k := d_k,
    // and v_i −= α3 Σ_k a_ik (d_i − x̂_i^k)
    let (n, m) = (game.players(), game.dim());
    let adj = graph.adjacency();
    let est = |holder: usize, about: usize, comp: usize| e0 + holder * nm + about * m + comp;
    for i in 0..n {
        for k in (0..n).filter(|&k| adj[(i, k)] != 0.0) {
            let w = alpha3 * adj[(i, k)];
            for j in 0..n {
                for q in 0..m {
                    let row = est(i, j, q);
                    a[(row, row)] -= w;
                    let col = if j == k {
                        d_col + k * m + q
                    } else {
                        est(k, j, q)
                    };
                    a[(row, col)] += w;
                }
            }
            for q in 0..m {
                a[(v_row + i * m + q, d_col + i * m + q)] -= w;
                a[(v_row + i * m + q, est(k, i, q))] += w;
            }
        }
    }
    (a, c)
}

fn law(order: usize, cascade: Option<f64>, baseline: Baseline) -> Arc<dyn Law> {
    let apply = match cascade {
        None => Apply::Direct,
        Some(eps) => Apply::Cascade { eps },
    };
    let (alpha1, alpha3) = (1.3, 2.1);
    match baseline {
        Baseline::Augmented => {
            let velocity = AugmentedGradient { alpha1, alpha3 };
            Arc::new(FirstOrder::new(velocity, order, apply).unwrap())
        }
        Baseline::Consensus => {
            let velocity = ConsensusGradient { alpha1, alpha3 };
            Arc::new(FirstOrder::new(velocity, order, apply).unwrap())
        }
        Baseline::Full => {
            let velocity = GradientPlay { alpha1 };
            Arc::new(FirstOrder::new(velocity, order, apply).unwrap())
        }
    }
}

#[test]
fn baseline_rhs_and_jvp_equal_the_stacked_form() {
    let mut runner = runner(48);
    let strategy = (
        digraph_strategy(2..6),
        1usize..3,
        1usize..5,
        any::<bool>(),
        prop::sample::select(Baseline::ALL.to_vec()),
    )
        .prop_flat_map(|(g, m, order, cascade, baseline)| {
            let n = g.players();
            let cascade = cascade && order > 1;
            let flags = (Just(cascade), Just(baseline));
            (
                Just(g),
                quadratic_strategy(n, m),
                Just(order),
                flags,
                0.5f64..3.0,
            )
        });
    runner
        .run(
            &strategy,
            |(graph, game, order, (cascade, baseline), eps)| {
                let cascade = cascade.then_some(eps);
                let (a, c) = baseline_matrix(&graph, &game, order, (1.3, 2.1), (cascade, baseline));
                let law = law(order, cascade, baseline);
                let cl =
                    ClosedLoop::with_shared_law(graph, game, Integrator::new(order).unwrap(), law)
                        .unwrap();
                prop_assert_eq!(cl.layout().len(), a.nrows());
                let matched = common::matches_stacked(&cl, &a, &c);
                prop_assert!(matched.is_ok(), "{:?}", matched);
                Ok(())
            },
        )
        .unwrap();
}

/// Ex. 2's market on its weight-unbalanced digraph, with the cascade at ε = 3 on players of
/// order 2: the run equals e^{At} of the stacked form, and both reach the Nash equilibrium.
#[test]
fn a_cascade_run_equals_the_matrix_exponential() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/paper-example2-state.toml"
    );
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("order = 4", "order = 2")
        .replace(
            "kind = \"state\"",
            "kind = \"consensus-gradient\"\napply = \"cascade\"",
        )
        .replace("alpha1 = 500.0", "alpha1 = 2.0")
        .replace("alpha2 = 400.0\n", "")
        .replace("alpha3 = 400.0", "alpha3 = 10.0")
        .replace("eps = 20.0", "eps = 3.0");
    let problem = Problem::from_toml(&text).unwrap();
    let cl = problem.closed_loop();
    let eq = solve_equilibrium(cl.game(), &NewtonOptions::default()).unwrap();
    let t_end = 40.0;
    let config = SimConfig::new(t_end).samples(5).tolerances(1e-11, 1e-11);
    let run = cl.simulate(problem.initial(), &eq.x, &config).unwrap();
    assert!(run.stop.is_finished());
    let flags = (Some(3.0), Baseline::Consensus);
    let (a, c) = baseline_matrix(cl.graph(), cl.game(), 2, (2.0, 10.0), flags);
    // z(t) = e^{At}(z0 + A⁻¹c) − A⁻¹c
    let shift = a.clone().lu().solve(&c).unwrap();
    let z0 = to_stacked(cl, problem.initial());
    let exact = |t: f64| (&a * t).exp() * (&z0 + &shift) - &shift;
    let nm = cl.layout().players() * cl.layout().dim();
    for (k, &t) in run.times.iter().enumerate() {
        let x = exact(t).rows(0, nm).clone_owned();
        let err = (DVector::from_column_slice(run.decisions_at(k)) - &x).amax();
        assert!(err < 1e-6 * (1.0 + x.amax()), "t = {t}: error {err} in x");
    }
    let last = exact(t_end);
    let err = (to_stacked(cl, &run.final_state) - &last).amax();
    assert!(err < 1e-6 * (1.0 + last.amax()), "final state: error {err}");
    let last = run.times.len() - 1;
    assert!(
        run.relative_distance()[last] < 1e-6,
        "at the Nash equilibrium"
    );
}

fn scenario(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name)
}

/// A law with no states of its own (and gradient-play, with no estimates either) through the
/// threaded right-hand side and the Krylov solvers' preconditioner (both once split their
/// work in chunks of the law's state count, which is 0 here, and panicked).
#[test]
fn a_law_without_own_states_takes_the_threads_and_the_preconditioner() {
    use nashflow::scenario::LawChoice;
    use nashflow::solve::{OdeSystem, SolverConfig, Threaded};
    for kind in ["consensus-gradient", "gradient-play"] {
        let direct = LawChoice::parse(kind).unwrap();
        // 200 players: N²·m = 40 000 estimates, on the threaded path
        let sets = ["graph.nodes=200", "game.players=200"].map(String::from);
        let ring = Problem::load_for_law(&scenario("ring-10-state.toml"), &sets, &direct).unwrap();
        let cl = ring.closed_loop();
        let threaded = Threaded::new(cl, &SolverConfig::default());
        assert!(threaded.splits(), "{kind}");
        let y = ring.initial();
        let v: Vec<f64> = (0..y.len()).map(|k| (k % 7) as f64 - 3.0).collect();
        let (mut a, mut b) = (vec![0.0; y.len()], vec![0.0; y.len()]);
        threaded.rhs_into(0.0, y, &mut a);
        cl.rhs_into(0.0, y, &mut b);
        assert_eq!(a, b, "{kind}");
        threaded.jvp_into(0.0, y, &v, &mut a);
        cl.jvp_into(0.0, y, &v, &mut b);
        assert_eq!(a, b, "{kind}");
        // Example 1's vehicles under the preconditioned BDF
        let sets = ["simulation.solver=\"bdf_krylov\"", "simulation.t_end=2"].map(String::from);
        let ex1 =
            Problem::load_for_law(&scenario("paper-example1-state.toml"), &sets, &direct).unwrap();
        let run = crate::common::simulate_problem(&ex1);
        assert!(run.stop.is_finished(), "{kind}: {}", run.stop);
        assert!(run.stats.steps > 0);
    }
}

/// `check`'s spectral abscissa of each baseline, direct and cascade, at orders 1, 2 and 4 on
/// Example 2's game and unbalanced digraph, against the eigenvalues of the stacked matrix
/// written out above (faer's solver on the unbalanced matrix; `check` balances its own).
#[test]
fn check_abscissa_of_every_baseline_matches_the_stacked_matrix() {
    use nashflow::check::CheckOptions;
    use nashflow::scenario::LawChoice;
    for baseline in Baseline::ALL {
        let law = baseline.kind();
        for order in [1, 2, 4] {
            for cascade in [false, true] {
                if cascade && order == 1 {
                    continue;
                }
                let choice = if cascade {
                    format!("{law}:cascade")
                } else {
                    law.to_owned()
                };
                let sets = [format!("dynamics.order={order}"), "algorithm.eps=3".into()];
                let problem = Problem::load_for_law(
                    &scenario("paper-example2-state.toml"),
                    &sets,
                    &LawChoice::parse(&choice).unwrap(),
                )
                .unwrap();
                let cl = problem.closed_loop();
                let got = cl
                    .check(&CheckOptions::default())
                    .spectral_abscissa
                    .unwrap();
                let flags = (cascade.then_some(3.0), baseline);
                let (a, _) = baseline_matrix(cl.graph(), cl.game(), order, (500.0, 400.0), flags);
                let n = a.nrows();
                let want = faer::Mat::<f64>::from_fn(n, n, |i, j| a[(i, j)])
                    .eigenvalues()
                    .expect("eigenvalues")
                    .iter()
                    .map(|l| l.re)
                    .fold(f64::NEG_INFINITY, f64::max);
                // a cascade's tracking poles are n-fold at −ε: an n-fold eigenvalue moves by
                // about ε·(round-off)^(1/n) in any eigenvalue solver
                let tolerance = if cascade { 1e-3 } else { 1e-6 };
                let scale = 1.0 + want.abs();
                assert!(
                    (got - want).abs() <= tolerance * scale,
                    "{choice} at order {order}: check {got}, stacked matrix {want}"
                );
            }
        }
    }
}

/// The augmented estimator on held messages (its folded form and the held disagreement):
/// as the message period, or the digital controller's, shrinks, the run tends to the
/// continuous one at first order (halving the period halves the error), for the direct law
/// on first-order players and the cascade on Example 2's fourth-order ones.
#[test]
fn augmented_gradient_on_held_messages_tends_to_the_continuous_loop() {
    use nashflow::scenario::LawChoice;
    let cases = [
        ("augmented-gradient", "dynamics.order=1", "network.period"),
        (
            "augmented-gradient:cascade",
            "algorithm.eps=5",
            "controller.period",
        ),
    ];
    for (law, order, key) in cases {
        let base = [
            order.to_owned(),
            "simulation.t_end=0.2".into(),
            "simulation.samples=5".into(),
        ];
        let load = |extra: &[String]| {
            let sets: Vec<String> = base.iter().chain(extra).cloned().collect();
            let choice = LawChoice::parse(law).unwrap();
            let p = Problem::load_for_law(&scenario("paper-example2-state.toml"), &sets, &choice)
                .unwrap();
            crate::common::simulate_problem(&p)
        };
        let continuous = load(&[]);
        let error = |period: f64| {
            let mut extra = vec![format!("{key}={period}")];
            if key == "controller.period" {
                extra.push("controller.method=\"exact\"".into());
            }
            let run = load(&extra);
            assert!(run.stop.is_finished(), "{law} at {period}: {}", run.stop);
            (run.decisions_at(4).iter().zip(continuous.decisions_at(4)))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        let (coarse, fine) = (error(2e-4), error(1e-4));
        let scale = continuous
            .decisions_at(4)
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        let ratio = coarse / fine;
        assert!(
            fine < 1e-2 * scale && (1.6..2.5).contains(&ratio),
            "{law}: errors {coarse:e}, {fine:e} (decisions up to {scale})"
        );
    }
}

/// Runs agree with the local theory: where `check`'s spectral abscissa of a baseline is
/// negative, the run reaches the Nash equilibrium (to 1e-8 relative) and its distance decays
/// at the predicted rate −abscissa (±10 %), for each baseline applied directly to
/// first-order players and as a cascade on second-order ones (ε = 20, far faster than the
/// slowest mode of the law, whose rate the fit then measures; with the tracking poles
/// slowest, their n-fold multiplicity, t^{n−1}e^{−εt}, would bias any finite-window fit).
/// Example 2's market and its weight-unbalanced digraph, at gains (α1 = 5, α3 = 40) whose
/// slowest modes differ by law.
#[test]
fn baseline_runs_converge_at_the_rate_check_predicts() {
    use nashflow::check::CheckOptions;
    use nashflow::scenario::LawChoice;
    use nashflow::sim::metrics;
    for baseline in Baseline::ALL {
        for (order, apply) in [(1, "direct"), (2, "cascade")] {
            let choice = format!("{}:{apply}", baseline.kind());
            let law = LawChoice::parse(&choice).unwrap();
            let mut sets: Vec<String> = [
                format!("dynamics.order={order}"),
                "algorithm.alpha1=5".into(),
                "algorithm.alpha3=40".into(),
                "algorithm.eps=20".into(),
                "simulation.rtol=1e-10".into(),
                "simulation.atol=1e-12".into(),
            ]
            .into();
            let path = scenario("paper-example2-state.toml");
            let problem = Problem::load_for_law(&path, &sets, &law).unwrap();
            let abscissa = problem
                .closed_loop()
                .check(&CheckOptions::default())
                .spectral_abscissa
                .unwrap();
            assert!(abscissa < 0.0, "{choice}: abscissa {abscissa}");
            let predicted = -abscissa;
            // long enough to fall 11 decades, sampled 400 times per time constant
            let t_end = 26.0 / predicted;
            sets.push(format!("simulation.t_end={t_end}"));
            sets.push(format!("simulation.samples={}", (400.0 * 26.0) as usize));
            let problem = Problem::load_for_law(&path, &sets, &law).unwrap();
            let run = common::simulate_problem(&problem);
            assert!(run.stop.is_finished(), "{choice}: {}", run.stop);
            let rel = run.relative_distance();
            let last = *rel.last().unwrap();
            assert!(
                last < 1e-8,
                "{choice}: relative distance {last} at t = {t_end}"
            );
            let fitted = metrics::convergence_rate(&run.times, &run.distance).unwrap();
            assert!(
                (fitted - predicted).abs() <= 0.1 * predicted,
                "{choice}: fitted rate {fitted}, predicted {predicted}"
            );
        }
    }
}

/// The lab's row 4 (docs/baselines.md): on the strongly coupled game of
/// `docs/baselines/skew6-*.toml` (same edges, same total weight), augmented-gradient turns
/// stable between α3 = 5 and 10 on both graphs, already at α3 = 8 on the weight-unbalanced
/// digraph but not on the balanced one, and consensus-gradient is unstable at α3 = 10 on both.
#[test]
fn the_lab_thresholds_of_the_strongly_coupled_game() {
    use nashflow::check::CheckOptions;
    use nashflow::scenario::LawChoice;
    let report = |file: &str, law: &str, alpha3: f64| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../docs/baselines")
            .join(file);
        let sets = [format!("algorithm.alpha3={alpha3}")];
        let law = LawChoice::parse(law).unwrap();
        let problem = Problem::load_for_law(&path, &sets, &law).unwrap();
        let total: f64 = problem
            .closed_loop()
            .graph()
            .edges()
            .map(|e| e.weight)
            .sum();
        assert_eq!(total, 12.0, "{file}: the same total weight");
        problem.closed_loop().check(&CheckOptions::default())
    };
    let abscissa =
        |file: &str, law: &str, alpha3: f64| report(file, law, alpha3).spectral_abscissa.unwrap();
    let (unbalanced, balanced) = ("skew6-unbalanced.toml", "skew6-balanced.toml");
    assert!(!report(unbalanced, "state", 10.0).balanced);
    assert!(report(balanced, "state", 10.0).balanced);
    for file in [unbalanced, balanced] {
        assert!(abscissa(file, "augmented-gradient", 5.0) > 0.0, "{file}");
        assert!(abscissa(file, "augmented-gradient", 10.0) < 0.0, "{file}");
        assert!(abscissa(file, "consensus-gradient", 10.0) > 0.0, "{file}");
    }
    assert!(abscissa(unbalanced, "augmented-gradient", 8.0) < 0.0);
    assert!(abscissa(balanced, "augmented-gradient", 8.0) > 0.0);
}
