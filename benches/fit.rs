//! Fit benchmark: `fit_body` on the merged demo session (640×480, six
//! views) with the default options. Setup (not measured): the joint
//! regressor, a test model of 80 adults of population seed 3 (local
//! encoding with carried offsets, exact PCA) and the merge of the demo
//! session.
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).
//! Run with `cargo bench --bench fit`.
use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::body::pose::Poser;
use scanbooth::body::regressor::{FitOptions as RegressorOptions, JointRegressor};
use scanbooth::depth::ProcessOptions;
use scanbooth::fit::{FitModel, FitOptions, fit_body};
use scanbooth::model::encoding::Encoding;
use scanbooth::model::instance::SkeletonEmbedding;
use scanbooth::model::local::LocalEncoding;
use scanbooth::model::pca::{InMemorySource, Pca};
use scanbooth::register::{MultiviewOptions, merge_shot};
use scanbooth::synth::people::PeopleGenerator;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn bench_fit(c: &mut Criterion) {
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    let people = PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed: 3,
            ..Default::default()
        },
    )
    .unwrap();
    let template = people.shaper().template();
    let poser = Poser::load(&assets, template, "cmu_mb").unwrap();
    let regressor = JointRegressor::fit_with_weights(
        people.shaper(),
        poser.rig(),
        Some(poser.weights()),
        &RegressorOptions::default(),
    )
    .unwrap();
    let template_skeleton = poser.skeleton(template, template.full_positions()).unwrap();
    let embedding = SkeletonEmbedding::new(
        poser.rig(),
        regressor,
        poser.weights(),
        &template_skeleton,
        &template.base_body_mesh().positions,
        &[],
    )
    .unwrap();
    let encoding = LocalEncoding::new(embedding, poser.weights().clone(), None).unwrap();
    let rows: Vec<Vec<f64>> = (0..80)
        .map(|i| {
            let p = people.person(i, None).unwrap();
            encoding.encode(&p.mesh.positions).unwrap().features
        })
        .collect();
    let pca = Pca::fit(&mut InMemorySource::from_rows_f64(&rows).unwrap(), 40).unwrap();
    let triangles = template.body_triangles().to_vec();
    let model = FitModel {
        encoding: &encoding,
        pca: &pca,
        triangles: &triangles,
    };
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo");
    let session = scanbooth::io::session::Session::open(&dir).unwrap();
    let rig = session.manifest().rig.clone();
    let images: Vec<_> = rig
        .cameras
        .iter()
        .map(|cam| session.frame(0, cam.id).unwrap())
        .collect();
    let cloud = merge_shot(
        &rig,
        &images,
        &ProcessOptions::default(),
        &MultiviewOptions::default(),
        0,
    )
    .unwrap()
    .cloud;
    let options = FitOptions::default();
    let mut group = c.benchmark_group("fit");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    group.bench_function("fit_body demo 640x480", |b| {
        b.iter(|| fit_body(black_box(&model), black_box(&cloud), &options).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
