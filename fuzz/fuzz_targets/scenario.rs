//! Fuzzes the scenario pipeline: TOML parse, overrides, validation and build. Any input must
//! give Ok or a ScenarioError, never a panic, and never allocate without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let path = Path::new("fuzz.toml");
        if let Ok(spec) = nashflow::scenario::parse(text, path, &[]) {
            let _ = nashflow::Problem::build_unconnected(spec, path);
        }
    }
});
