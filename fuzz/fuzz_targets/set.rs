//! Fuzzes `--set KEY=VALUE` parsing: the input, split at NUL bytes, is a list of overrides
//! applied to paper Example 2 (a valid scenario), then validated and built. Any input must give
//! Ok or a ScenarioError, never a panic, a stack overflow or an unbounded allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

const BASE: &str = include_str!("../../scenarios/paper-example2-state.toml");

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let overrides: Vec<String> = text.split('\0').map(str::to_owned).collect();
        let path = Path::new("example2.toml");
        if let Ok(spec) = nashflow::scenario::parse(BASE, path, &overrides) {
            let _ = nashflow::Problem::build_unconnected(spec, path);
        }
    }
});
