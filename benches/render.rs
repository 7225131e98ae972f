//! Criterion benchmark: the synthetic booth (DESIGN.md §4.3).
//!
//! - `render/six_views_640x480`: z-buffer rendering of a person-sized closed
//!   mesh (capsule torso from icosphere subdivision 5 + head icosphere
//!   subdivision 4 + a 1.3 m floor square: 25 602 triangles) for the six
//!   cameras of `booth6(640, 480)`, in parallel over cameras;
//! - `render/six_views_640x480_with_sensor`: the same plus the Kinect v1
//!   sensor model of every camera (`simulate_rig`);
//! - `render/backproject_640x480`: back-projection of one simulated frame.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use scanbooth::calib::booth::booth6;
use scanbooth::depth::backproject;
use scanbooth::geom::TriMesh;
use scanbooth::synth::raster::meshes::{capsule, icosphere};
use scanbooth::synth::raster::{render_depth, render_rig};
use scanbooth::synth::sensor::simulate_rig;

/// A standing-person proxy: torso-and-legs capsule, head, floor square.
fn person_mesh() -> TriMesh {
    let mut mesh = capsule(
        Vec3::new(0.0, 0.16, 0.0),
        Vec3::new(0.0, 1.30, 0.0),
        0.16,
        5,
    );
    let parts = [
        icosphere(Vec3::new(0.0, 1.60, 0.0), 0.11, 4),
        TriMesh::new(
            vec![
                Vec3::new(-0.65, 0.0, -0.65),
                Vec3::new(-0.65, 0.0, 0.65),
                Vec3::new(0.65, 0.0, 0.65),
                Vec3::new(0.65, 0.0, -0.65),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        ),
    ];
    for part in parts {
        let offset = mesh.positions.len() as u32;
        mesh.positions.extend_from_slice(&part.positions);
        mesh.triangles
            .extend(part.triangles.iter().map(|t| t.map(|i| i + offset)));
    }
    mesh
}

fn bench_render(c: &mut Criterion) {
    let rig = booth6(640, 480);
    let mesh = person_mesh();
    assert_eq!(mesh.triangles.len(), 25_602);
    let mut group = c.benchmark_group("render");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    group.bench_function("six_views_640x480", |b| {
        b.iter(|| render_rig(black_box(&mesh), black_box(&rig)).unwrap())
    });
    group.bench_function("six_views_640x480_with_sensor", |b| {
        b.iter(|| simulate_rig(black_box(&mesh), black_box(&rig), 7).unwrap())
    });
    let camera = &rig.cameras[1];
    let frame = render_depth(&mesh, camera).unwrap().to_depth_image(camera);
    group.bench_function("backproject_640x480", |b| {
        b.iter(|| backproject(black_box(&frame), black_box(camera)).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
