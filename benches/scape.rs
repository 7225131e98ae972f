//! SCAPE baseline benchmarks: encode + decode of one full
//! body (13,380 vertices, LBS-posed with the cmu_mb rig), each alone, and the
//! one-off precomputation (edge frames, symbolic + numeric Cholesky).
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).
//! Run with `cargo bench --bench scape`.
use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{PopulationOptions, make_person, population_detail_modifiers};
use scanbooth::body::pose::{PoseVariation, Poser, Skinning};
use scanbooth::body::shape::Shaper;
use scanbooth::model::scape::{
    ScapeEncoder, centroid, part_rotations_from_skinning, triangle_parts,
};
use std::hint::black_box;
use std::time::Duration;

fn bench_scape(c: &mut Criterion) {
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    let shaper = Shaper::new(&assets).unwrap();
    let cmu = Poser::load(&assets, shaper.template(), "cmu_mb").unwrap();
    let template = shaper.template().base_body_mesh();
    let parts = triangle_parts(cmu.weights(), &template.triangles).unwrap();
    let details = population_detail_modifiers(shaper.detail_names());
    let options = PopulationOptions {
        seed: 2026,
        ..Default::default()
    };
    let person = make_person(&shaper, &options, 1, &details).unwrap();
    let mut full = shaper.shape(&person.shape).unwrap();
    shaper.template().ground(&mut full).unwrap();
    let posed = cmu
        .pose_body(
            shaper.template(),
            &full,
            &PoseVariation::default().sample(7),
            Skinning::Lbs,
        )
        .unwrap();
    let positions = posed.mesh.positions;
    let rotations = part_rotations_from_skinning(&posed.posed.skinning);
    let anchor = centroid(&positions);

    let mut g = c.benchmark_group("scape");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    g.bench_function("new (frames + Cholesky) 13380 v", |b| {
        b.iter(|| ScapeEncoder::new(black_box(&template), parts.clone()).unwrap())
    });
    let encoder = ScapeEncoder::new(&template, parts.clone()).unwrap();
    g.bench_function("encode + decode 13380 v", |b| {
        b.iter(|| {
            let s = encoder.encode(black_box(&positions), &rotations).unwrap();
            encoder.decode(&s, &rotations, anchor).unwrap()
        })
    });
    g.bench_function("encode 13380 v", |b| {
        b.iter(|| encoder.encode(black_box(&positions), &rotations).unwrap())
    });
    let features = encoder.encode(&positions, &rotations).unwrap();
    g.bench_function("decode 13380 v", |b| {
        b.iter(|| {
            encoder
                .decode(black_box(&features), &rotations, anchor)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench_scape);
criterion_main!(benches);
