//! Fit-speed experiments: fits the embedded default model to merged clouds
//! (from `scanbooth replay … --out DIR`: `DIR/merged.ply`) with several
//! option variants, interleaved so the machine's load falls on all alike,
//! and prints per variant the median fit time (ms), its breakdown and the
//! per-vertex distance of the scan-pose body to the ground truth (mm).
//!
//! ```text
//! cargo run --profile test --example fit_variants -- RUNS \
//!     MERGED.ply:TRUTH.ply [MERGED.ply:TRUTH.ply …]
//! ```
//! (`TRUTH.ply`: the session's `ground_truth/body.ply`, same topology.)
//! `fit_variants RUNS dense` fits the dense noisy cloud of held-out body 1
//! with the test model of `tests/fit.rs` instead (needs the MakeHuman
//! cache). docs/fit.md "Speed" has what it measured.
use glam::{DVec3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::body::pose::Poser;
use scanbooth::body::regressor::{FitOptions as RegressorOptions, JointRegressor};
use scanbooth::body::skeleton::Skeleton;
use scanbooth::fit::{FitModel, FitOptions, FitResult, fit_body};
use scanbooth::geom::PointCloud;
use scanbooth::geom::TriMesh;
use scanbooth::io::ply::read_ply;
use scanbooth::model::Model;
use scanbooth::model::encoding::Encoding;
use scanbooth::model::instance::SkeletonEmbedding;
use scanbooth::model::local::LocalEncoding;
use scanbooth::model::pca::{InMemorySource, Pca};
use scanbooth::replay::fit_model;
use scanbooth::synth::fixtures::FIXTURE_POPULATION_SEED;
use scanbooth::synth::people::PeopleGenerator;
use std::path::Path;

fn variants() -> Vec<(String, FitOptions)> {
    let base = FitOptions::default();
    let mut v = vec![(
        "old: etol 0, facing/1".to_string(),
        FitOptions {
            energy_tolerance: 0.0,
            facing_subsample: 1,
            ..base.clone()
        },
    )];
    for (t, p) in [
        (1e-3, 1),
        (1e-3, 3),
        (5e-4, 1),
        (5e-4, 3),
        (2e-4, 1),
        (2e-4, 3),
    ] {
        v.push((
            format!("etol {t:e} x{p}"),
            FitOptions {
                energy_tolerance: t,
                energy_patience: p,
                ..base.clone()
            },
        ));
    }
    v
}

/// The test model of tests/fit.rs and its mean pose, and the dense noisy
/// cloud of held-out body 1 (as tests/fit.rs) with its truth.
struct DenseWorld {
    encoding: LocalEncoding,
    pca: Pca,
    triangles: Vec<[u32; 3]>,
    mean_pose: Vec<glam::DQuat>,
    cloud: PointCloud,
    truth: Vec<Vec3>,
}

fn dense_world() -> DenseWorld {
    let assets = Assets::locate().expect("MakeHuman assets");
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
    let truth = PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed: FIXTURE_POPULATION_SEED,
            ..Default::default()
        },
    )
    .unwrap();
    let p = truth.person(1, None).unwrap();
    let cloud = sample_cloud(&p.mesh, 60_000, 0.001, 101);
    DenseWorld {
        encoding,
        pca,
        triangles: template.body_triangles().to_vec(),
        mean_pose,
        cloud,
        truth: p.mesh.positions,
    }
}

/// As tests/fit.rs: `count` points uniform by area on `mesh`, each moved
/// along its triangle normal by N(0, `noise` m).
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

fn per_vertex_mm(fit: &FitResult, truth: &[Vec3]) -> (f64, f64) {
    let mut d: Vec<f64> = fit
        .scan_mesh
        .positions
        .iter()
        .zip(truth)
        .map(|(p, q)| 1e3 * f64::from(p.distance(*q)))
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
    let p95 = d
        .get((0.95 * (d.len().max(1) - 1) as f64).round() as usize)
        .copied()
        .unwrap_or(f64::NAN);
    (mean, p95)
}

fn report(
    variants: &[(String, FitOptions)],
    times: &mut [Vec<f64>],
    last: &[Option<FitResult>],
    truth: &[Vec3],
) {
    for (k, (vname, _)) in variants.iter().enumerate() {
        let t = &mut times[k];
        t.sort_by(f64::total_cmp);
        let Some(r) = &last[k] else { continue };
        let (mean, p95) = per_vertex_mm(r, truth);
        let stages: Vec<String> = r
            .stages
            .iter()
            .map(|s| format!("{:?}:{}it/{:.0}ms", s.kind, s.iterations, s.time_ms))
            .collect();
        println!(
            "{vname:24} median {:7.1} ms | init {:5.1} stats {:5.1} | {} | kernels {:?} | truth mean {mean:.2} p95 {p95:.2} mm",
            t[t.len() / 2],
            r.init_ms,
            r.stats_ms,
            stages.join(" "),
            r.pose_kernel_scores
                .iter()
                .map(|(s, m)| (*s, (m * 1e5).round() / 100.0))
                .collect::<Vec<_>>(),
        );
    }
}

fn run_all(
    fm: &FitModel<'_>,
    cloud: &PointCloud,
    truth: &[Vec3],
    variants: &[(String, FitOptions)],
    runs: usize,
) {
    let mut times = vec![Vec::new(); variants.len()];
    let mut last: Vec<Option<FitResult>> = vec![None; variants.len()];
    for _ in 0..runs {
        for (k, (_, o)) in variants.iter().enumerate() {
            let r = fit_body(fm, cloud, o).expect("fit");
            times[k].push(r.total_ms);
            last[k] = Some(r);
        }
    }
    report(variants, &mut times, &last, truth);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((runs, cases)) = args.split_first() else {
        eprintln!("usage: fit_variants RUNS MERGED.ply:TRUTH.ply … | fit_variants RUNS dense");
        std::process::exit(2);
    };
    let runs: usize = runs.parse().expect("RUNS: a count");
    if cases.first().map(String::as_str) == Some("dense") {
        let DenseWorld {
            encoding,
            pca,
            triangles,
            mean_pose,
            cloud,
            truth,
        } = dense_world();
        let fm = FitModel {
            encoding: &encoding,
            pca: &pca,
            triangles: &triangles,
        };
        let variants: Vec<(String, FitOptions)> = variants()
            .into_iter()
            .map(|(n, o)| {
                (
                    n,
                    FitOptions {
                        start_rotations: Some(mean_pose.clone()),
                        ..o
                    },
                )
            })
            .collect();
        println!("== dense held-out body 1 (tests/fit.rs model)");
        run_all(&fm, &cloud, &truth, &variants, runs);
        return;
    }
    let model = Model::embedded_default().expect("embedded default model");
    let fm = fit_model(model).expect("fit model");
    let variants: Vec<(String, FitOptions)> = variants()
        .into_iter()
        .map(|(n, o)| {
            (
                n,
                FitOptions {
                    start_rotations: model.mean_pose(),
                    ..o
                },
            )
        })
        .collect();
    for c in cases {
        let (m, t) = c.split_once(':').expect("MERGED.ply:TRUTH.ply");
        let cloud = read_ply(Path::new(m)).expect("merged cloud").cloud;
        let truth = read_ply(Path::new(t)).expect("truth").cloud.positions;
        println!("== {m}");
        run_all(&fm, &cloud, &truth, &variants, runs);
    }
}
