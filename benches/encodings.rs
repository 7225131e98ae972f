//! Encoding benchmarks: encode and decode of one 13380-vertex body mesh per
//! encoding (vertex, global, local), plus the instance skeleton alone. The
//! joint regressor fit (≈ 5 s) runs once at setup
//! and are not measured.
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).
//! Run with `cargo bench --bench encodings`.
use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::body::assets::Assets;
use scanbooth::body::pose::{PoseVariation, Poser, Skinning};
use scanbooth::body::regressor::{FitOptions, JointRegressor};
use scanbooth::body::shape::Shaper;
use scanbooth::model::encoding::{Encoding, PoseTarget};
use scanbooth::model::global::{GlobalEncoding, Unpose};
use scanbooth::model::instance::SkeletonEmbedding;
use scanbooth::model::local::LocalEncoding;
use scanbooth::model::vertex::VertexEncoding;
use std::hint::black_box;

fn bench_encodings(c: &mut Criterion) {
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    let shaper = Shaper::new(&assets).unwrap();
    let template = shaper.template();
    let poser = Poser::load(&assets, template, "cmu_mb").unwrap();
    let reg = JointRegressor::fit_with_weights(
        &shaper,
        poser.rig(),
        Some(poser.weights()),
        &FitOptions::default(),
    )
    .unwrap();
    let template_skeleton = poser.skeleton(template, template.full_positions()).unwrap();
    let template_body = template.base_body_mesh().positions;
    let embedding = SkeletonEmbedding::new(
        poser.rig(),
        reg,
        poser.weights(),
        &template_skeleton,
        &template_body,
        &[],
    )
    .unwrap();
    // One LBS-posed body in a relaxed pose.
    let mesh = poser
        .pose_body(
            template,
            template.full_positions(),
            &PoseVariation::default().sample(4),
            Skinning::Lbs,
        )
        .unwrap()
        .mesh
        .positions;
    c.bench_function("instance skeleton (embed)", |b| {
        b.iter(|| embedding.embed(black_box(&mesh)).unwrap())
    });
    let encodings: Vec<Box<dyn Encoding>> = vec![
        Box::new(VertexEncoding {
            vertex_count: mesh.len(),
        }),
        Box::new(
            GlobalEncoding::new(
                embedding.clone(),
                poser.weights().clone(),
                Unpose::BlendOfInverses,
            )
            .unwrap(),
        ),
        Box::new(LocalEncoding::new(embedding.clone(), poser.weights().clone(), None).unwrap()),
    ];
    for enc in &encodings {
        let e = enc.encode(&mesh).unwrap();
        c.bench_function(&format!("{} encode", enc.name()), |b| {
            b.iter(|| enc.encode(black_box(&mesh)).unwrap())
        });
        c.bench_function(&format!("{} decode canonical", enc.name()), |b| {
            b.iter(|| {
                enc.decode(black_box(&e.features), PoseTarget::Canonical)
                    .unwrap()
            })
        });
        if let Some(pose) = &e.pose {
            c.bench_function(&format!("{} decode own pose", enc.name()), |b| {
                b.iter(|| {
                    enc.decode(black_box(&e.features), PoseTarget::Pose(&pose.pose))
                        .unwrap()
                })
            });
        }
    }
}

criterion_group!(benches, bench_encodings);
criterion_main!(benches);
