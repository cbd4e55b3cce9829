//! Fuzzes the times an agent and a launch take from the command line. The input, split at NUL
//! bytes, is `simulation.t_end`, `--speed`, `--start-at-ms` and then any number of `--kill
//! I@T[+D]`, for paper Example 2 with a digital controller. Whatever the checks
//! (`agent::check_clock`, `launch::check_options`) accept must turn into real time, as the
//! agents' pace and the launcher's kill plan turn it, without a panic; nothing may panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nashflow_agent::agent::{self, Clock};
use nashflow_agent::launch::{self, Kill, Options};
use std::path::Path;
use std::time::Instant;

const BASE: &str = include_str!("../../scenarios/paper-example2-state.toml");

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut fields = text.split('\0');
    let (Some(t_end), Some(speed), Some(start)) = (fields.next(), fields.next(), fields.next())
    else {
        return;
    };
    let (Ok(speed), Ok(start_ms)) = (speed.parse::<f64>(), start.parse::<u64>()) else {
        return;
    };
    let kills: Vec<Kill> = fields.filter_map(|k| k.parse().ok()).collect();
    let overrides = [
        "controller.period=0.01".to_owned(),
        "controller.method=\"exact\"".to_owned(),
        format!("simulation.t_end={t_end}"),
    ];
    let path = Path::new("example2.toml");
    let Ok(spec) = nashflow::scenario::parse(BASE, path, &overrides) else {
        return;
    };
    let Ok((problem, _)) = nashflow::Problem::build_unconnected(spec, path) else {
        return;
    };
    let t_end = problem.sim().t_end;
    // an agent: its start and every sample up to t_end
    if agent::check_clock(&problem, Clock::Wall { start_ms, speed }).is_ok() {
        let start = agent::instant_of(start_ms);
        let _ = start + agent::real_time(t_end, speed);
        let _ = agent::real_time(problem.sim().sampling.controller.map_or(0.0, |c| c.period), speed);
    }
    // a launch: its kills and restarts
    let options = Options {
        wall_speed: Some(speed),
        kills: &kills,
        ..Options::default()
    };
    if launch::check_options(&problem, &options).is_ok() {
        let now = Instant::now();
        for k in &kills {
            let _ = now + agent::real_time(k.at, speed);
            let _ = now + agent::real_time(k.at + k.back.unwrap_or(0.0), speed);
        }
    }
});
