//! The resolved scenario is a fixed point: file → scenario → resolved TOML → scenario gives
//! the same resolved values, initial state and simulation settings, for every shipped
//! scenario (generators, draws, formulas and both laws among them).

use nashflow::scenario::{Scenario, parse};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn without_source(sc: &Scenario) -> nashflow::scenario::ScenarioFile {
    let mut spec = sc.resolved.clone();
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
        let first = Scenario::load(&file, &[]).unwrap();
        let text = first.resolved_toml();
        let again = Scenario::build(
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
        assert_eq!(first.initial, again.initial, "{}", file.display());
        assert_eq!(first.sim, again.sim, "{}", file.display());
        assert_eq!(text, again.resolved_toml(), "{}", file.display());
        // and the resolved text states what the file left to defaults
        let spec = &again.resolved;
        assert!(
            spec.simulation.rtol.is_some() && spec.simulation.solver.as_deref() != Some("auto")
        );
        assert!(spec.algorithm.k.is_some() && spec.initial.estimates.is_some());
    }
}
