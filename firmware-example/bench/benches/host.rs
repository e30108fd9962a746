//! Host benchmarks: the core's step in f32 and f64 against a naive first version (nalgebra
//! dynamic matrices, SVD pseudo-inverse), side by side in one criterion run.

use cortex_m_bench::{StepKind, STATES};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn steps(c: &mut Criterion) {
    for kind in [StepKind::Exact, StepKind::Adaptive] {
        let mut g = c.benchmark_group(kind.key());
        let s = STATES[0];
        let mut c32 = kind.controller::<f32>().expect("paper configuration");
        let (t32, td32, d32) = (s.theta::<f32>(), s.theta_dot::<f32>(), s.desired::<f32>());
        g.bench_function("core_f32", |b| {
            b.iter(|| black_box(c32.step(black_box(&t32), black_box(&td32), black_box(&d32))))
        });
        let mut c64 = kind.controller::<f64>().expect("paper configuration");
        let (t64, td64, d64) = (s.theta::<f64>(), s.theta_dot::<f64>(), s.desired::<f64>());
        g.bench_function("core_f64", |b| {
            b.iter(|| black_box(c64.step(black_box(&t64), black_box(&td64), black_box(&d64))))
        });
        g.finish();
    }
}

criterion_group!(benches, steps);
criterion_main!(benches);
