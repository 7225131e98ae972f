//! Criterion benchmark: the fit outputs (docs/outputs.md).
//!
//! - `outputs/body_glb`: the skinned GLB of the MakeHuman template body
//!   (13 380 vertices, `cmu_mb` rig, 31 joints) encoded to bytes;
//! - `outputs/preview_1200x700`: the three-view preview of that body with a
//!   scan of every vertex pushed 4 mm outwards (13 380 points coloured by
//!   their distance to the surface).
//!
//! Needs the MakeHuman assets (`fixtures/makehuman/fetch`).

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::body::assets::Assets;
use scanbooth::body::pose::Poser;
use scanbooth::body::template::Template;
use scanbooth::geom::PointCloud;
use scanbooth::io::gltf::{GltfBone, SkinnedMesh, to_glb_bytes};
use scanbooth::render::{PreviewOptions, render_preview};

fn bench(c: &mut Criterion) {
    let assets = Assets::locate().expect("MakeHuman assets missing: run fixtures/makehuman/fetch");
    let template = Template::load(&assets).expect("template");
    let poser = Poser::load(&assets, &template, "cmu_mb").expect("cmu_mb rig");
    let skeleton = poser
        .skeleton(&template, template.full_positions())
        .expect("skeleton");
    let mesh = template.base_body_mesh();
    let skinned = SkinnedMesh::new(&mesh, GltfBone::from_skeleton(&skeleton), poser.weights())
        .expect("skinned mesh");
    let normals = mesh.vertex_normals();
    let scan = PointCloud::from_positions(
        mesh.positions
            .iter()
            .zip(&normals)
            .map(|(&p, &n)| p + 0.004 * n)
            .collect(),
    );
    let options = PreviewOptions::default();

    let mut group = c.benchmark_group("outputs");
    group.measurement_time(Duration::from_secs(5));
    group.sample_size(20);
    group.bench_function("body_glb", |b| {
        b.iter(|| to_glb_bytes(black_box(&skinned)).expect("glb"))
    });
    group.bench_function("preview_1200x700", |b| {
        b.iter(|| {
            render_preview(black_box(&mesh), Some(black_box(&scan)), &options).expect("preview")
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
