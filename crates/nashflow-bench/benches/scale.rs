//! Scale benchmarks on the ring family of `bench/scenarios/` (ring of N plus N random chords,
//! market game, double integrators) and paper Example 2 (N = 6):
//! - `rhs/<case>`: one right-hand-side evaluation (the default threading: serial below 32 k
//!   estimates, rayon above), and at N ≥ 1000 also forced single-threaded (`rhs_serial`);
//! - `bandwidth/<case>`: the memory-bandwidth probe, a plain copy of an array of the state's
//!   length, so an evaluation can be read as a multiple of this machine's memory limit
//!   (an evaluation at N = 2000 moves about 3 state vectors: read state, write out, plus the
//!   neighbours' estimate vectors, mostly from cache);
//! - `run/<case>`: whole runs to t = 20 with `dopri5` (N ≤ 200; runs at N = 1000 and 2000
//!   take minutes per sample and are timed with `nashflow run` instead, see the README);
//! - `compared_<method>/<case>`: the runs of the side-by-side table of `bench/compare/`
//!   (paper Example 2 to t = 10, ring N = 10 to t = 20, ring N = 50 to t = 300), in process.

use criterion::{Criterion, criterion_group, criterion_main};
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::sim::simulate;
use nashflow::solve::{Method, OdeSystem, SolverConfig, Threaded};
use std::hint::black_box;

mod common;
use common::load;

const CASES: [(&str, &str); 11] = [
    ("example2-state", "scenarios/paper-example2-state.toml"),
    ("example2-output", "scenarios/paper-example2-output.toml"),
    ("ring10-state", "bench/scenarios/ring-10-state.toml"),
    ("ring10-output", "bench/scenarios/ring-10-output.toml"),
    ("ring50-state", "bench/scenarios/ring-50-state.toml"),
    ("ring50-output", "bench/scenarios/ring-50-output.toml"),
    ("ring200-state", "bench/scenarios/ring-200-state.toml"),
    ("ring200-output", "bench/scenarios/ring-200-output.toml"),
    ("ring1000-state", "bench/scenarios/ring-1000-state.toml"),
    ("ring2000-state", "bench/scenarios/ring-2000-state.toml"),
    ("ring2000-output", "bench/scenarios/ring-2000-output.toml"),
];

fn rhs(c: &mut Criterion) {
    let mut group = c.benchmark_group("scale");
    group.sample_size(10);
    for (name, file) in CASES {
        let sc = load(file, &[]);
        let len = sc.closed_loop().layout().len();
        let state = sc.initial().to_vec();
        let mut out = vec![0.0; len];
        let cl = sc.closed_loop();
        // as the integrators evaluate it (threaded from the default threshold on)
        let threaded = Threaded::new(cl, &SolverConfig::default());
        group.bench_function(format!("rhs/{name}"), |b| {
            b.iter(|| threaded.rhs_into(0.0, black_box(&state), black_box(&mut out)))
        });
        if len > 1_000_000 {
            group.bench_function(format!("rhs_serial/{name}"), |b| {
                b.iter(|| cl.rhs_into(0.0, black_box(&state), black_box(&mut out)))
            });
        }
        let src = vec![1.0f64; len];
        group.bench_function(format!("bandwidth/{name}"), |b| {
            b.iter(|| black_box(&mut out).copy_from_slice(black_box(&src)))
        });
    }
    group.finish();
}

fn runs(c: &mut Criterion) {
    let mut group = c.benchmark_group("scale");
    group.sample_size(10);
    for (name, file) in CASES.iter().take(8) {
        let sc = load(file, &["simulation.t_end=20"]);
        let mut sim = sc.sim().clone();
        sim.solver.method = Method::Dopri5;
        let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
        group.bench_function(format!("run_t20_dopri5/{name}"), |b| {
            b.iter(|| simulate(sc.closed_loop(), sc.initial(), &eq.x, &sim).unwrap())
        });
    }
    group.finish();
}

/// The runs of the side-by-side table (`bench/compare/`), in process: the harness's settings
/// (rtol 1e-6, atol 1e-9, two samples) and the method nashflow is fastest with.
fn compared(c: &mut Criterion) {
    let mut group = c.benchmark_group("scale");
    group.sample_size(10);
    let cases = [
        ("example2-state", 0, "10", Method::BdfKrylov),
        ("example2-output", 1, "10", Method::BdfKrylov),
        ("ring10-state", 2, "20", Method::Dopri5),
        ("ring50-state", 4, "300", Method::BdfKrylov),
    ];
    for (name, case, t_end, method) in cases {
        let t_end = format!("simulation.t_end={t_end}");
        let sets = [
            t_end.as_str(),
            "simulation.rtol=1e-6",
            "simulation.atol=1e-9",
            "simulation.samples=2",
        ];
        let sc = load(CASES[case].1, &sets);
        let mut sim = sc.sim().clone();
        sim.solver.method = method;
        let eq = solve_equilibrium(sc.closed_loop().game(), &NewtonOptions::default()).unwrap();
        group.bench_function(format!("compared_{}/{name}", method.name()), |b| {
            b.iter(|| simulate(sc.closed_loop(), sc.initial(), &eq.x, &sim).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, rhs, runs, compared);
criterion_main!(benches);
