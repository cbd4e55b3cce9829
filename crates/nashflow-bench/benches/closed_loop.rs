//! Benchmarks: one right-hand-side evaluation and one JVP of the paper's Example 2 closed loop,
//! and the whole shipped Example 2 run (t = 0 → 1000, BDF, rtol 1e-8, atol 1e-10).

use criterion::{Criterion, criterion_group, criterion_main};
use nashflow::game::{NewtonOptions, solve_equilibrium};
use nashflow::scenario::Problem;
use nashflow::sim::simulate;
use std::hint::black_box;
use std::path::PathBuf;

fn example2() -> Problem {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper-example2-state.toml");
    Problem::load(&path, &[]).unwrap()
}

fn bench(c: &mut Criterion) {
    let sc = example2();
    let cl = sc.closed_loop();
    let len = cl.layout().len();
    let state: Vec<f64> = (0..len).map(|k| 100.0 + k as f64).collect();
    let mut out = vec![0.0; len];
    c.bench_function("example2/rhs", |b| {
        b.iter(|| cl.rhs_into(0.0, black_box(&state), black_box(&mut out)))
    });
    c.bench_function("example2/jvp", |b| {
        b.iter(|| {
            cl.jvp_into(
                0.0,
                black_box(&state),
                black_box(&state),
                black_box(&mut out),
            )
        })
    });
    let eq = solve_equilibrium(cl.game(), &NewtonOptions::default()).unwrap();
    let mut group = c.benchmark_group("example2");
    group.sample_size(20);
    group.bench_function("run_t1000_bdf", |b| {
        b.iter(|| simulate(cl, sc.initial(), &eq.x, sc.sim()).unwrap())
    });
    let mut tsit = sc.sim().clone();
    tsit.solver.method = nashflow::solve::Method::Tsit45;
    group.bench_function("run_t1000_tsit45", |b| {
        b.iter(|| simulate(cl, sc.initial(), &eq.x, &tsit).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
