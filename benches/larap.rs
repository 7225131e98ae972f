//! LARAP benchmarks: one whole registration of the 13,380-vertex
//! template to a 200k-point noisy surface sample of another person, and the
//! parts of one outer iteration (nearest neighbours, numeric factorisation,
//! local step, global step), and the articulated initialisation.
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).
//! Run with `cargo bench --bench larap`.
use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DMat3, Vec3};
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{PopulationOptions, make_person, population_detail_modifiers};
use scanbooth::body::pose::Poser;
use scanbooth::body::shape::Shaper;
use scanbooth::geom::KdTree;
use scanbooth::register::articulated::{ArticulatedIcp, ArticulatedOptions};
use scanbooth::register::larap::batch::{BodyRegistrar, StartMethod, registration_options};
use scanbooth::register::larap::eval::sample_surface;
use scanbooth::register::larap::{Constraint, LarapOptions, LarapSolver, LarapSystem, Lattice};
use std::hint::black_box;
use std::time::Duration;

fn bench_larap(c: &mut Criterion) {
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    let shaper = Shaper::new(&assets).unwrap();
    let template = shaper.template().base_body_mesh();
    let min_y = template
        .positions
        .iter()
        .map(|p| p.y)
        .fold(f32::INFINITY, f32::min);
    let init: Vec<Vec3> = template
        .positions
        .iter()
        .map(|p| *p - Vec3::Y * min_y)
        .collect();
    let details = population_detail_modifiers(shaper.detail_names());
    let options = PopulationOptions {
        seed: 2026,
        ..Default::default()
    };
    let person = make_person(&shaper, &options, 1, &details).unwrap();
    let mut full = shaper.shape(&person.shape).unwrap();
    shaper.template().ground(&mut full).unwrap();
    let truth = shaper.template().body_mesh(&full).unwrap();
    let sample = sample_surface(&truth, 200_000, 0.0015, 11);

    let mut solver = LarapSolver::new(&template, LarapOptions::default()).unwrap();
    let r = solver.register(&sample.cloud, Some(&init), &[]).unwrap();
    let (nn, solve, rot) = r.iterations.iter().fold((0.0, 0.0, 0.0), |a, it| {
        (
            a.0 + it.nn_time.as_secs_f64(),
            a.1 + it.solve_time.as_secs_f64(),
            a.2 + it.rotation_time.as_secs_f64(),
        )
    });
    eprintln!(
        "one registration: {} iterations, NN {:.0} ms, factor+solve {:.0} ms, rotations {:.0} ms",
        r.iterations.len(),
        nn * 1e3,
        solve * 1e3,
        rot * 1e3
    );
    let mut g = c.benchmark_group("larap");
    g.sample_size(10).measurement_time(Duration::from_secs(15));
    g.bench_function("register 13380 v vs 200k points", |b| {
        b.iter(|| {
            solver
                .register(black_box(&sample.cloud), Some(&init), &[])
                .unwrap()
        })
    });

    // The articulated start (DESIGN §5) on the same target.
    let poser = Poser::load(&assets, shaper.template(), "cmu_mb").unwrap();
    let skeleton = poser
        .skeleton(shaper.template(), shaper.template().full_positions())
        .unwrap();
    let articulated = ArticulatedIcp::new(
        &template.positions,
        &template.vertex_normals(),
        &skeleton,
        poser.weights(),
        ArticulatedOptions::default(),
    )
    .unwrap();
    g.bench_function("articulated_init", |b| {
        b.iter(|| articulated.align(black_box(&sample.cloud), None).unwrap())
    });
    // The whole pipeline of `scanbooth register`: articulated start, then
    // LARAP with registration_options() (reverse pairs), solver reused.
    let assets_registrar = BodyRegistrar::from_assets(&assets, registration_options()).unwrap();
    let mut pipeline_solver = assets_registrar.solver().unwrap();
    g.bench_function("full_registration", |b| {
        b.iter(|| {
            assets_registrar
                .register(
                    &mut pipeline_solver,
                    black_box(&sample.cloud),
                    StartMethod::Articulated,
                    &[],
                    "bench",
                )
                .unwrap()
        })
    });

    // The parts of one outer iteration.
    let tree = KdTree::build(&sample.cloud.positions);
    g.bench_function("nearest 13380 of 200k", |b| {
        b.iter(|| tree.nearest_batch(black_box(&init)))
    });
    let lattice = Lattice::build(&template, &LarapOptions::default().lattice).unwrap();
    let mut system = LarapSystem::new(lattice).unwrap();
    let nv = template.positions.len();
    let weights = vec![1.0; nv];
    g.bench_function("numeric factorisation", |b| {
        b.iter(|| system.factor(black_box(1.0), &weights).unwrap())
    });
    system.factor(1.0, &weights).unwrap();
    let constraints: Vec<Constraint> = init
        .iter()
        .enumerate()
        .map(|(v, p)| Constraint {
            vertex: v as u32,
            target: p.as_dvec3(),
            weight: 1.0,
        })
        .collect();
    let rhs = system.constraint_rhs(&constraints).unwrap();
    let nodes = system.lattice().nodes.clone();
    g.bench_function("local step (rotations)", |b| {
        b.iter(|| system.fit_rotations(black_box(&nodes)).unwrap())
    });
    let rotations = vec![DMat3::IDENTITY; nodes.len()];
    g.bench_function("global step (3-RHS solve)", |b| {
        b.iter(|| system.solve(1.0, black_box(&rotations), &rhs).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench_larap);
criterion_main!(benches);
