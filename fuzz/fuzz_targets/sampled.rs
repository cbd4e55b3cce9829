//! Fuzzes the `[network]` and `[controller]` sections: the input, split at the first NUL
//! byte, is the body of each, added to paper Example 2 (a valid scenario), then validated and
//! built, and asked whether agents can run it. Any input must give Ok or an error, never a
//! panic, a hang or an unbounded allocation (the event budget refuses runs too long to hold).
#![no_main]

use libfuzzer_sys::fuzz_target;
use nashflow_agent::agent::{self, Clock};
use std::path::Path;

const BASE: &str = include_str!("../../scenarios/paper-example2-state.toml");

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (network, controller) = text.split_once('\0').unwrap_or((text, ""));
    let mut scenario = String::from(BASE);
    for (name, body) in [("network", network), ("controller", controller)] {
        if !body.is_empty() {
            scenario.push_str(&format!("\n[{name}]\n{body}\n"));
        }
    }
    let path = Path::new("example2.toml");
    let Ok(spec) = nashflow::scenario::parse(&scenario, path, &[]) else {
        return;
    };
    if let Ok((problem, _)) = nashflow::Problem::build_unconnected(spec, path) {
        let _ = agent::send_plan_for(&problem, Clock::Lockstep);
        let _ = agent::send_plan_for(&problem, Clock::Wall { start_ms: 0, speed: 1.0 });
    }
});
