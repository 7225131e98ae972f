//! Body benchmarks: loading the MakeHuman template (base.obj → metres, body
//! group, index maps) and shaping 100 bodies with seeded random macro values
//! from a warm target cache.
//!
//! Needs the assets (`fixtures/makehuman/fetch`). Run with
//! `cargo bench --bench body`.
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::body::assets::Assets;
use scanbooth::body::macros::MacroParams;
use scanbooth::body::shape::{ShapeParams, Shaper};
use scanbooth::body::template::Template;
use std::hint::black_box;

/// 100 adults: age 0.5…1 (25…90 years), the other macro values uniform in
/// [0, 1], seed 7.
fn population(n: usize, seed: u64) -> Vec<ShapeParams> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| ShapeParams {
            macros: MacroParams {
                gender: rng.random(),
                age: rng.random_range(0.5..=1.0),
                muscle: rng.random(),
                weight: rng.random(),
                height: rng.random(),
                proportions: rng.random(),
                african: rng.random(),
                asian: rng.random(),
                caucasian: rng.random(),
            },
            details: vec![],
        })
        .collect()
}

fn body(c: &mut Criterion) {
    let assets = Assets::locate().unwrap_or_else(|e| panic!("{e}"));
    let mut g = c.benchmark_group("body");
    g.sample_size(10);
    g.bench_function("template_load", |b| {
        b.iter(|| black_box(Template::load(&assets).unwrap()))
    });
    let shaper = Shaper::new(&assets).unwrap();
    let people = population(100, 7);
    for p in &people {
        shaper.shape(p).unwrap(); // warm the cache
    }
    g.bench_function("shape_100_bodies_warm_cache", |b| {
        b.iter(|| {
            for p in &people {
                black_box(shaper.shape(p).unwrap());
            }
        })
    });
    g.finish();
}

criterion_group!(benches, body);
criterion_main!(benches);
