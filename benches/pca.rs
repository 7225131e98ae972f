//! PCA model build benchmarks at D = 120,000 features (the local encoding's
//! size): the Gram path from 100 and 1,000 instances, the streaming
//! randomised path (M = 100, oversampling 10, 2 power iterations) from
//! 1,000. The instances are generated once (seeded low-rank + noise) and held
//! in memory, so only the PCA is measured.
//!
//! Run with `cargo bench --bench pca`.
use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::model::pca::{InMemorySource, InstanceSource, LowRankSource, Pca};
use std::hint::black_box;
use std::time::Duration;

const DIM: usize = 120_000;

fn instances(k: usize) -> InMemorySource {
    let std_devs: Vec<f64> = (0..150).map(|i| 0.05 * 0.97f64.powi(i)).collect();
    let mut generator = LowRankSource::new(k, DIM, &std_devs, 1e-4, 42).unwrap();
    let mut data = vec![0f32; k * DIM];
    generator.read_chunk(0, k, &mut data).unwrap();
    InMemorySource::new(DIM, data).unwrap()
}

fn bench_pca(c: &mut Criterion) {
    let mut g = c.benchmark_group("pca build D=120000");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    let mut small = instances(100);
    g.bench_function("gram K=100 M=99", |b| {
        b.iter(|| Pca::fit(black_box(&mut small), 99).unwrap())
    });
    drop(small);
    let mut large = instances(1000);
    g.bench_function("gram K=1000 M=100", |b| {
        b.iter(|| Pca::fit(black_box(&mut large), 100).unwrap())
    });
    g.bench_function("randomized K=1000 M=100 p=10 q=2", |b| {
        b.iter(|| Pca::fit_randomized(black_box(&mut large), 100, 10, 2, 1).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench_pca);
criterion_main!(benches);
