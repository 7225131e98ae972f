//! Synthetic data benchmarks (issue: body/synth): generating 100 posed
//! adults of the population (shape, height solve, 163-bone DQS pose), and
//! rendering six 640×480 depth views of one body in the default booth, with
//! and without the sensor model.
//!
//! Needs the assets (`fixtures/makehuman/fetch`). Run with
//! `cargo bench --bench synth`.
use criterion::{Criterion, criterion_group, criterion_main};
use rayon::prelude::*;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::calib::booth::booth6;
use scanbooth::synth::people::PeopleGenerator;
use scanbooth::synth::scan::{render_shot, with_floor};
use std::hint::black_box;

fn synth(c: &mut Criterion) {
    let assets = Assets::locate().unwrap_or_else(|e| panic!("{e}"));
    let people = PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed: 1,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut g = c.benchmark_group("synth");
    g.sample_size(10);
    g.bench_function("people_100_posed", |b| {
        b.iter(|| {
            let n: usize = (0..100)
                .into_par_iter()
                .map(|i| {
                    people
                        .person(i, None)
                        .map(|p| p.mesh.vertex_count())
                        .unwrap_or(0)
                })
                .sum();
            black_box(n)
        })
    });
    let person = people.person(0, None).unwrap_or_else(|e| panic!("{e}"));
    let scene = with_floor(&person.mesh, 2.0);
    let rig = booth6(640, 480);
    g.bench_function("render_six_640x480_exact", |b| {
        b.iter(|| black_box(render_shot(&scene, &rig, 1, false).map(|v| v.len())))
    });
    g.bench_function("render_six_640x480_sensor", |b| {
        b.iter(|| black_box(render_shot(&scene, &rig, 1, true).map(|v| v.len())))
    });
    g.finish();
}

criterion_group!(benches, synth);
criterion_main!(benches);
