//! The resolved scenario is a fixed point: file → scenario → resolved TOML → scenario gives
//! the same resolved values, initial state and simulation settings, for every shipped
//! scenario (generators, draws, formulas and both laws among them).

use nashflow::scenario::{Problem, parse};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn without_source(sc: &Problem) -> nashflow::scenario::ScenarioFile {
    let mut spec = sc.spec().clone();
    spec.source = None;
    spec
}

#[test]
fn resolved_scenarios_round_trip() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.push(root().join("bench/scenarios/ring-50-output.toml"));
    files.sort();
    assert!(files.len() >= 7, "{files:?}");
    for file in files {
        let first = Problem::load(&file, &[]).unwrap();
        let text = first.to_toml();
        let again = Problem::build(
            parse(&text, Path::new("resolved.toml"), &[]).unwrap(),
            &file,
        )
        .unwrap_or_else(|e| {
            panic!(
                "{}: the resolved scenario does not build: {e}",
                file.display()
            )
        });
        assert_eq!(
            without_source(&first),
            without_source(&again),
            "{}",
            file.display()
        );
        assert_eq!(first.initial(), again.initial(), "{}", file.display());
        assert_eq!(first.sim(), again.sim(), "{}", file.display());
        assert_eq!(text, again.to_toml(), "{}", file.display());
        // and the resolved text states what the file left to defaults
        let spec = &again.spec();
        assert!(
            spec.simulation.rtol.is_some() && spec.simulation.solver.as_deref() != Some("auto")
        );
        assert!(spec.algorithm.k.is_some() && spec.initial.estimates.is_some());
    }
}

/// A problem built in code is the problem its file gives: paper Example 2's state-based run,
/// written section by section, equals the shipped file after both are resolved, and
/// `set` on it acts as `--set` on the file.
#[test]
fn a_problem_built_in_code_equals_its_file() {
    use nashflow::prelude::*;
    use nashflow::scenario::spec::*;
    let file = Problem::load(&root().join("scenarios/paper-example2-state.toml"), &[]).unwrap();
    let s = file.spec();
    let mut built = Problem::builder(file.name())
        .meta(s.scenario.clone())
        .graph(s.graph.clone())
        .game(s.game.clone())
        .dynamics(s.dynamics.clone())
        .algorithm(AlgorithmSpec::state(Gains::new(
            s.algorithm.alpha1.unwrap(),
            s.algorithm.alpha2.unwrap(),
            s.algorithm.alpha3.unwrap(),
            s.algorithm.eps.unwrap(),
        )))
        .initial(s.initial.clone())
        .simulation(SimulationSpec {
            solver: None, // `auto` picks again
            ..s.simulation.clone()
        })
        .build()
        .unwrap();
    assert_eq!(without_source(&built), without_source(&file));
    assert_eq!(built.initial(), file.initial());
    assert_eq!(built.sim(), file.sim());
    assert_eq!(built.to_toml(), file.to_toml());
    let sets = [
        "algorithm.eps=7.5".to_owned(),
        "simulation.t_end=3".to_owned(),
    ];
    built = built.set(&sets).unwrap();
    let again = file.set(&sets).unwrap();
    assert_eq!(built.spec().algorithm.eps, Some(7.5));
    assert_eq!(built.to_toml(), again.to_toml());
    assert_eq!(built.initial(), again.initial());
}
