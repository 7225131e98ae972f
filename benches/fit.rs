//! Fit benchmark: `fit_body` on the merged demo session (640×480, six
//! views), started from the model's mean pose as the replay does, with the
//! default options, on two models:
//!
//! - `fit/fit_body demo 640x480`: the test model of `tests/fit.rs` (joint
//!   regressor, rest rotations calibrated on 8 rest bodies of population
//!   seed 5, 80 adults of population seed 3, local encoding with carried
//!   offsets, exact PCA of 40 components, their mean pose);
//! - `fit/fit_body demo 640x480 default model`: the embedded default model
//!   (`models/default.sbmodel`, what `scanbooth replay` uses).
//!
//! - `fit/detail demo 640x480 default model`: the detail layer
//!   (`fit::detail`, default options) on the default model's fit of the
//!   same cloud.
//!
//! - `fit/self_check demo 640x480 default model`: the fit's self-check
//!   (`fit::check`: the part labels and every check) on that fit, the
//!   kd-tree over the scan (the fit's own) built outside the timing.
//!
//! Setup (the models, the merge of the demo session) is not measured.
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).
//! Run with `cargo bench --bench fit` (or `--profile test` to reuse the
//! test build).
use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::body::pose::Poser;
use scanbooth::body::regressor::{FitOptions as RegressorOptions, JointRegressor};
use scanbooth::body::skeleton::Skeleton;
use scanbooth::depth::ProcessOptions;
use scanbooth::fit::check::{CheckInput, PartLabels, ResidualBound, self_check};
use scanbooth::fit::detail::{DetailOptions, detail};
use scanbooth::fit::{FitModel, FitOptions, fit_body};
use scanbooth::model::Model;
use scanbooth::model::encoding::Encoding;
use scanbooth::model::instance::SkeletonEmbedding;
use scanbooth::model::local::LocalEncoding;
use scanbooth::model::pca::{InMemorySource, Pca};
use scanbooth::register::{MultiviewOptions, merge_shot};
use scanbooth::replay::fit_model;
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
    // As tests/fit.rs: rest rotations calibrated on 8 rest bodies of seed 5.
    let calib = poser.rest_bodies(people.shaper(), 5, 8).unwrap();
    let calib_refs: Vec<(&[Vec3], &Skeleton)> =
        calib.iter().map(|(b, s)| (b.as_slice(), s)).collect();
    let embedding = SkeletonEmbedding::new(
        poser.rig(),
        regressor,
        poser.weights(),
        &template_skeleton,
        &template.base_body_mesh().positions,
        &calib_refs,
    )
    .unwrap();
    let encoding = LocalEncoding::new(embedding, poser.weights().clone(), None).unwrap();
    let bodies: Vec<Vec<Vec3>> = (0..80)
        .map(|i| people.person(i, None).unwrap().mesh.positions)
        .collect();
    let mean_pose = encoding.embedding().mean_pose(&bodies).unwrap();
    let rows: Vec<Vec<f64>> = bodies
        .iter()
        .map(|b| encoding.encode(b).unwrap().features)
        .collect();
    let pca = Pca::fit(&mut InMemorySource::from_rows_f64(&rows).unwrap(), 40).unwrap();
    let triangles = template.body_triangles().to_vec();
    let model = FitModel {
        encoding: &encoding,
        pca: &pca,
        triangles: &triangles,
    };
    let default_model = Model::embedded_default().expect("embedded default model");
    let default_fit_model = fit_model(default_model).expect("a local-encoding model");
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
    let options = FitOptions {
        start_rotations: Some(mean_pose),
        ..FitOptions::default()
    };
    let default_options = FitOptions {
        start_rotations: default_model.mean_pose(),
        ..FitOptions::default()
    };
    let mut group = c.benchmark_group("fit");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    group.bench_function("fit_body demo 640x480", |b| {
        b.iter(|| fit_body(black_box(&model), black_box(&cloud), &options).unwrap())
    });
    group.bench_function("fit_body demo 640x480 default model", |b| {
        b.iter(|| {
            fit_body(
                black_box(&default_fit_model),
                black_box(&cloud),
                &default_options,
            )
            .unwrap()
        })
    });
    let fitted = fit_body(&default_fit_model, &cloud, &default_options).unwrap();
    group.bench_function("detail demo 640x480 default model", |b| {
        b.iter(|| {
            detail(
                black_box(&fitted.scan_mesh),
                black_box(&fitted.canonical_mesh),
                black_box(&cloud),
                &DetailOptions::default(),
            )
            .unwrap()
        })
    });
    let tree = scanbooth::geom::KdTree::build(&cloud.positions);
    let posed: Vec<glam::DVec3> = fitted
        .scan_mesh
        .positions
        .iter()
        .map(|p| p.as_dvec3())
        .collect();
    let canonical: Vec<glam::DVec3> = fitted
        .canonical_mesh
        .positions
        .iter()
        .map(|p| p.as_dvec3())
        .collect();
    let feet = scanbooth::fit::evidence::feet_facing(&cloud.positions, 0.0);
    group.bench_function("self_check demo 640x480 default model", |b| {
        b.iter(|| {
            let labels = PartLabels::new(&default_fit_model);
            self_check(
                &CheckInput {
                    scan: black_box(&cloud.positions),
                    tree: &tree,
                    posed: &posed,
                    canonical: &canonical,
                    residuals: &fitted.residuals,
                    feet: feet.as_ref(),
                    labels: &labels,
                },
                ResidualBound {
                    mean: default_options.plausible_mean,
                    inliers: default_options.plausible_inliers,
                },
                &default_options.checks,
            )
        })
    });
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
