//! Paper Example 2 (six turbine generators, market game, n = 4) from the shipped scenario:
//! the equilibrium against the closed form, the run against it, and the methods against each
//! other.

use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::scenario::Problem;
use nashflow::solve::Method;
use std::path::PathBuf;

fn shipped(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name)
}

fn load(overrides: &[&str]) -> Problem {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Problem::load(&shipped("paper-example2-state.toml"), &o).unwrap()
}

/// The market NE in closed form: with d_i = 2c_i + p1, x_i = (p0 − b_i − p1 S)/d_i and
/// S = Σ x_i = A/(1 + p1 B), A = Σ (p0 − b_i)/d_i, B = Σ 1/d_i (Sherman–Morrison by hand).
fn closed_form() -> Vec<f64> {
    let b = [36.80, 13.73, 17.14, 20.41, 15.28, 14.07];
    let c = [0.27, 0.15, 0.23, 0.10, 0.18, 0.32];
    let (p0, p1) = (200.0, 0.1);
    let d: Vec<f64> = c.iter().map(|c| 2.0 * c + p1).collect();
    let a: f64 = b.iter().zip(&d).map(|(b, d)| (p0 - b) / d).sum();
    let bsum: f64 = d.iter().map(|d| 1.0 / d).sum();
    let s = a / (1.0 + p1 * bsum);
    b.iter()
        .zip(&d)
        .map(|(b, d)| (p0 - b - p1 * s) / d)
        .collect()
}

#[test]
fn equilibrium_matches_the_closed_form_of_the_market_game() {
    let sc = load(&[]);
    let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
    for (x, e) in eq.x.iter().zip(closed_form()) {
        assert!(((x - e) / e).abs() < 1e-9, "{x} vs {e}");
    }
    assert!(eq.residual < 1e-10);
}

#[test]
fn shipped_run_converges_to_the_equilibrium() {
    let sc = load(&[]);
    assert_eq!(
        sc.sim().solver.method,
        Method::Bdf,
        "auto must find Example 2 stiff over 1000 s"
    );
    let x_star = closed_form();
    let r = sc
        .closed_loop()
        .simulate(sc.initial(), &x_star, sc.sim())
        .unwrap();
    assert!(r.stop.is_finished(), "{}", r.stop);
    let rel = *r.relative_distance().last().unwrap();
    assert!(rel <= 1e-6, "final relative distance {rel}");
    assert!(*r.estimate_error.last().unwrap() < 1e-6);
}

#[test]
fn explicit_and_stiff_methods_agree() {
    let x_star = closed_form();
    let finals: Vec<(Method, Vec<f64>)> = Method::ALL
        .iter()
        .map(|m| {
            let solver = format!("simulation.solver={}", m.name());
            let sc = load(&[
                &solver,
                "simulation.t_end=20",
                "simulation.samples=3",
                "simulation.rtol=1e-9",
                "simulation.atol=1e-9",
            ]);
            let r = sc
                .closed_loop()
                .simulate(sc.initial(), &x_star, sc.sim())
                .unwrap();
            assert!(r.stop.is_finished(), "{m}: {}", r.stop);
            (*m, r.decisions_at(2).to_vec())
        })
        .collect();
    let reference = &finals[0].1;
    for (m, x) in &finals[1..] {
        let err = x
            .iter()
            .zip(reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // powers are O(100): tolerance 1e-9 relative per step, a few hundred steps
        assert!(err < 1e-5, "{m} differs from tsit45 by {err}");
    }
}
