//! Joint regressor benchmarks: regressing the 36 cmu_mb joints from the
//! 13380 body vertices, and the whole regressed skeleton (joints + bone
//! frames). The fit (≈ 5 s) runs once at setup and is not measured.
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).
//! Run with `cargo bench --bench regressor`.
use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use scanbooth::body::assets::Assets;
use scanbooth::body::regressor::{FitOptions, JointRegressor};
use scanbooth::body::rig::RigFile;
use scanbooth::body::shape::Shaper;
use scanbooth::body::weights::SkinWeights;
use std::hint::black_box;

fn bench_regressor(c: &mut Criterion) {
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    let shaper = Shaper::new(&assets).unwrap();
    let rig = RigFile::load(&assets.rig_json("cmu_mb")).unwrap();
    let names: Vec<&str> = rig.bones.iter().map(|b| b.name.as_str()).collect();
    let weights = SkinWeights::load(
        &assets.weights_json("cmu_mb"),
        shaper.template().full_to_body(),
        &names,
    )
    .unwrap();
    let reg =
        JointRegressor::fit_with_weights(&shaper, &rig, Some(&weights), &FitOptions::default())
            .unwrap();
    let body: Vec<Vec3> = shaper.template().base_body_mesh().positions;
    c.bench_function("regress 36 joints", |b| {
        b.iter(|| reg.regress(black_box(&body)).unwrap())
    });
    c.bench_function("skeleton_from_body cmu_mb", |b| {
        b.iter(|| reg.skeleton_from_body(&rig, black_box(&body)).unwrap())
    });
}

criterion_group!(benches, bench_regressor);
criterion_main!(benches);
