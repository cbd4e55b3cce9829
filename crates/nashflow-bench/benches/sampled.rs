//! Hybrid runs (`[network]`, `[controller]`), whole runs in process:
//! - `example2_messages_0.01`: paper Example 2 (state law), messages every 0.01 s, to
//!   t = 1000 (10⁵ message events);
//! - `example2_euler_0.001`: the same with an Euler controller every 0.001 s, to t = 300
//!   (3·10⁵ samples);
//! - `ring200_continuous` and `ring200_phases_2`: ring N = 200 to t = 20, continuous and with
//!   messages every 2 s at drawn phases (200 arrival times per period).

use criterion::{Criterion, criterion_group, criterion_main};
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::sim::simulate;

mod common;
use common::load;

const CASES: [(&str, &str, &[&str]); 4] = [
    (
        "example2_messages_0.01",
        "scenarios/paper-example2-state.toml",
        &["network.period=0.01"],
    ),
    (
        "example2_euler_0.001",
        "scenarios/paper-example2-state.toml",
        &[
            "controller.period=0.001",
            "controller.method=euler",
            "simulation.t_end=300",
        ],
    ),
    (
        "ring200_continuous",
        "bench/scenarios/ring-200-state.toml",
        &[],
    ),
    (
        "ring200_phases_2",
        "bench/scenarios/ring-200-state.toml",
        &[
            "network.period=2",
            "network.phase={ uniform = [0, 2], seed = 1 }",
        ],
    ),
];

fn runs(c: &mut Criterion) {
    let mut group = c.benchmark_group("sampled");
    group.sample_size(10);
    for (name, file, sets) in CASES {
        let p = load(file, sets);
        let eq = solve_equilibrium(p.closed_loop().game(), &NewtonOptions::default()).unwrap();
        group.bench_function(name, |b| {
            b.iter(|| simulate(p.closed_loop(), p.initial(), &eq.x, p.sim()).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, runs);
criterion_main!(benches);
