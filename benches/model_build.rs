//! `Model::build` with the local encoding from 100 and from 1,000 instances:
//! bodies synthesised from the embedded default model (seeded β ~ U(−2, 2)
//! on its components, canonical pose), so no MakeHuman assets are needed.
//! Encoding (rayon) + exact Gram PCA (both counts are ≤ 2,000) + the
//! serialise/parse round that makes the built model equal its file.
//!
//! `cargo bench --bench model_build` (slow: run it on a quiet machine).

use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::model::Model;
use scanbooth::model::encoding::PoseTarget;
use scanbooth::model::statistical::{BuildOptions, EncodingKind, ModelEncoder};
use std::hint::black_box;

fn bodies(count: usize, seed: u64) -> Vec<Vec<Vec3>> {
    let model = Model::embedded_default().expect("embedded default model");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let beta: Vec<f64> = (0..model.pca().n_components())
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            model
                .synthesize(&beta, PoseTarget::Canonical)
                .expect("synthesis")
                .positions
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let default = Model::embedded_default().expect("embedded default model");
    let mut group = c.benchmark_group("model_build_local");
    group.sample_size(10);
    for count in [100, 1000] {
        let instances = bodies(count, 42);
        let options = BuildOptions {
            components: Some(20),
            build_date: Some("2026-12-14".into()),
            ..BuildOptions::default()
        };
        group.bench_function(format!("{count}_instances"), |b| {
            b.iter(|| {
                let encoder =
                    ModelEncoder::from_model(default, EncodingKind::Local).expect("encoder");
                black_box(Model::build(&instances, encoder, &options).expect("build"))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
