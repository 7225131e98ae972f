//! Model-based fitting (paper §4.2): Jacobians against
//! finite differences, fits to bodies not in the model's training set
//! (a dense noisy cloud, the committed demo session, the same cloud turned
//! back to front, one person in two poses), and bad input.
//!
//! The test model is built here: 80 adults of population seed 3 in relaxed
//! poses (the 163-bone rig, DQS), local encoding with carried offsets, exact
//! PCA; cached in a `OnceLock`. The fitted bodies come from population seed
//! `FIXTURE_POPULATION_SEED` (the demo's), not in the training set.
//!
//! Needs `fixtures/makehuman/fetch` (or `$SCANBOOTH_MAKEHUMAN_DIR`); fails
//! loudly when the cache is missing. Figures: `cargo test --test fit --
//! --nocapture`.

use glam::{DQuat, DVec3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::body::pose::{PoseVariation, Poser};
use scanbooth::body::regressor::{FitOptions as RegressorOptions, JointRegressor};
use scanbooth::body::skeleton::Skeleton;
use scanbooth::depth::ProcessOptions;
use scanbooth::error::{Classify, ErrorClass};
use scanbooth::fit::jacobian::{Evaluator, FitState, ParamLayout, VertexJacobian};
use scanbooth::fit::prior::{JointLimits, PriorWeights, prior_residuals};
use scanbooth::fit::{FitError, FitModel, FitOptions, FitResult, fit_body};
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::model::encoding::Encoding;
use scanbooth::model::instance::{InstancePose, SkeletonEmbedding};
use scanbooth::model::local::LocalEncoding;
use scanbooth::model::pca::{InMemorySource, Pca};
use scanbooth::register::{MultiviewOptions, merge_shot};
use scanbooth::synth::fixtures::FIXTURE_POPULATION_SEED;
use scanbooth::synth::people::PeopleGenerator;
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

/// Training set size and seed of the test model.
const TRAINING: usize = 80;
const TRAINING_SEED: u64 = 3;

struct World {
    truth: PeopleGenerator,
    encoding: LocalEncoding,
    pca: Pca,
    triangles: Vec<[u32; 3]>,
    /// The training bodies' mean pose (what a built model carries).
    mean_pose: Vec<DQuat>,
}

/// The options the replay uses: the defaults, started from (and the frozen
/// bones held at) the training data's mean pose.
fn replay_options() -> FitOptions {
    FitOptions {
        start_rotations: Some(world().mean_pose.clone()),
        ..FitOptions::default()
    }
}

impl World {
    fn model(&self) -> FitModel<'_> {
        FitModel {
            encoding: &self.encoding,
            pca: &self.pca,
            triangles: &self.triangles,
        }
    }
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let assets = Assets::locate()
            .expect("MakeHuman assets missing: run `fixtures/makehuman/fetch` first");
        let t0 = Instant::now();
        let training = PeopleGenerator::new(
            &assets,
            PopulationOptions {
                seed: TRAINING_SEED,
                ..Default::default()
            },
        )
        .unwrap();
        let template = training.shaper().template();
        let poser = Poser::load(&assets, template, "cmu_mb").unwrap();
        let template_skeleton: Skeleton =
            poser.skeleton(template, template.full_positions()).unwrap();
        let template_body = template.base_body_mesh().positions;
        let regressor = JointRegressor::fit_with_weights(
            training.shaper(),
            poser.rig(),
            Some(poser.weights()),
            &RegressorOptions::default(),
        )
        .unwrap();
        eprintln!("joint regressor in {:.1} s", t0.elapsed().as_secs_f64());
        // Roll offsets and canonical rest rotations calibrated on 8 rest
        // bodies of population seed 5, as `ModelEncoder::from_assets`.
        let calib = poser.rest_bodies(training.shaper(), 5, 8).unwrap();
        let calib_refs: Vec<(&[Vec3], &Skeleton)> =
            calib.iter().map(|(b, s)| (b.as_slice(), s)).collect();
        let embedding = SkeletonEmbedding::new(
            poser.rig(),
            regressor,
            poser.weights(),
            &template_skeleton,
            &template_body,
            &calib_refs,
        )
        .unwrap();
        let encoding = LocalEncoding::new(embedding, poser.weights().clone(), None).unwrap();
        let t1 = Instant::now();
        let bodies: Vec<Vec<Vec3>> = (0..TRAINING)
            .map(|i| training.person(i, None).unwrap().mesh.positions)
            .collect();
        let mean_pose = encoding.embedding().mean_pose(&bodies).unwrap();
        let rows: Vec<Vec<f64>> = bodies
            .iter()
            .map(|b| encoding.encode(b).unwrap().features)
            .collect();
        let pca = Pca::fit(&mut InMemorySource::from_rows_f64(&rows).unwrap(), 40).unwrap();
        eprintln!(
            "{TRAINING} training bodies encoded + PCA ({} components) in {:.1} s",
            pca.n_components(),
            t1.elapsed().as_secs_f64()
        );
        let truth = PeopleGenerator::new(
            &assets,
            PopulationOptions {
                seed: FIXTURE_POPULATION_SEED,
                ..Default::default()
            },
        )
        .unwrap();
        World {
            triangles: template.body_triangles().to_vec(),
            truth,
            encoding,
            pca,
            mean_pose,
        }
    })
}

/// A dense cloud on `mesh`: `count` points uniform by area, each moved
/// along its triangle normal by N(0, `noise` m), normals = triangle normals.
fn sample_cloud(mesh: &TriMesh, count: usize, noise: f64, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let areas: Vec<f64> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .collect();
    let mut cdf = Vec::with_capacity(areas.len());
    let mut acc = 0.0;
    for a in &areas {
        acc += a;
        cdf.push(acc);
    }
    let normal = Normal::new(0.0, noise).unwrap();
    let mut positions = Vec::with_capacity(count);
    let mut normals = Vec::with_capacity(count);
    for _ in 0..count {
        let x = rng.random_range(0.0..acc);
        let t = cdf.partition_point(|c| *c < x).min(cdf.len() - 1);
        let [a, b, c] = mesh.triangles[t].map(|i| mesh.positions[i as usize].as_dvec3());
        let (mut u, mut v): (f64, f64) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        let n = (b - a).cross(c - a).normalize_or(DVec3::Y);
        let p = a + u * (b - a) + v * (c - a) + normal.sample(&mut rng) * n;
        positions.push(p.as_vec3());
        normals.push(n.as_vec3());
    }
    PointCloud {
        positions,
        normals: Some(normals),
        ..Default::default()
    }
}

fn per_vertex_mm(a: &[Vec3], b: &[Vec3]) -> Vec<f64> {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x.distance(*y)) * 1e3)
        .collect()
}

fn mean_p95(e: &[f64]) -> (f64, f64) {
    let mut s = e.to_vec();
    s.sort_by(f64::total_cmp);
    let p95 = s[((0.95 * (s.len() - 1) as f64).round()) as usize];
    (s.iter().sum::<f64>() / s.len() as f64, p95)
}

fn report(label: &str, r: &FitResult) {
    eprintln!(
        "{label}: facing {}° (scores {:?}), {:.0} ms (init {:.0}), stages {:?}",
        r.facing_deg,
        r.facing_scores
            .iter()
            .map(|(f, s)| format!("{f}:{:.2e}", s))
            .collect::<Vec<_>>(),
        r.total_ms,
        r.init_ms,
        r.stages
            .iter()
            .map(|s| format!(
                "{:?} {} it {:?} {:.0} ms",
                s.kind, s.iterations, s.termination, s.time_ms
            ))
            .collect::<Vec<_>>()
    );
    let s = &r.residuals;
    eprintln!(
        "  scan→model mean {:.2} / median {:.2} / p95 {:.2} mm, inliers {:.3}; model→scan mean {:.2} / median {:.2} / p95 {:.2} mm; |β|max {:.2}",
        s.scan_to_model_mean * 1e3,
        s.scan_to_model_median * 1e3,
        s.scan_to_model_p95 * 1e3,
        s.inlier_fraction,
        s.model_to_scan_mean * 1e3,
        s.model_to_scan_median * 1e3,
        s.model_to_scan_p95 * 1e3,
        r.beta.iter().fold(0.0f64, |a, b| a.max(b.abs()))
    );
}

/// A random state: local rotations up to 0.4 rad, root turned, β in ±1.5.
fn random_state(ev: &Evaluator<'_>, seed: u64) -> FitState {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let emb = ev.model().encoding.embedding();
    let mut pose: InstancePose = emb.canonical_pose();
    for q in &mut pose.local_rotations {
        let axis = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize_or(DVec3::X);
        *q = DQuat::from_axis_angle(axis, rng.random_range(0.05..0.4));
    }
    pose.root_head += DVec3::new(0.1, -0.05, 0.2);
    FitState {
        pose,
        beta: (0..ev.components())
            .map(|_| rng.random_range(-1.5..1.5))
            .collect(),
    }
}

#[test]
fn every_jacobian_block_matches_central_differences() {
    let w = world();
    let model = w.model();
    let ev = Evaluator::new(&model, 10).unwrap();
    let state = random_state(&ev, 42);
    let posed = ev.pose(&state).unwrap();
    let emb = model.encoding.embedding();
    let n = ev.bone_count();
    let all: Vec<usize> = (0..n).collect();
    let layout = ParamLayout::new(n, true, &all, ev.components());
    let deep = emb.bone_names.iter().position(|b| b == "LeftHand").unwrap();
    assert!(
        ev.ancestors(deep).len() >= 7,
        "LeftHand is deep in the chain"
    );
    // Vertices: a spread of the body plus the heaviest ones of LeftHand.
    let mut vertices: Vec<usize> = (0..ev.vertex_count()).step_by(997).collect();
    let weights = model.encoding.weights();
    vertices.extend(
        (0..ev.vertex_count())
            .filter(|&i| weights.weight(i, deep) > 0.5)
            .step_by(37)
            .take(20),
    );
    let h = 1e-6;
    let mut blocks: Vec<(&str, Vec<usize>)> = vec![
        ("rigid (root head + root rotation)", vec![0, 1, 2, 3, 4, 5]),
        ("LeftHand rotation", {
            let b = layout.bone_index(deep).unwrap();
            vec![b, b + 1, b + 2]
        }),
        (
            "shape β",
            (layout.shape_index()..layout.len()).collect::<Vec<_>>(),
        ),
    ];
    blocks.push(("every bone rotation", (3..layout.shape_index()).collect()));
    let mut jac = VertexJacobian::default();
    let mut scratch = vec![(DVec3::ZERO, 0.0); n];
    for (name, params) in &blocks {
        let mut worst: f64 = 0.0;
        for &p in params {
            let mut delta = vec![0.0; layout.len()];
            delta[p] = h;
            let plus = ev
                .pose(&ev.apply_step(&state, &posed, &layout, &delta))
                .unwrap();
            delta[p] = -h;
            let minus = ev
                .pose(&ev.apply_step(&state, &posed, &layout, &delta))
                .unwrap();
            let mut num = 0.0f64;
            let mut den = 0.0f64;
            for &i in &vertices {
                ev.vertex_jacobian(&posed, i, &layout, &mut jac, &mut scratch);
                let analytic = jac
                    .columns
                    .iter()
                    .filter(|(c, _)| *c == p)
                    .map(|(_, d)| *d)
                    .sum::<DVec3>();
                let fd = (ev.vertex(&plus, i) - ev.vertex(&minus, i)) / (2.0 * h);
                num = num.max((analytic - fd).length());
                den = den.max(fd.length());
            }
            if den > 1e-9 {
                worst = worst.max(num / den);
            }
        }
        eprintln!("Jacobian block {name}: max relative error {worst:.2e}");
        assert!(worst < 1e-5, "{name}: relative error {worst:e}");
    }
    // The prior's Jacobian too (pose pull and active limits).
    let tight = JointLimits {
        bones: Vec::new(),
        default_range: [[-5.0, 5.0]; 3],
    };
    let limits = tight.resolve(&emb.bone_names);
    let weights = PriorWeights {
        shape: 0.3,
        pose: 0.2,
        limits: 2.0,
    };
    let base = prior_residuals(&ev, &posed, &layout, &limits, &weights);
    let mut worst: f64 = 0.0;
    for p in 0..layout.len() {
        let mut delta = vec![0.0; layout.len()];
        delta[p] = h;
        let plus = ev
            .pose(&ev.apply_step(&state, &posed, &layout, &delta))
            .unwrap();
        delta[p] = -h;
        let minus = ev
            .pose(&ev.apply_step(&state, &posed, &layout, &delta))
            .unwrap();
        let rp = prior_residuals(&ev, &plus, &layout, &limits, &weights);
        let rm = prior_residuals(&ev, &minus, &layout, &limits, &weights);
        assert_eq!(rp.len(), base.len());
        for ((r0, a), b) in base.iter().zip(&rp).zip(&rm) {
            let fd = (a.value - b.value) / (2.0 * h);
            let an: f64 = r0
                .jacobian
                .iter()
                .filter(|(c, _)| *c == p)
                .map(|(_, d)| d)
                .sum();
            worst = worst.max((an - fd).abs() / fd.abs().max(1e-3));
        }
    }
    eprintln!("prior Jacobian: max relative error {worst:.2e}");
    assert!(worst < 1e-5, "prior Jacobian relative error {worst:e}");
}

/// Guards, not bars (measured values with margin; `docs/fit.md`): mean and
/// 95th percentile per-vertex error (mm) of the fitted scan-pose mesh
/// against the ground truth, for the dense noisy cloud of a held-out body
/// (measured 2.49 / 7.63 mm, 2026-12-14, commit fea5bb6).
const GUARD_DENSE_MEAN_MM: f64 = 3.5;
const GUARD_DENSE_P95_MM: f64 = 10.0;

/// How far the fitted body is turned about +Y from the truth (degrees,
/// absolute): the turn of the best rigid motion taking the truth's vertices
/// onto the fit's (a back-to-front fit gives about 180°). `facing_deg` in the
/// result is only the kept trial's start (the feet's evidence ± the trials'
/// spread); the stages turn the body from there.
fn body_turn_deg(truth: &[Vec3], fitted: &[Vec3]) -> f64 {
    let all: Vec<usize> = (0..truth.len()).collect();
    scanbooth::eval::accuracy::score::facing_error_deg(truth, fitted, &all).abs()
}

/// A held-out person (fixture population, not the training seed) posed in
/// its relaxed pose by the 163-bone rig with DQS, sampled densely with
/// 1 mm noise.
fn dense_case(index: usize) -> (Vec<Vec3>, PointCloud) {
    let w = world();
    let p = w.truth.person(index, None).unwrap();
    let cloud = sample_cloud(&p.mesh, 60_000, 0.001, 100 + index as u64);
    (p.mesh.positions, cloud)
}

#[test]
fn fits_a_dense_noisy_cloud_of_a_held_out_body() {
    let w = world();
    let (truth, cloud) = dense_case(1);
    let r = fit_body(&w.model(), &cloud, &replay_options()).unwrap();
    report("dense held-out body 1", &r);
    let (mean, p95) = mean_p95(&per_vertex_mm(&r.scan_mesh.positions, &truth));
    eprintln!("  per-vertex error vs truth: mean {mean:.2} mm, p95 {p95:.2} mm");
    let turn = body_turn_deg(&truth, &r.scan_mesh.positions);
    assert!(turn < 3.0, "body turned {turn:.1}° from the truth");
    assert!(
        mean < GUARD_DENSE_MEAN_MM && p95 < GUARD_DENSE_P95_MM,
        "mean {mean:.2} mm, p95 {p95:.2} mm"
    );
}

#[test]
fn a_cloud_turned_back_to_front_still_fits_front_to_front() {
    let w = world();
    let (truth, mut cloud) = dense_case(1);
    // 180° about +Y through the booth centre: x → −x, z → −z.
    let turn = |v: Vec3| Vec3::new(-v.x, v.y, -v.z);
    for p in &mut cloud.positions {
        *p = turn(*p);
    }
    for n in cloud.normals.as_mut().unwrap() {
        *n = turn(*n);
    }
    let truth: Vec<Vec3> = truth.into_iter().map(turn).collect();
    let r = fit_body(&w.model(), &cloud, &replay_options()).unwrap();
    report("dense body 1 turned 180°", &r);
    let (mean, p95) = mean_p95(&per_vertex_mm(&r.scan_mesh.positions, &truth));
    eprintln!("  per-vertex error vs truth: mean {mean:.2} mm, p95 {p95:.2} mm");
    let turn = body_turn_deg(&truth, &r.scan_mesh.positions);
    assert!(
        turn < 3.0,
        "body turned {turn:.1}° from the truth (kept trial {}, scores {:?})",
        r.facing_deg,
        r.facing_scores
    );
    assert!(
        mean < GUARD_DENSE_MEAN_MM && p95 < GUARD_DENSE_P95_MM,
        "mean {mean:.2} mm, p95 {p95:.2} mm"
    );
}

/// Guard for the canonical meshes of one person fitted in two poses (mean
/// per-vertex distance, mm).
const GUARD_TWO_POSES_MM: f64 = 1.0;

#[test]
fn one_person_in_two_poses_gives_the_same_canonical_body() {
    let w = world();
    let poses = PoseVariation::default().sample_set(7, 2);
    let mut canon = Vec::new();
    for (k, pose) in poses.iter().enumerate() {
        let p = w.truth.person(2, Some(*pose)).unwrap();
        let cloud = sample_cloud(&p.mesh, 60_000, 0.001, 200 + k as u64);
        let r = fit_body(&w.model(), &cloud, &replay_options()).unwrap();
        report(&format!("person 2, pose {k}"), &r);
        canon.push(r.canonical_mesh.positions);
    }
    let (mean, p95) = mean_p95(&per_vertex_mm(&canon[0], &canon[1]));
    eprintln!("two poses → canonical: mean {mean:.2} mm, p95 {p95:.2} mm");
    assert!(mean < GUARD_TWO_POSES_MM, "mean {mean:.2} mm");
}

/// The fit accuracy bar for the 640×480 demo session: mean < 6 mm, p95 < 15 mm
/// per vertex against `ground_truth/body.ply` (this test model: 4.38 /
/// 12.07 mm, 2026-12-14, commit fea5bb6; `docs/fit.md`), asserted.
const DEMO_BAR_MEAN_MM: f64 = 6.0;
const DEMO_BAR_P95_MM: f64 = 15.0;

#[test]
fn fits_the_demo_session_merged_by_the_pipeline() {
    let w = world();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo");
    let session = scanbooth::io::session::Session::open(&dir).unwrap();
    let rig = session.manifest().rig.clone();
    let images: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| session.frame(0, c.id).unwrap())
        .collect();
    let t0 = Instant::now();
    let merged = merge_shot(
        &rig,
        &images,
        &ProcessOptions::default(),
        &MultiviewOptions::default(),
        0,
    )
    .unwrap();
    eprintln!(
        "demo merged: {} points in {:.2} s",
        merged.cloud.len(),
        t0.elapsed().as_secs_f64()
    );
    let truth = scanbooth::io::ply::read_ply(&dir.join("ground_truth/body.ply"))
        .unwrap()
        .into_mesh();
    let r = fit_body(&w.model(), &merged.cloud, &replay_options()).unwrap();
    report("demo session", &r);
    let (mean, p95) = mean_p95(&per_vertex_mm(&r.scan_mesh.positions, &truth.positions));
    eprintln!(
        "  demo per-vertex error vs ground truth: mean {mean:.2} mm, p95 {p95:.2} mm (bar {DEMO_BAR_MEAN_MM} / {DEMO_BAR_P95_MM} mm)"
    );
    let turn = body_turn_deg(&truth.positions, &r.scan_mesh.positions);
    assert!(turn < 3.0, "body turned {turn:.1}° from the truth");
    assert!(
        mean < DEMO_BAR_MEAN_MM && p95 < DEMO_BAR_P95_MM,
        "mean {mean:.2} mm, p95 {p95:.2} mm"
    );
}

#[test]
fn bad_input_errors_name_the_problem() {
    let w = world();
    let model = w.model();
    let o = FitOptions::distal_free();
    let empty = fit_body(&model, &PointCloud::default(), &o).unwrap_err();
    assert!(matches!(empty, FitError::EmptyCloud), "{empty:?}");
    assert!(empty.to_string().contains("scan.positions"), "{empty}");
    let pts = vec![Vec3::new(0.0, 1.0, 0.0); 10];
    let no_normals = fit_body(&model, &PointCloud::from_positions(pts.clone()), &o).unwrap_err();
    assert!(
        matches!(
            no_normals,
            FitError::NoNormals {
                points: 10,
                found: 0
            }
        ),
        "{no_normals:?}"
    );
    assert!(
        no_normals.to_string().contains("scan.normals"),
        "{no_normals}"
    );
    let mut nan = PointCloud {
        positions: pts.clone(),
        normals: Some(vec![Vec3::Y; 10]),
        ..Default::default()
    };
    nan.positions[4].y = f32::NAN;
    let e = fit_body(&model, &nan, &o).unwrap_err();
    assert!(
        matches!(
            e,
            FitError::NonFinite {
                field: "scan.positions",
                index: 4
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("scan.positions[4]"), "{e}");
    let mut nan_n = nan.clone();
    nan_n.positions[4].y = 1.0;
    nan_n.normals.as_mut().unwrap()[7] = Vec3::NAN;
    let e = fit_body(&model, &nan_n, &o).unwrap_err();
    assert!(e.to_string().contains("scan.normals[7]"), "{e}");
    assert_eq!(e.class(), ErrorClass::BadInput);
    // A model whose PCA does not match the encoding.
    let small = Pca::fit(
        &mut InMemorySource::from_rows_f64(&[vec![0.0, 1.0], vec![1.0, 0.0], vec![2.0, 2.0]])
            .unwrap(),
        2,
    )
    .unwrap();
    let bad_model = FitModel {
        encoding: &w.encoding,
        pca: &small,
        triangles: &w.triangles,
    };
    let cloud = PointCloud {
        positions: pts.clone(),
        normals: Some(vec![Vec3::Y; 10]),
        ..Default::default()
    };
    let e = fit_body(&bad_model, &cloud, &o).unwrap_err();
    assert!(
        matches!(e, FitError::ModelMismatch { expected, found: 2, .. } if expected == w.encoding.dim()),
        "{e}"
    );
    assert!(e.to_string().contains("PCA dimension"), "{e}");
    // A bad option names its field.
    let mut bad = FitOptions::distal_free();
    bad.stages[1].max_dist = [0.05, -1.0];
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("stages[1]"), "{e}");
    let mut bad = FitOptions::distal_free();
    bad.pose_kernel_alternatives = vec![1.5, f64::NAN];
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("pose_kernel_alternatives"), "{e}");
    let mut bad = FitOptions::distal_free();
    bad.stages[1].kernel_scale = 0.0;
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("stages[1].kernel_scale"), "{e}");
    let mut bad = FitOptions::distal_free();
    bad.shape_prior_points_ref = Some(-5.0);
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("shape_prior_points_ref"), "{e}");
    // The speed options (docs/fit.md "Speed") name theirs too.
    let mut bad = FitOptions::distal_free();
    bad.stages[0].sample_stride = 0;
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("stages[0].sample_stride"), "{e}");
    let mut bad = FitOptions::distal_free();
    bad.facing_subsample = 0;
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("facing_subsample"), "{e}");
    let mut bad = FitOptions::distal_free();
    bad.energy_tolerance = f64::NAN;
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("energy_tolerance"), "{e}");
    let mut bad = FitOptions::distal_free();
    bad.energy_patience = 0;
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("energy_patience"), "{e}");
    let mut bad = FitOptions::distal_free();
    bad.checks.limb_m = -0.01;
    let e = fit_body(&model, &cloud, &bad).unwrap_err();
    assert!(e.to_string().contains("checks.limb_m"), "{e}");
    // Not a person: a flat sheet of points far from any body.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let sheet: Vec<Vec3> = (0..5000)
        .map(|_| {
            Vec3::new(
                rng.random_range(-1.0..1.0),
                0.5,
                rng.random_range(-1.0..1.0),
            )
        })
        .collect();
    let sheet_cloud = PointCloud {
        normals: Some(vec![Vec3::Y; sheet.len()]),
        positions: sheet,
        ..Default::default()
    };
    let e = fit_body(&model, &sheet_cloud, &o).unwrap_err();
    // Every try fails its residual check: refused, naming the check; the
    // best try is what `fit_body_inspect` returns.
    match &e {
        FitError::Rejected { attempts, .. } => assert!(*attempts >= 2, "{attempts} tries"),
        other => panic!("expected a refusal, got {other}"),
    }
    let best = scanbooth::fit::fit_body_inspect(&model, &sheet_cloud, &o).unwrap();
    assert!(!best.checks.passed);
    assert!(best.checks.failed_ids().contains(&"residuals"));
    assert_eq!(best.attempts.iter().filter(|a| a.kept).count(), 1);
    assert!(e.to_string().contains("scan → model mean"), "{e}");
}

/// The merged demo cloud and its ground-truth mesh.
fn demo_cloud() -> (PointCloud, TriMesh) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo");
    let session = scanbooth::io::session::Session::open(&dir).unwrap();
    let rig = session.manifest().rig.clone();
    let images: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| session.frame(0, c.id).unwrap())
        .collect();
    let merged = merge_shot(
        &rig,
        &images,
        &ProcessOptions::default(),
        &MultiviewOptions::default(),
        0,
    )
    .unwrap();
    let truth = scanbooth::io::ply::read_ply(&dir.join("ground_truth/body.ply"))
        .unwrap()
        .into_mesh();
    (merged.cloud, truth)
}

/// Diagnostic (ignored by default): option variants on the demo session,
/// per-vertex error against the ground truth for each.
#[test]
#[ignore]
fn diagnose_demo_options() {
    let w = world();
    let (cloud, truth) = demo_cloud();
    let base = FitOptions::distal_free();
    let mut variants: Vec<(&str, FitOptions)> = vec![("default", base.clone())];
    let mut o = base.clone();
    o.stages[2].prior[1].shape = 1e-4;
    o.stages[2].prior[1].pose = 1e-4;
    o.model_samples = 5000;
    o.scan_samples = 5000;
    variants.push(("weaker final priors, 5000 samples", o));
    let mut o = base.clone();
    o.frozen_bones.clear();
    o.point_weight = 0.3;
    variants.push(("nothing frozen, point weight 0.3", o));
    // The model's floor: the truth encoded, projected on the first M
    // components and decoded in its own frames.
    let enc = w.encoding.encode(&truth.positions).unwrap();
    let beta = w.pca.project_std(&enc.features).unwrap();
    for m in [20, 40] {
        let mut b = beta.clone();
        b.iter_mut().skip(m).for_each(|x| *x = 0.0);
        let f = w.pca.synthesize_std(&b).unwrap();
        let frames = enc.pose.as_ref().unwrap().bone_to_world.clone();
        let dec = w
            .encoding
            .decode(&f, scanbooth::model::encoding::PoseTarget::Frames(&frames))
            .unwrap();
        let (mean, p95) = mean_p95(&per_vertex_mm(&dec, &truth.positions));
        eprintln!("model floor, {m} components, own frames: mean {mean:.2} mm, p95 {p95:.2} mm");
    }
    let weights = w.encoding.weights();
    let names = &w.encoding.embedding().bone_names;
    for (name, o) in variants {
        let r = fit_body(&w.model(), &cloud, &o).unwrap();
        let err = per_vertex_mm(&r.scan_mesh.positions, &truth.positions);
        let (mean, p95) = mean_p95(&err);
        report(name, &r);
        eprintln!("  {name}: per-vertex mean {mean:.2} mm, p95 {p95:.2} mm");
        let mut by_bone = vec![(0.0, 0usize); names.len()];
        for (i, e) in err.iter().enumerate() {
            let b = weights.vertex(i)[0].bone as usize;
            by_bone[b].0 += e;
            by_bone[b].1 += 1;
        }
        let mut rows: Vec<(String, f64, usize)> = by_bone
            .iter()
            .enumerate()
            .filter(|(_, (_, n))| *n > 0)
            .map(|(b, (s, n))| (names[b].clone(), s / *n as f64, *n))
            .collect();
        rows.sort_by(|a, b| (b.1 * b.2 as f64).total_cmp(&(a.1 * a.2 as f64)));
        eprintln!("  by dominant bone (mean mm, vertices): {:?}", &rows[..8]);
    }
}

/// Body region of a bone of the cmu_mb rig (for the error decomposition).
fn region(bone: &str) -> &'static str {
    let b = bone.to_ascii_lowercase();
    if b.contains("finger") || b.contains("thumb") || b.ends_with("hand") {
        "hands"
    } else if b.contains("forearm") {
        "forearms"
    } else if b.ends_with("arm") {
        "upper arms"
    } else if b.contains("shoulder") || b.contains("clavicle") {
        "shoulders"
    } else if b.contains("toe") || b.ends_with("foot") {
        "feet"
    } else if b.ends_with("leg") && !b.contains("up") {
        "shins"
    } else if b.contains("upleg") {
        "thighs"
    } else if b.contains("neck") || b.contains("head") {
        "head + neck"
    } else {
        "torso"
    }
}

/// Per-region mean (mm) of per-vertex errors, by each vertex's dominant bone.
fn by_region(err: &[f64]) -> String {
    let w = world();
    let weights = w.encoding.weights();
    let names = &w.encoding.embedding().bone_names;
    let mut acc: Vec<(&str, f64, usize)> = Vec::new();
    for (i, e) in err.iter().enumerate() {
        let r = region(&names[weights.vertex(i)[0].bone as usize]);
        match acc.iter_mut().find(|a| a.0 == r) {
            Some(a) => {
                a.1 += e;
                a.2 += 1;
            }
            None => acc.push((r, *e, 1)),
        }
    }
    acc.iter()
        .map(|(r, s, n)| format!("{r} {:.1}", s / *n as f64))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Diagnostic (ignored by default): where the demo error comes from. The
/// truth's own pose (encoded) with the projected shape, the same with the
/// frozen bones at rest, the fit on dense noise-free samples of the truth,
/// the fit on the merged cloud, and the fit on the merged cloud started
/// from the truth's state.
#[test]
#[ignore]
fn decompose_demo_error() {
    let w = world();
    let model = w.model();
    let (cloud, truth) = demo_cloud();
    let o = FitOptions::distal_free();
    let ev = Evaluator::new(&model, o.components).unwrap();
    let emb = w.encoding.embedding();
    let enc = w.encoding.encode(&truth.positions).unwrap();
    let mut beta = w.pca.project_std(&enc.features).unwrap();
    beta.truncate(o.components);
    let pose = enc.pose.unwrap().pose;
    let eval = |label: &str, state: &FitState| {
        let v = ev.vertices(&ev.pose(state).unwrap());
        let v: Vec<Vec3> = v.iter().map(|p| p.as_vec3()).collect();
        let err = per_vertex_mm(&v, &truth.positions);
        let (mean, p95) = mean_p95(&err);
        eprintln!(
            "{label}: mean {mean:.2} / p95 {p95:.2} mm; {}",
            by_region(&err)
        );
    };
    let oracle = FitState {
        pose: pose.clone(),
        beta: beta.clone(),
    };
    eval("oracle (truth pose, projected β)", &oracle);
    let mut frozen = oracle.clone();
    for (j, name) in emb.bone_names.iter().enumerate() {
        if o.frozen_bones.contains(name) {
            let th = scanbooth::fit::jacobian::rotation_vector(pose.local_rotations[j]);
            eprintln!(
                "  truth local rotation of frozen {name}: {:.1}°",
                th.length().to_degrees()
            );
            frozen.pose.local_rotations[j] = DQuat::IDENTITY;
        }
    }
    eval("oracle with frozen bones at rest", &frozen);
    let mut mean_shape = oracle.clone();
    mean_shape.beta.iter_mut().for_each(|b| *b = 0.0);
    eval("oracle pose, mean shape", &mean_shape);
    let show = |label: &str, r: &FitResult| {
        report(label, r);
        let err = per_vertex_mm(&r.scan_mesh.positions, &truth.positions);
        let (mean, p95) = mean_p95(&err);
        eprintln!(
            "  {label}: mean {mean:.2} / p95 {p95:.2} mm; {}",
            by_region(&err)
        );
    };
    let dense = sample_cloud(&truth, 60_000, 0.0, 7);
    show(
        "dense noise-free truth",
        &fit_body(&model, &dense, &o).unwrap(),
    );
    show("merged cloud", &fit_body(&model, &cloud, &o).unwrap());
    let old_frozen: Vec<String> = [
        "LHipJoint",
        "RHipJoint",
        "LeftToeBase",
        "RightToeBase",
        "LeftFingerBase",
        "RightFingerBase",
        "LeftHandFinger1",
        "RightHandFinger1",
        "LThumb",
        "RThumb",
    ]
    .iter()
    .map(|s| (*s).to_string())
    .collect();
    let mut variants: Vec<(String, FitOptions)> = Vec::new();
    let mut v = o.clone();
    v.area_sampling = false;
    v.frozen_bones = old_frozen.clone();
    variants.push(("old default (by index, distal bones frozen)".into(), v));
    let mut v = o.clone();
    v.frozen_bones = old_frozen.clone();
    variants.push(("area sampling, distal bones frozen".into(), v));
    let mut v = o.clone();
    v.area_sampling = false;
    variants.push(("by index, distal bones free".into(), v));
    let mut v = o.clone();
    v.frozen_bones
        .extend(["LHipJoint".to_string(), "RHipJoint".to_string()]);
    variants.push(("new default but hip links frozen".into(), v));
    let mut v = o.clone();
    v.scan_to_model_weight = 1.0;
    variants.push(("new default, scan→model 1".into(), v));
    let mut v = o.clone();
    v.region_weights = vec![("LeftHand".into(), 0.5), ("RightHand".into(), 0.5)];
    variants.push(("new default, hands weight 0.5".into(), v));
    let mut v = o.clone();
    v.frozen_bones.clear();
    variants.push(("new default, fingers free too".into(), v));
    for (name, v) in &variants {
        show(name, &fit_body(&model, &cloud, v).unwrap());
    }
    show(
        "merged cloud from the frozen oracle",
        &scanbooth::fit::fit_body_from(&model, &cloud, &o, &frozen).unwrap(),
    );
}
