//! The output-based law (o.al): the observer against the printed observer equations, the
//! closed-loop Jacobian against finite differences, the small-μ limit, the peaking start, and
//! Example 1's formation.

use nashflow::control::{HurwitzPolynomial, Observer};
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::graph::Player;
use nashflow::scenario::Problem;
use nashflow::solve::{Method, OdeSystem, SolverConfig, Unpreconditioned, with_integrator};
use std::path::PathBuf;

fn shipped(name: &str, overrides: &[&str]) -> Problem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name);
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Problem::load(&path, &o).unwrap()
}

fn integrate<S: OdeSystem>(sys: &S, y0: &[f64], t: f64) -> Vec<f64> {
    let config = SolverConfig {
        method: Method::Tsit45,
        rtol: 1e-12,
        atol: vec![1e-12],
        max_steps: 10_000_000,
        ..SolverConfig::default()
    };
    with_integrator(sys, y0, &config, |integ| {
        integ.set_stop_time(t).unwrap();
        while integ.t() < t {
            integ.step().unwrap();
        }
        integ.state().to_vec()
    })
    .unwrap()
}

/// The known signal x(t) = 1 + 2t − t² + 0.5 t³ (degree 3) and its derivatives.
fn signal(l: usize, t: f64) -> f64 {
    match l {
        0 => 1.0 + 2.0 * t - t * t + 0.5 * t.powi(3),
        1 => 2.0 - 2.0 * t + 1.5 * t * t,
        2 => -2.0 + 3.0 * t,
        3 => 3.0,
        _ => 0.0,
    }
}

const N_OBS: usize = 3;
const EPS: f64 = 2.0;
const MU: f64 = 0.5;

/// The observer exactly as printed in (o.al), raw z coordinates, driven by `signal`.
struct PrintedObserver {
    beta: [f64; N_OBS],
}

impl OdeSystem for PrintedObserver {
    type Preconditioner = Unpreconditioned;
    fn preconditioner(&self) -> Unpreconditioned {
        Unpreconditioned
    }
    fn len(&self) -> usize {
        N_OBS
    }
    fn rhs_into(&self, t: f64, z: &[f64], out: &mut [f64]) {
        let innov = signal(0, t) - z[0];
        for l in 1..N_OBS {
            out[l - 1] = z[l] + EPS.powi(l as i32) * self.beta[l - 1] / MU.powi(l as i32) * innov;
        }
        out[N_OBS - 1] =
            EPS.powi(N_OBS as i32) * self.beta[N_OBS - 1] / MU.powi(N_OBS as i32) * innov;
    }
    fn jvp_into(&self, _t: f64, _z: &[f64], v: &[f64], out: &mut [f64]) {
        for l in 1..N_OBS {
            out[l - 1] = v[l] - EPS.powi(l as i32) * self.beta[l - 1] / MU.powi(l as i32) * v[0];
        }
        out[N_OBS - 1] =
            -EPS.powi(N_OBS as i32) * self.beta[N_OBS - 1] / MU.powi(N_OBS as i32) * v[0];
    }
}

/// Our observer in scaled error coordinates, driven by the same signal.
struct ScaledObserver<'a>(&'a Observer);

impl OdeSystem for ScaledObserver<'_> {
    type Preconditioner = Unpreconditioned;
    fn preconditioner(&self) -> Unpreconditioned {
        Unpreconditioned
    }
    fn len(&self) -> usize {
        N_OBS
    }
    fn rhs_into(&self, t: f64, e: &[f64], out: &mut [f64]) {
        self.0.rhs_into(e, &[signal(N_OBS, t)], out);
    }
    fn jvp_into(&self, _t: f64, _e: &[f64], v: &[f64], out: &mut [f64]) {
        self.0.rhs_into(v, &[0.0], out);
    }
}

#[test]
fn scaled_observer_matches_the_printed_observer_and_its_steady_state() {
    // β from s³ + 6s² + 11s + 6 = (s+1)(s+2)(s+3): β = [6, 11, 6], constant term 6
    let poly = HurwitzPolynomial::new(vec![6.0, 11.0, 6.0]).unwrap();
    let beta = [6.0, 11.0, 6.0];
    let obs = Observer::new(EPS, MU, poly).unwrap();
    let z0 = [0.3, -1.0, 0.7];
    let e0: Vec<f64> = (0..N_OBS)
        .map(|l| obs.scaled_error(l, z0[l], signal(l, 0.0)))
        .collect();
    let t = 8.0;
    let z_raw = integrate(&PrintedObserver { beta }, &z0, t);
    let e = integrate(&ScaledObserver(&obs), &e0, t);
    for l in 0..N_OBS {
        let z = obs.estimate(l, signal(l, t), e[l]);
        assert!(
            (z - z_raw[l]).abs() < 1e-8 * (1.0 + z_raw[l].abs()),
            "z^({l}): {z} vs {}",
            z_raw[l]
        );
    }
    // With x^(3) ≡ a constant, the error z − x settles at e_0 = −a/g_3, e_l = g_l e_0
    // (g_l = ε^l β_l / μ^l); after 8 s with poles at −4, −8, −12 the transient is below 1e-13.
    let g = |l: usize| EPS.powi(l as i32) * beta[l - 1] / MU.powi(l as i32);
    let e_0 = -signal(3, t) / g(3);
    for (l, z) in z_raw.iter().enumerate() {
        let expected = if l == 0 { e_0 } else { g(l) * e_0 };
        let got = z - signal(l, t);
        assert!(
            (got - expected).abs() < 1e-9,
            "steady error of z^({l}): {got} vs {expected}"
        );
    }
}

#[test]
fn closed_loop_jacobian_of_example2_output_equals_finite_differences() {
    let sc = shipped("paper-example2-output.toml", &[]);
    let cl = sc.closed_loop();
    let n = cl.layout().len();
    let state: Vec<f64> = sc
        .initial()
        .iter()
        .enumerate()
        .map(|(k, v)| v + 0.1 * ((k * 7 % 5) as f64 - 2.0))
        .collect();
    let mut col = vec![0.0; n];
    let mut fp = vec![0.0; n];
    let mut fm = vec![0.0; n];
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 0.0;
    let mut e = vec![0.0; n];
    for c in 0..n {
        e[c] = 1.0;
        cl.jvp_into(0.0, &state, &e, &mut col);
        e[c] = 0.0;
        let h = 1e-4 * (1.0 + state[c].abs());
        let mut sp = state.clone();
        sp[c] += h;
        let mut sm = state.clone();
        sm[c] -= h;
        cl.rhs_into(0.0, &sp, &mut fp);
        cl.rhs_into(0.0, &sm, &mut fm);
        for r in 0..n {
            let fd = (fp[r] - fm[r]) / (2.0 * h);
            worst = worst.max((fd - col[r]).abs());
            scale = scale.max(col[r].abs());
        }
    }
    assert!(scale > 0.0);
    assert!(
        worst <= 1e-6 * scale,
        "max |J − J_fd| = {worst:e}, max |J| = {scale:e}"
    );
}

/// Max over samples of the distance between the decisions of two runs.
fn max_gap(a: &nashflow::sim::SimResult, b: &nashflow::sim::SimResult) -> f64 {
    a.decisions
        .iter()
        .zip(&b.decisions)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn small_mu_approaches_the_state_based_trajectory() {
    // the observer starts at the true derivatives (x^(l)(0) = 0, "measured" start)
    let common = ["simulation.t_end=40", "simulation.samples=401"];
    let state = shipped("paper-example2-state.toml", &common);
    let eq = solve_equilibrium(state.closed_loop().game(), &NewtonOptions::default()).unwrap();
    let reference = state
        .closed_loop()
        .simulate(state.initial(), &eq.x, state.sim())
        .unwrap();
    let gaps: Vec<f64> = [
        "algorithm.mu=0.01",
        "algorithm.mu=0.001",
        "algorithm.mu=0.0001",
    ]
    .iter()
    .map(|mu| {
        let sc = shipped("paper-example2-output.toml", &[common[0], common[1], mu]);
        let r = sc
            .closed_loop()
            .simulate(sc.initial(), &eq.x, sc.sim())
            .unwrap();
        assert!(r.stop.is_finished(), "{mu}: {}", r.stop);
        max_gap(&r, &reference)
    })
    .collect();
    assert!(
        gaps[1] < gaps[0] / 3.0 && gaps[2] < gaps[1] / 3.0,
        "gaps {gaps:?}"
    );
    assert!(gaps[2] < 1e-2, "gaps {gaps:?}");
}

#[test]
fn zero_observer_start_peaks_and_still_converges() {
    // the peak: z^(3) = x^(3) + r³ ẽ^(3) shortly after t = 0
    let sc = shipped(
        "paper-example2-output.toml",
        &[
            "initial.observer=zero",
            "simulation.t_end=0.002",
            "simulation.samples=3",
        ],
    );
    let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
    let r = sc
        .closed_loop()
        .simulate(sc.initial(), &eq.x, sc.sim())
        .unwrap();
    assert!(r.stop.is_finished(), "{}", r.stop);
    let l = sc.closed_loop().layout();
    let obs = sc.closed_loop().observer().unwrap();
    let peak = Player::all(l.players())
        .map(|i| {
            let x3 = r.final_state[l.derivative(i, 3).start];
            let e3 = r.final_state[l.observer(i).start + 3];
            obs.estimate(3, x3, e3).abs()
        })
        .fold(0.0, f64::max);
    assert!(peak > 1e9, "z^(3) peaked only to {peak:e}");
    // … and the run to t = 1000 still converges
    let sc = shipped("paper-example2-output.toml", &["initial.observer=zero"]);
    let r = sc
        .closed_loop()
        .simulate(sc.initial(), &eq.x, sc.sim())
        .unwrap();
    assert!(r.stop.is_finished(), "{}", r.stop);
    let rel = *r.relative_distance().last().unwrap();
    assert!(rel <= 1e-5, "relative distance {rel}");
}

#[test]
fn example2_output_converges() {
    let sc = shipped("paper-example2-output.toml", &[]);
    let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
    let r = sc
        .closed_loop()
        .simulate(sc.initial(), &eq.x, sc.sim())
        .unwrap();
    assert!(r.stop.is_finished(), "{}", r.stop);
    assert_eq!(r.method, Method::Bdf);
    let rel = *r.relative_distance().last().unwrap();
    assert!(rel <= 1e-5, "relative distance {rel}");
}

/// max_{i,j} ‖(p_i − p_j) − (d_i − d_j)‖ at the end of a run of the formation game.
fn formation_error(final_x: &[f64], offsets: &[Vec<f64>]) -> f64 {
    let n = offsets.len();
    let mut worst: f64 = 0.0;
    for i in 0..n {
        for j in 0..n {
            let e: f64 = (0..2)
                .map(|k| {
                    let rel = final_x[i * 2 + k] - final_x[j * 2 + k];
                    (rel - (offsets[i][k] - offsets[j][k])).powi(2)
                })
                .sum::<f64>()
                .sqrt();
            worst = worst.max(e);
        }
    }
    worst
}

#[test]
fn example1_forms_the_star_with_both_laws_and_both_drag_readings() {
    for (file, drag) in [
        ("paper-example1-state.toml", "signed"),
        ("paper-example1-output.toml", "signed"),
        ("paper-example1-state.toml", "paper"),
        ("paper-example1-output.toml", "paper"),
    ] {
        let set = format!("dynamics.drag={drag}");
        let sc = shipped(file, &[&set]);
        let offsets = match &sc.spec().game {
            nashflow::scenario::spec::GameSpec::Formation { offsets, .. } => offsets.clone(),
            other => panic!("{file}: not a formation game: {other:?}"),
        };
        let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
        let r = sc
            .closed_loop()
            .simulate(sc.initial(), &eq.x, sc.sim())
            .unwrap();
        assert!(r.stop.is_finished(), "{file} ({drag}): {}", r.stop);
        let last = r.times.len() - 1;
        let err = formation_error(r.decisions_at(last), &offsets);
        assert!(err <= 1e-3, "{file} ({drag}): formation error {err} m");
    }
}

/// A model whose drift is NaN for player 2 from the start: the run stops at t = 0 with a
/// non-finite reason naming the block, and keeps the initial sample.
#[test]
fn a_non_finite_model_is_named() {
    struct Broken;
    impl nashflow::dynamics::PlayerDynamics for Broken {
        fn order(&self) -> usize {
            4
        }
        fn kind(&self) -> &'static str {
            "broken"
        }
        fn drift_into(&self, p: Player, _t: f64, _s: &[f64], out: &mut [f64]) {
            out.fill(if p.index() == 1 { f64::NAN } else { 0.0 });
        }
        fn drift_jvp_into(&self, _: Player, _: f64, _: &[f64], _: &[f64], out: &mut [f64]) {
            out.fill(0.0);
        }
    }
    let sc = shipped("paper-example2-state.toml", &["simulation.t_end=5"]);
    let cl = nashflow::closed_loop::ClosedLoop::new(
        sc.closed_loop().graph().clone(),
        nashflow::game::MarketGame::new(
            nashflow::game::MarketCosts {
                a: vec![0.0; 6],
                b: vec![1.0; 6],
                c: vec![0.1; 6],
            },
            nashflow::game::MarketPrice { p0: 10.0, p1: 0.1 },
            1,
        )
        .unwrap(),
        Broken,
        sc.closed_loop().law().paper().unwrap().clone(),
    )
    .unwrap()
    .into_dyn();
    let r = cl.simulate(sc.initial(), &[0.0; 6], sc.sim()).unwrap();
    match &r.stop {
        nashflow::sim::StopReason::NonFinite { t, block } => {
            assert_eq!(*t, 0.0);
            assert!(block.contains("x_2^(3)"), "{block}");
        }
        other => panic!("expected NonFinite, got {other}"),
    }
    assert_eq!(r.times.len(), 1);
    assert_eq!(r.stop.kind(), nashflow::sim::StopKind::NonFinite);
}
