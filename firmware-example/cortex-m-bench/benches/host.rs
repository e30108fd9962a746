//! Host benchmarks: the core's step in f32 and f64 against a naive first version (nalgebra
//! dynamic matrices, SVD pseudo-inverse, every matrix formed; `naive.rs`), side by side in
//! one criterion run, at the first benchmark state.

mod naive;

use controller_core::DynamicParameters;
use cortex_m_bench::{adaptive_estimate, StepKind, STATES};
use criterion::{criterion_group, criterion_main, Criterion};
use naive::Naive;
use std::hint::black_box;

fn steps(c: &mut Criterion) {
    let s = STATES[0];
    for kind in [StepKind::Exact, StepKind::Adaptive] {
        let mut g = c.benchmark_group(kind.key());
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
        let phi: [f64; 12] = match kind {
            StepKind::Exact => DynamicParameters::<f64>::paper().to_vector().into(),
            _ => adaptive_estimate::<f64>().into(),
        };
        let adaptive = kind == StepKind::Adaptive;
        let mut n64 = Naive::<f64>::new(&phi, adaptive);
        let (p, v, a) = (d64.position.into(), d64.velocity.into(), d64.acceleration.into());
        g.bench_function("naive_dynamic_svd_f64", |b| {
            b.iter(|| black_box(n64.step(black_box(&s.theta), black_box(&s.theta_dot), &p, &v, &a)))
        });
        let mut n32 = Naive::<f32>::new(&phi, adaptive);
        let (th, thd) = (s.theta.map(|x| x as f32), s.theta_dot.map(|x| x as f32));
        let (p, v, a) = (d32.position.into(), d32.velocity.into(), d32.acceleration.into());
        g.bench_function("naive_dynamic_svd_f32", |b| {
            b.iter(|| black_box(n32.step(black_box(&th), black_box(&thd), &p, &v, &a)))
        });
        g.finish();
    }
}

criterion_group!(benches, steps);
criterion_main!(benches);
