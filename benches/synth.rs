//! Synthetic data benchmarks (body and synth): generating 100 posed
//! adults of the population (shape, height solve, 163-bone DQS pose), and
//! rendering six 640×480 depth views of one body in the default booth, with
//! and without the sensor model, and one camera's fresh noise draw per
//! frame of the simulated rig (`SensorView::frame_image`, the view prepared
//! once) at 640×480 and 320×240.
//!
//! Needs the assets (`fixtures/makehuman/fetch`). Run with
//! `cargo bench --bench synth`.
use criterion::{Criterion, criterion_group, criterion_main};
use rayon::prelude::*;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::calib::booth::booth6;
use scanbooth::synth::people::PeopleGenerator;
use scanbooth::synth::raster::render_depth;
use scanbooth::synth::scan::{render_shot, with_floor};
use scanbooth::synth::sensor::SensorView;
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
    for (w, h) in [(640, 480), (320, 240)] {
        let rig = booth6(w, h);
        let camera = &rig.cameras[1];
        let view = render_depth(&scene, camera).unwrap_or_else(|e| panic!("{e}"));
        let prepared = SensorView::new(&view, &scene, camera).unwrap_or_else(|e| panic!("{e}"));
        let mut frame = 0u64;
        g.bench_function(format!("sensor_frame_{w}x{h}"), |b| {
            b.iter(|| {
                frame += 1;
                black_box(prepared.frame_image(1, frame).data.len())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, synth);
criterion_main!(benches);
