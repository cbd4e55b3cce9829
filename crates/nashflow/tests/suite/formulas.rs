//! `kind = "expr"` against the built-in kinds and against an independent equilibrium solve.

use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::scenario::{Problem, parse};
use nashflow::sim::SimResult;
use std::path::{Path, PathBuf};

fn shipped_text(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name);
    std::fs::read_to_string(p).unwrap()
}

/// Replaces the `[game]` section of a scenario text.
fn with_game(text: &str, game: &str) -> String {
    let start = text.find("[game]").unwrap();
    let end = start + text[start..].find("\n[dynamics]").unwrap();
    format!("{}{}{}", &text[..start], game, &text[end..])
}

fn build(text: &str, overrides: &[&str]) -> Problem {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let path = Path::new("test.toml");
    Problem::build(parse(text, path, &o).unwrap(), path).unwrap()
}

fn run(sc: &Problem) -> (Vec<f64>, SimResult) {
    let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
    let r = sc
        .closed_loop()
        .simulate(sc.initial(), &eq.x, sc.sim())
        .unwrap();
    assert!(r.stop.is_finished(), "{}", r.stop);
    (eq.x, r)
}

/// Built-in and formula versions of the same scenario agree on the NE to 1e-10 and on the
/// trajectory to the integration tolerance.
fn agree(builtin: &Problem, formula: &Problem, traj_tol: f64) {
    let (x1, r1) = run(builtin);
    let (x2, r2) = run(formula);
    for (a, b) in x1.iter().zip(&x2) {
        assert!((a - b).abs() <= 1e-10 * a.abs().max(1.0), "NE {a} vs {b}");
    }
    assert_eq!(r1.times.len(), r2.times.len());
    let scale = r1.decisions.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let gap = r1
        .decisions
        .iter()
        .zip(&r2.decisions)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        gap <= traj_tol * scale,
        "trajectories differ by {gap} (scale {scale})"
    );
}

#[test]
fn market_game_as_formulas_matches_the_builtin() {
    let text = shipped_text("paper-example2-state.toml");
    let game = r#"[game]
kind = "expr"
players = 6
params = { a = [7, 20, 60, 15, 10, 55], b = [36.80, 13.73, 17.14, 20.41, 15.28, 14.07], c = [0.27, 0.15, 0.23, 0.10, 0.18, 0.32], p0 = 200.0, p1 = 0.1 }
cost = "a + b*x + c*x^2 - (p0 - p1*sum(j, x_j))*x"
"#;
    let set = [
        "simulation.t_end=60",
        "simulation.samples=121",
        "simulation.solver=bdf",
    ];
    agree(
        &build(&text, &set),
        &build(&with_game(&text, game), &set),
        1e-6,
    );
}

#[test]
fn formation_game_as_formulas_matches_the_builtin() {
    let text = shipped_text("paper-example1-state.toml");
    let builtin = build(&text, &["simulation.t_end=40", "simulation.samples=81"]);
    let offsets = match &builtin.spec().game {
        nashflow::scenario::spec::GameSpec::Formation { offsets, .. } => offsets.clone(),
        _ => unreachable!(),
    };
    let list = |k: usize| {
        offsets
            .iter()
            .map(|d| d[k].to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let game = format!(
        r#"[game]
kind = "expr"
players = 10
dim = 2
params = {{ dx = [{}], dy = [{}] }}
cost = "((x[1] - 2*dx)^2 + (x[2] - 2*dy)^2)/(2*N) + (x[1]*sum(j, x_j[1]) + x[2]*sum(j, x_j[2]))/N"
"#,
        list(0),
        list(1)
    );
    let formula = build(
        &with_game(&text, &game),
        &["simulation.t_end=40", "simulation.samples=81"],
    );
    agree(&builtin, &formula, 1e-6);
}

const QUARTIC: &str = r#"
[scenario]
name = "quartic-n3"
[graph]
nodes = 3
edges = ["1->2", "2->3", "3->1", "1->3"]
[game]
kind = "expr"
players = 3
params = { a = [1.0, -2.0, 0.5], c = 0.3 }
cost = "x^4/4 + x^2 + c*x*(sum(j, x_j) - x) + a*x"
[dynamics]
kind = "expr"
order = 3
params = { b = 0.5 }
unknown = { w = [0.1, 0.2, 0.3] }
drift = "-sin(x) + w*x1 - b*x2"
[algorithm]
kind = "state"
alpha1 = 3.0
alpha2 = 2.2
alpha3 = 18.0
eps = 2.0
[initial]
x = [[1.0], [2.0], [-1.0]]
[simulation]
t_end = 600.0
samples = 601
"#;

/// The quartic game's NE by an independent Newton on the explicit pseudo-gradient
/// F_i = x_i³ + 2x_i + c·Σ_{j≠i} x_j + a_i, Jacobian diag(3x_i² + 2) + c(1 1ᵀ − I).
fn quartic_ne() -> Vec<f64> {
    let (a, c) = ([1.0, -2.0, 0.5], 0.3);
    let mut x = nalgebra::DVector::<f64>::zeros(3);
    for _ in 0..50 {
        let s: f64 = x.iter().sum();
        let f =
            nalgebra::DVector::from_fn(3, |i, _| x[i].powi(3) + 2.0 * x[i] + c * (s - x[i]) + a[i]);
        let j = nalgebra::DMatrix::from_fn(
            3,
            3,
            |r, q| if r == q { 3.0 * x[r] * x[r] + 2.0 } else { c },
        );
        x -= j.lu().solve(&f).unwrap();
    }
    x.as_slice().to_vec()
}

#[test]
fn quartic_game_with_nonlinear_third_order_players_converges_to_the_independent_ne() {
    let sc = build(QUARTIC, &[]);
    let (x, r) = run(&sc);
    for (a, b) in x.iter().zip(quartic_ne()) {
        assert!((a - b).abs() < 1e-8, "NE {a} vs independent {b}");
    }
    let rel = *r.relative_distance().last().unwrap();
    assert!(rel < 1e-5, "relative distance {rel}");
}
