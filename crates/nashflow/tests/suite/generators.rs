//! Graph generators and seeded draws in scenario files: the resolved scenario lists
//! everything explicitly and rebuilds the same problem.

use nashflow::graph::Player;
use nashflow::scenario::{Problem, parse};
use nashflow::solve::{OdeSystem, Preconditioner};
use std::path::{Path, PathBuf};

fn ring_text() -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/ring-10-state.toml");
    std::fs::read_to_string(p).unwrap()
}

fn build(text: &str, file: &Path) -> Result<Problem, String> {
    let spec = parse(text, file, &[]).map_err(|e| e.to_string())?;
    Problem::build(spec, file).map_err(|e| e.to_string())
}

#[test]
fn resolved_scenario_lists_everything_and_rebuilds_the_same_problem() {
    let file = Path::new("ring.toml");
    let sc = build(&ring_text(), file).unwrap();
    let resolved = sc.to_toml();
    assert!(
        !resolved.contains("generator") && !resolved.contains("uniform"),
        "{resolved}"
    );
    assert!(resolved.contains("[[graph.edges]]"));
    let again = build(&resolved, file).unwrap();
    assert_eq!(sc.initial(), again.initial());
    let edges = |s: &Problem| s.closed_loop().graph().edges().collect::<Vec<_>>();
    assert_eq!(edges(&sc), edges(&again));
    assert_eq!(edges(&sc).len(), 20);
    assert_eq!(again.to_toml(), resolved);
    // the same equation: one right-hand side at the initial state agrees bit for bit
    let mut a = vec![0.0; sc.initial().len()];
    let mut b = a.clone();
    sc.closed_loop().rhs_into(0.0, sc.initial(), &mut a);
    again.closed_loop().rhs_into(0.0, again.initial(), &mut b);
    assert_eq!(a, b);
    // drawn initial decisions are in range
    let x: Vec<f64> = (0..10).map(|i| sc.initial()[2 * i]).collect();
    assert!(x.iter().all(|v| (50.0..=250.0).contains(v)), "{x:?}");
}

#[test]
fn erdos_renyi_and_csv_generators() {
    let er = ring_text().replace(
        r#"generator = { kind = "ring", chords = 10, seed = 1 }"#,
        r#"generator = { kind = "erdos_renyi", p = 0.3, seed = 4, weight = { uniform = [0.5, 2.0], seed = 5 } }"#,
    );
    let sc = build(&er, Path::new("er.toml")).unwrap();
    let g = sc.closed_loop().graph();
    assert!(g.check_strongly_connected().is_ok());
    assert!(g.edges().all(|e| (0.5..=2.0).contains(&e.weight)));

    let dir = tempdir();
    std::fs::write(
        dir.join("edges.csv"),
        "from,to,weight\n1,2,0.5\n2,3\n3,4\n4,5\n5,6\n6,7\n7,8\n8,9\n9,10\n10,1,2\n",
    )
    .unwrap();
    let csv = ring_text().replace(
        r#"generator = { kind = "ring", chords = 10, seed = 1 }"#,
        r#"generator = { kind = "csv", path = "edges.csv" }"#,
    );
    let file = dir.join("s.toml");
    let sc = build(&csv, &file).unwrap();
    let edges: Vec<_> = sc.closed_loop().graph().edges().collect();
    assert_eq!(edges.len(), 10);
    assert!(
        edges
            .iter()
            .any(|e| e.from.one_based() == 1 && e.to.one_based() == 2 && e.weight == 0.5)
    );
    assert!(
        edges
            .iter()
            .any(|e| e.from.one_based() == 10 && e.weight == 2.0)
    );

    std::fs::write(dir.join("edges.csv"), "1,2\n2,x\n").unwrap();
    let e = build(&csv, &file).expect_err("should fail");
    assert!(
        e.contains("graph.generator.path") && e.contains("line 2") && e.contains("\"x\""),
        "{e}"
    );
    std::fs::write(dir.join("edges.csv"), "1,2\n2,11\n").unwrap();
    let e = build(&csv, &file).expect_err("should fail");
    assert!(e.contains("line 2"), "{e}");
}

#[test]
fn bad_generators_and_draws_name_the_key() {
    let cases = [
        (
            r#"generator = { kind = "ring", chords = 1000, seed = 1 }"#,
            "graph.generator",
        ),
        (
            r#"generator = { kind = "erdos_renyi", p = 0.0, seed = 1 }"#,
            "graph.generator",
        ),
        (
            r#"generator = { kind = "ring", seed = 1, weight = -1.0 }"#,
            "graph.generator.weight",
        ),
        (r#"generator = { kind = "star", seed = 1 }"#, "line 11"),
    ];
    for (line, key) in cases {
        let text = ring_text().replace(
            r#"generator = { kind = "ring", chords = 10, seed = 1 }"#,
            line,
        );
        let e = build(&text, Path::new("s.toml")).expect_err("should fail");
        assert!(e.contains(key), "{line}: {e}");
    }
    let text = ring_text().replace("uniform = [5, 60]", "uniform = [60, 5]");
    let e = build(&text, Path::new("s.toml")).expect_err("should fail");
    assert!(e.contains("game.cost.a.uniform"), "{e}");
}

fn tempdir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("nashflow-gen-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The ring family at N = 5 with the output law: the exact JVP (what the Krylov methods'
/// GMRES applies; no Jacobian is ever formed) matches central differences, and both Krylov
/// methods land where dopri5 does.
#[test]
fn ring_output_law_jvp_matches_differences_and_krylov_matches_dopri5() {
    use nashflow::game::{NewtonOptions, solve_equilibrium};
    use nashflow::solve::Method;
    let text = ring_text()
        .replace("nodes = 10", "nodes = 5")
        .replace("players = 10", "players = 5")
        .replace("chords = 10", "chords = 5")
        .replace(r#"kind = "state""#, "kind = \"output\"\nmu = 0.05");
    let sc = build(&text, Path::new("ring5.toml")).unwrap();
    let cl = sc.closed_loop();
    let len = cl.layout().len();
    assert!(cl.observer().is_some());
    let y: Vec<f64> = (0..len)
        .map(|k| sc.initial()[k] + (k as f64 * 0.37).sin())
        .collect();
    let v: Vec<f64> = (0..len).map(|k| (k as f64 * 1.3).cos()).collect();
    let mut jv = vec![0.0; len];
    cl.jvp_into(0.0, &y, &v, &mut jv);
    let h = 1e-6;
    let shifted = |s: f64| -> Vec<f64> {
        let p: Vec<f64> = y.iter().zip(&v).map(|(a, b)| a + s * h * b).collect();
        let mut out = vec![0.0; len];
        cl.rhs_into(0.0, &p, &mut out);
        out
    };
    let (plus, minus) = (shifted(1.0), shifted(-1.0));
    let scale = jv.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for k in 0..len {
        let fd = (plus[k] - minus[k]) / (2.0 * h);
        assert!(
            (fd - jv[k]).abs() <= 1e-6 * scale,
            "entry {k}: {fd} vs {}",
            jv[k]
        );
    }
    let eq = solve_equilibrium(cl.game(), &NewtonOptions::default()).unwrap();
    let mut sim = sc.sim().clone();
    sim.t_end = 5.0;
    let mut finals = Vec::new();
    for method in [Method::Dopri5, Method::TrBdf2Krylov, Method::BdfKrylov] {
        sim.solver.method = method;
        let r = sc
            .closed_loop()
            .simulate(sc.initial(), &eq.x, &sim)
            .unwrap();
        assert!(r.stop.is_finished(), "{method}: {}", r.stop);
        assert_eq!(
            r.stats.jacobian_evaluations, 0,
            "{method} formed a Jacobian"
        );
        finals.push(r.decisions_at(r.times.len() - 1).to_vec());
    }
    let scale = finals[0].iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for other in &finals[1..] {
        for (a, b) in finals[0].iter().zip(other) {
            assert!((a - b).abs() < 1e-4 * scale, "{a} vs {b}");
        }
    }
}

/// The Krylov preconditioner of the closed loop is the symmetric Gauss–Seidel operator
/// (D − U)⁻¹·D·(D − L)⁻¹ of the estimator block's I − c·J, per estimated player j, built here
/// as explicit matrices and solved by faer's LU; other entries are left as they are.
#[test]
fn preconditioner_is_symmetric_gauss_seidel_of_the_estimator_block() {
    use faer::Mat;
    use faer::linalg::solvers::Solve;
    let sc = build(&ring_text(), Path::new("ring.toml")).unwrap();
    let cl = sc.closed_loop();
    let l = cl.layout();
    let n = l.players();
    let c = 0.7;
    let ca = c * cl.law().estimator_gain();
    let len = l.len();
    let v: Vec<f64> = (0..len).map(|k| (k as f64 * 0.61).sin()).collect();
    let mut got = v.clone();
    cl.preconditioner().apply(cl, c, &mut got);
    let a = cl.graph().adjacency();
    for k in 0..l.estimates_offset() {
        assert_eq!(
            got[k], v[k],
            "entry {k} outside the estimator block changed"
        );
    }
    for j in 0..n {
        // the estimator block's I − c·J for estimated player j, over holders i
        let m = Mat::<f64>::from_fn(n, n, |i, k| {
            if i == k {
                1.0 + ca * ((0..n).map(|q| a[(i, q)]).sum::<f64>() + a[(i, j)])
            } else {
                -ca * a[(i, k)]
            }
        });
        let lower = Mat::<f64>::from_fn(n, n, |i, k| if k <= i { m[(i, k)] } else { 0.0 });
        let upper = Mat::<f64>::from_fn(n, n, |i, k| if k >= i { m[(i, k)] } else { 0.0 });
        let idx = |i: usize| l.estimates_offset() + i * n + j; // m = 1
        let rhs = Mat::<f64>::from_fn(n, 1, |i, _| v[idx(i)]);
        let w = lower.partial_piv_lu().solve(&rhs);
        let dw = Mat::<f64>::from_fn(n, 1, |i, _| m[(i, i)] * w[(i, 0)]);
        let u = upper.partial_piv_lu().solve(&dw);
        for i in 0..n {
            let (want, have) = (u[(i, 0)], got[idx(i)]);
            assert!(
                (want - have).abs() < 1e-12 * (1.0 + want.abs()),
                "j {j} i {i}: {want} vs {have}"
            );
        }
    }
}

/// Checks that `got` (the preconditioned `v`) solves (I − c·J)·u = v on the entries `block`
/// exactly, J read off the closed loop's full Jacobian-vector products and solved by faer's LU.
fn assert_block_solved(sc: &Problem, c: f64, v: &[f64], got: &[f64], block: &[usize], what: &str) {
    use faer::Mat;
    use faer::linalg::solvers::Solve;
    let cl = sc.closed_loop();
    let len = cl.layout().len();
    let n = block.len();
    let mut unit = vec![0.0; len];
    let mut column = vec![0.0; len];
    let mut a = Mat::<f64>::zeros(n, n);
    for (q, &col) in block.iter().enumerate() {
        unit.fill(0.0);
        unit[col] = 1.0;
        cl.jvp_into(0.0, sc.initial(), &unit, &mut column);
        for (r, &row) in block.iter().enumerate() {
            a[(r, q)] = if r == q { 1.0 } else { 0.0 } - c * column[row];
        }
    }
    let rhs = Mat::<f64>::from_fn(n, 1, |r, _| v[block[r]]);
    let want = a.partial_piv_lu().solve(&rhs);
    for r in 0..n {
        let (want, have) = (want[(r, 0)], got[block[r]]);
        assert!(
            (want - have).abs() < 1e-10 * (1.0 + want.abs()),
            "{what}, entry {r}: {want} vs {have}"
        );
    }
}

/// After `prepare` the closed loop's preconditioner solves each player's own block (plant
/// and integral) exactly, and with the output-based law each player's observer block, for
/// the c its inverses were formed for (kept while c stays within a factor 1.5): paper
/// Example 2 (n = 4) with both laws and the ring (n = 2).
#[test]
fn preconditioner_solves_the_player_and_observer_blocks_exactly() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    for file in [
        "scenarios/paper-example2-output.toml",
        "scenarios/paper-example2-state.toml",
        "scenarios/ring-10-state.toml",
    ] {
        let p = root.join(file);
        let sc = build(&std::fs::read_to_string(&p).unwrap(), &p).unwrap();
        let cl = sc.closed_loop();
        let l = cl.layout();
        let len = l.len();
        let c = 0.013;
        let v: Vec<f64> = (0..len).map(|k| (k as f64 * 0.37).cos()).collect();
        let mut pre = cl.preconditioner();
        let mut unprepared = v.clone();
        pre.apply(cl, c, &mut unprepared);
        assert_eq!(
            unprepared[..l.estimates_offset()],
            v[..l.estimates_offset()],
            "{file}: the player blocks act before any preparation"
        );
        pre.prepare(cl, 0.0, sc.initial(), true);
        // at c the blocks are solved for c; within a factor 1.5 (1.2·c) the inverses formed
        // for c are kept; beyond it (2·c) they are formed again for the new c
        for (asked, solved_for) in [(c, c), (1.2 * c, c), (2.0 * c, 2.0 * c)] {
            let mut got = v.clone();
            pre.apply(cl, asked, &mut got);
            for i in Player::all(l.players()) {
                let what = format!("{file}, c = {asked}, {i:?}");
                let own: Vec<usize> = l.plant(i).chain(l.integral(i)).collect();
                assert_block_solved(
                    &sc,
                    solved_for,
                    &v,
                    &got,
                    &own,
                    &format!("{what}'s own block"),
                );
                if cl.observer().is_some() {
                    let obs: Vec<usize> = l.observer(i).collect();
                    assert_block_solved(
                        &sc,
                        solved_for,
                        &v,
                        &got,
                        &obs,
                        &format!("{what}'s observer"),
                    );
                }
            }
        }
    }
}
