//! Graph generators and seeded draws in scenario files: the resolved scenario lists
//! everything explicitly and rebuilds the same problem.

use nashflow::scenario::{Scenario, parse};
use std::path::{Path, PathBuf};

fn ring_text() -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/ring-10-state.toml");
    std::fs::read_to_string(p).unwrap()
}

fn build(text: &str, file: &Path) -> Result<Scenario, String> {
    let spec = parse(text, file, &[]).map_err(|e| e.to_string())?;
    Scenario::build(spec, file).map_err(|e| e.to_string())
}

#[test]
fn resolved_scenario_lists_everything_and_rebuilds_the_same_problem() {
    let file = Path::new("ring.toml");
    let sc = build(&ring_text(), file).unwrap();
    let resolved = sc.resolved_toml();
    assert!(
        !resolved.contains("generator") && !resolved.contains("uniform"),
        "{resolved}"
    );
    assert!(resolved.contains("[[graph.edges]]"));
    let again = build(&resolved, file).unwrap();
    assert_eq!(sc.initial, again.initial);
    let edges = |s: &Scenario| s.closed_loop.graph().edges().collect::<Vec<_>>();
    assert_eq!(edges(&sc), edges(&again));
    assert_eq!(edges(&sc).len(), 20);
    assert_eq!(again.resolved_toml(), resolved);
    // the same equation: one right-hand side at the initial state agrees bit for bit
    let mut a = vec![0.0; sc.initial.len()];
    let mut b = a.clone();
    sc.closed_loop.rhs_into(0.0, &sc.initial, &mut a);
    again.closed_loop.rhs_into(0.0, &again.initial, &mut b);
    assert_eq!(a, b);
    // drawn initial decisions are in range
    let x: Vec<f64> = (0..10).map(|i| sc.initial[2 * i]).collect();
    assert!(x.iter().all(|v| (50.0..=250.0).contains(v)), "{x:?}");
}

#[test]
fn erdos_renyi_and_csv_generators() {
    let er = ring_text().replace(
        r#"generator = { kind = "ring", chords = 10, seed = 1 }"#,
        r#"generator = { kind = "erdos_renyi", p = 0.3, seed = 4, weight = { uniform = [0.5, 2.0], seed = 5 } }"#,
    );
    let sc = build(&er, Path::new("er.toml")).unwrap();
    let g = sc.closed_loop.graph();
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
    let edges: Vec<_> = sc.closed_loop.graph().edges().collect();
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
    let e = build(&csv, &file).err().expect("should fail");
    assert!(
        e.contains("graph.generator.path") && e.contains("line 2") && e.contains("\"x\""),
        "{e}"
    );
    std::fs::write(dir.join("edges.csv"), "1,2\n2,11\n").unwrap();
    let e = build(&csv, &file).err().expect("should fail");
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
        let e = build(&text, Path::new("s.toml"))
            .err()
            .expect("should fail");
        assert!(e.contains(key), "{line}: {e}");
    }
    let text = ring_text().replace("uniform = [5, 60]", "uniform = [60, 5]");
    let e = build(&text, Path::new("s.toml"))
        .err()
        .expect("should fail");
    assert!(e.contains("game.cost.a.uniform"), "{e}");
}

fn tempdir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("nashflow-gen-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}
