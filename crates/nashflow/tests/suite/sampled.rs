//! Hybrid runs (`[network]`, `[controller]`) against independent oracles: the matrix
//! exponential of one message period of a linear closed loop, the continuous run in the limit
//! of short periods, and the paper's Example 2 under loss.

use nalgebra::{DMatrix, DVector};
use nashflow::closed_loop::DynClosedLoop;
use nashflow::prelude::*;
use nashflow::sampled::{ControlMethod, Controller, Network, Sampling};
use nashflow::sim::SimConfig;

use crate::common;
use common::{simulate_problem, stacked_matrix, to_stacked};

/// Four market players on a ring with a chord (weight-unbalanced), double integrators, gains
/// mild enough for an Euler controller at the periods tested.
fn market() -> (DynClosedLoop, Vec<f64>, Vec<f64>) {
    let graph = Digraph::from_weighted_arrows(
        4,
        &[
            (1, 2, 1.0),
            (2, 3, 0.5),
            (3, 4, 2.0),
            (4, 1, 1.0),
            (1, 3, 0.7),
        ],
    )
    .unwrap();
    let game = MarketGame::new(
        MarketCosts {
            a: vec![0.0; 4],
            b: vec![1.0, 2.0, 1.5, 0.5],
            c: vec![1.0, 0.8, 1.2, 0.6],
        },
        MarketPrice { p0: 10.0, p1: 0.1 },
        1,
    )
    .unwrap();
    let law = StateLaw::new(
        Gains::new(2.0, 1.0, 3.0, 1.5),
        HurwitzPolynomial::binomial(1, 1.0),
    )
    .unwrap();
    let cl = ClosedLoop::new(graph, game, Integrator::new(2).unwrap(), law)
        .unwrap()
        .into_dyn();
    let eq = solve_equilibrium(cl.game(), &NewtonOptions::default()).unwrap();
    let y0 = cl
        .initial_state()
        .decisions(&[1.0, 5.0, -2.0, 3.0])
        .unwrap()
        .build();
    (cl, y0, eq.x)
}

fn config(t_end: f64, samples: usize, sampling: Sampling) -> SimConfig {
    SimConfig {
        sampling,
        ..SimConfig::new(t_end)
            .samples(samples)
            .method(Method::Dopri5)
            .tolerances(1e-11, 1e-13)
    }
}

fn messages_every(period: f64) -> Sampling {
    Sampling {
        network: Some(Network::every(period)),
        controller: None,
    }
}

/// With aligned, instant, lossless messages every T_s, a linear closed loop ż = A z + c
/// evolves over each period with the neighbours' part of A read from the messages of the
/// period's start: z⁺ = Φ z + Γ (A_nb z + c), Φ = e^{A_own T_s}, Γ = ∫₀^{T_s} e^{A_own s} ds
/// (both from one exponential of an augmented matrix). The hybrid run matches it at every
/// period to the integration tolerance.
#[test]
fn held_messages_follow_the_matrix_exponential_of_each_period() {
    let (cl, y0, x_star) = market();
    let (a, c) = stacked_matrix(cl.graph(), cl.game(), cl.law().paper().unwrap());
    let l = *cl.layout();
    let (n, m) = (l.players(), l.dim());
    let nm = n * m;
    let len = a.nrows();
    let est0 = len - n * nm;
    // what each estimator reads from its in-neighbours: the other holders' estimates and the
    // decisions (the pinning term)
    let mut a_nb = DMatrix::zeros(len, len);
    for holder in 0..n {
        for row in est0 + holder * nm..est0 + (holder + 1) * nm {
            for col in 0..len {
                let own = (est0 + holder * nm..est0 + (holder + 1) * nm).contains(&col);
                if !own {
                    a_nb[(row, col)] = a[(row, col)];
                }
            }
        }
    }
    let a_own = &a - &a_nb;
    let ts = 0.25;
    let mut aug = DMatrix::zeros(2 * len, 2 * len);
    aug.view_mut((0, 0), (len, len)).copy_from(&(&a_own * ts));
    aug.view_mut((0, len), (len, len))
        .copy_from(&(DMatrix::<f64>::identity(len, len) * ts));
    let e = aug.exp();
    let phi = e.view((0, 0), (len, len)).into_owned();
    let gamma = e.view((0, len), (len, len)).into_owned();
    let periods = 40;
    let t_end = ts * periods as f64;
    let run = cl
        .simulate(
            &y0,
            &x_star,
            &config(t_end, periods + 1, messages_every(ts)),
        )
        .unwrap();
    assert!(run.stop.is_finished(), "{}", run.stop);
    let mut z: DVector<f64> = to_stacked(&cl, &y0);
    let mut worst: f64 = 0.0;
    for k in 1..=periods {
        z = &phi * &z + &gamma * (&a_nb * &z + &c);
        let x = run.decisions_at(k);
        let err = (0..nm).map(|r| (x[r] - z[r]).abs()).fold(0.0, f64::max);
        worst = worst.max(err / z.amax());
    }
    assert!(worst < 1e-8, "largest relative deviation {worst:e}");
    let network = run.network.unwrap();
    assert_eq!(network.messages_sent, (periods as u64 + 1) * 5);
    assert_eq!(network.lost + network.in_flight, 0);
    // the continuous run differs (the messages matter): the oracle is not the trivial one
    let continuous = cl
        .simulate(
            &y0,
            &x_star,
            &config(t_end, periods + 1, Sampling::default()),
        )
        .unwrap();
    let gap = (run.decisions_at(4)[0] - continuous.decisions_at(4)[0]).abs();
    assert!(gap > 1e-4, "held messages change the run: {gap:e}");
}

/// The largest deviation of the decisions from the continuous run over the grid.
fn deviation(reference: &SimResult, run: &SimResult) -> f64 {
    assert!(run.stop.is_finished(), "{}", run.stop);
    reference
        .decisions
        .iter()
        .zip(&run.decisions)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// T_s → 0 and T_c → 0 recover the continuous run at order one: halving the period halves the
/// deviation (observed orders printed; each must lie in [0.8, 1.25]).
#[test]
fn short_periods_recover_the_continuous_run_at_order_one() {
    let (cl, y0, x_star) = market();
    let t_end = 20.0;
    let reference = cl
        .simulate(&y0, &x_star, &config(t_end, 201, Sampling::default()))
        .unwrap();
    let controller = |period, method| Sampling {
        network: None,
        controller: Some(Controller { period, method }),
    };
    let cases: [(&str, &dyn Fn(f64) -> Sampling); 3] = [
        ("messages", &messages_every),
        ("controller euler", &|p| controller(p, ControlMethod::Euler)),
        ("controller exact", &|p| controller(p, ControlMethod::Exact)),
    ];
    for (name, sampling) in cases {
        let errors: Vec<f64> = [0.02, 0.01, 0.005]
            .iter()
            .map(|&p| {
                let run = cl
                    .simulate(&y0, &x_star, &config(t_end, 201, sampling(p)))
                    .unwrap();
                deviation(&reference, &run)
            })
            .collect();
        let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
        println!("{name}: deviations {errors:.3?}, observed orders {orders:.3?}");
        for order in orders {
            assert!((0.8..=1.25).contains(&order), "{name}: {errors:?}");
        }
    }
}

/// Example 2 (state law) with messages every 0.05 s, 20 % of them lost: it still reaches the
/// Nash equilibrium to a relative distance of 1e-6; every transmission is accounted for; the
/// same seed gives the same run bit for bit, another seed another run.
#[test]
fn example2_tolerates_a_fifth_of_its_messages_lost() {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/paper-example2-state.toml");
    let run = |seed: u64, t_end: f64| {
        let problem = Problem::load(
            &file,
            &[
                "network.period=0.05".into(),
                format!("network.loss={{ p = 0.2, seed = {seed} }}"),
                format!("simulation.t_end={t_end}"),
                "simulation.samples=201".into(),
            ],
        )
        .unwrap();
        simulate_problem(&problem)
    };
    let long = run(1, 800.0);
    assert!(long.stop.is_finished(), "{}", long.stop);
    let rel = *long.relative_distance().last().unwrap();
    assert!(rel < 1e-6, "relative distance {rel:e}");
    let net = long.network.unwrap();
    assert_eq!(net.messages_sent, net.delivered + net.lost + net.in_flight);
    let lost = net.lost as f64 / net.messages_sent as f64;
    assert!((lost - 0.2).abs() < 0.01, "{net:?}");
    let (a, b, other) = (run(1, 20.0), run(1, 20.0), run(2, 20.0));
    assert!(
        a.decisions
            .iter()
            .zip(&b.decisions)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert_ne!(a.decisions, other.decisions);
}

/// Whether a run converges (no divergence, and it ends nearer x* than it started) or not.
fn converges(
    cl: &DynClosedLoop,
    y0: &[f64],
    x_star: &[f64],
    t_end: f64,
    sampling: Sampling,
) -> bool {
    let mut c = config(t_end, 401, sampling);
    c.solver.rtol = 1e-8;
    c.solver.atol = vec![1e-10];
    c.divergence_bound = 1e6;
    let run = cl.simulate(y0, x_star, &c).unwrap();
    run.stop.is_finished() && run.distance.last().unwrap() < &(0.1 * run.distance[0])
}

/// The sampled theory against simulation: runs at 0.9 × and 1.1 × every finite limit land on
/// the predicted side, and the rate fitted in a stable run is within 10 % of −ln ρ / period.
#[test]
fn theory_predicts_the_limits_and_rates_of_sampled_runs() {
    use nashflow::check::CheckOptions;
    let (cl, y0, x_star) = market();
    let digital = |period, method| Sampling {
        network: None,
        controller: Some(Controller { period, method }),
    };
    let delayed = |period, tau| Sampling {
        network: Some(Network {
            delay: nashflow::sampled::Delay::Constant(tau),
            ..Network::every(period)
        }),
        controller: None,
    };
    for method in [ControlMethod::Euler, ControlMethod::Exact] {
        let at = digital(0.05, method);
        let report = cl.check(&CheckOptions::default().with_sampling(at.clone(), true));
        let s = report.sampled.expect("a sampled report");
        println!("{method:?}: {s:?}");
        // the rate at the configured period
        let run = cl.simulate(&y0, &x_star, &config(60.0, 601, at)).unwrap();
        let fitted = nashflow::sim::metrics::convergence_rate(&run.times, &run.distance).unwrap();
        assert!(s.spectral_radius < 1.0);
        assert!(
            (fitted - s.rate).abs() < 0.1 * s.rate,
            "{method:?}: fitted {fitted}, predicted {}",
            s.rate
        );
        let limit = s
            .max_control_period
            .expect("a finite controller-period limit");
        assert!(
            converges(&cl, &y0, &x_star, 80.0, digital(0.9 * limit, method)),
            "{method:?} at 0.9 × {limit}"
        );
        assert!(
            !converges(&cl, &y0, &x_star, 80.0, digital(1.1 * limit, method)),
            "{method:?} at 1.1 × {limit}"
        );
    }
    let report = cl.check(&CheckOptions::default().with_sampling(delayed(0.1, 0.0), true));
    let s = report.sampled.expect("a sampled report");
    println!("messages: {s:?}");
    if let Some(limit) = s.max_message_period {
        assert!(converges(
            &cl,
            &y0,
            &x_star,
            200.0,
            delayed(0.9 * limit, 0.0)
        ));
        assert!(!converges(
            &cl,
            &y0,
            &x_star,
            200.0,
            delayed(1.1 * limit, 0.0)
        ));
    }
    if let Some(limit) = s.max_delay {
        assert!(converges(
            &cl,
            &y0,
            &x_star,
            200.0,
            delayed(0.1, 0.9 * limit)
        ));
        assert!(!converges(
            &cl,
            &y0,
            &x_star,
            200.0,
            delayed(0.1, 1.1 * limit)
        ));
    }
}

/// Example 2 (state law) under an Euler controller: the predicted largest controller period
/// separates converging runs (0.9 ×) from diverging ones (1.1 ×).
#[test]
fn example2_euler_controller_limit_is_where_simulation_says() {
    use nashflow::check::CheckOptions;
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/paper-example2-state.toml");
    let load = |period: f64| {
        Problem::load(
            &file,
            &[
                format!("controller.period={period}"),
                "controller.method=euler".into(),
                "simulation.t_end=150".into(),
                "simulation.samples=151".into(),
            ],
        )
        .unwrap()
    };
    let problem = load(1e-3);
    let options = CheckOptions::default().with_sampling(problem.sim().sampling.clone(), true);
    let s = problem.closed_loop().check(&options).sampled.unwrap();
    let limit = s.max_control_period.unwrap();
    let eq = solve_equilibrium(problem.closed_loop().game(), &NewtonOptions::default()).unwrap();
    let ends = |period: f64| {
        let p = load(period);
        let run = p
            .closed_loop()
            .simulate(p.initial(), &eq.x, p.sim())
            .unwrap();
        (
            run.stop.is_finished(),
            *run.distance.last().unwrap() / run.distance[0],
        )
    };
    let (finished, rel) = ends(0.9 * limit);
    assert!(finished && rel < 0.1, "0.9 × {limit}: {rel}");
    let (finished, rel) = ends(1.1 * limit);
    assert!(!finished || rel > 1.0, "1.1 × {limit}: {rel}");
}

/// Example 2's graph split into two halves, neither strongly connected, switched every half
/// schedule period P (messages every 0.01 s): only the union satisfies Assumption 1. `check`
/// says so per graph (each alone: ρ = 1, a mode that never decays), and its schedule map
/// predicts what the runs do: switching every 0.01 s converges at the predicted rate (within
/// 10 %); switching every 0.5 s leaves a mode with ρ = 1 and the run does not converge.
#[test]
fn a_schedule_connected_only_in_its_union_is_predicted_by_its_period_map() {
    use nashflow::check::CheckOptions;
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/paper-example2-state.toml");
    let load = |period: f64, t_end: f64| {
        Problem::load(
            &file,
            &[
                r#"graph.edges=["1->2", "3->4", "5->6", "1->5"]"#.into(),
                "network.period=0.01".into(),
                format!("network.schedule_period={period}"),
                format!(
                    r#"network.schedule=[{{ at = {}, edges = ["2->3", "4->5", "6->1", "4->2"] }}]"#,
                    period / 2.0
                ),
                format!("simulation.t_end={t_end}"),
                "simulation.samples=301".into(),
            ],
        )
        .unwrap()
    };
    let eq = solve_equilibrium(
        load(0.02, 1.0).closed_loop().game(),
        &NewtonOptions::default(),
    )
    .unwrap();
    for (period, converging) in [(0.02, true), (1.0, false)] {
        let problem = load(period, 800.0);
        let options = CheckOptions::default().with_sampling(problem.sim().sampling.clone(), false);
        let report = problem.closed_loop().check(&options);
        assert!(report.strongly_connected, "the union is");
        let s = report.sampled.unwrap();
        println!("P = {period}: {s:?}");
        let frozen = s.schedule.as_ref().unwrap();
        assert_eq!(frozen.len(), 2);
        for g in frozen {
            assert!(!g.strongly_connected);
            assert!((g.spectral_radius - 1.0).abs() < 1e-9, "{g:?}");
        }
        let run = problem
            .closed_loop()
            .simulate(problem.initial(), &eq.x, problem.sim())
            .unwrap();
        assert!(run.stop.is_finished(), "{}", run.stop);
        let rel = *run.relative_distance().last().unwrap();
        let net = run.network.unwrap();
        assert_eq!(net.messages_sent, net.delivered + net.lost + net.in_flight);
        if converging {
            assert!(s.spectral_radius < 1.0 - 1e-6, "{s:?}");
            let fitted =
                nashflow::sim::metrics::convergence_rate(&run.times, &run.distance).unwrap();
            assert!(
                (fitted - s.rate).abs() < 0.1 * s.rate,
                "fitted {fitted}, predicted {}",
                s.rate
            );
            assert!(rel < 1e-2, "relative distance {rel:e}");
            // half the links are off at any time: half of Example 2's 8 edges carry messages
            assert_eq!(net.messages_sent, 4 * 80_000 + 4);
        } else {
            assert!((s.spectral_radius - 1.0).abs() < 1e-9, "{s:?}");
            assert!(rel > 0.5, "relative distance {rel:e}");
        }
    }
}
