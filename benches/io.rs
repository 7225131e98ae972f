//! I/O benchmarks: PLY meshes and clouds at booth scale (1M vertices).
//!
//! Run with `cargo bench --bench io`.
use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::io::obj::parse_obj;
use scanbooth::io::ply::{PlyEncoding, encode_cloud_ply, encode_mesh_ply, parse_ply};
use std::hint::black_box;

/// A `side` × `side` vertex grid (1 mm spacing, a gentle bump in z) with two
/// triangles per cell.
fn grid_mesh(side: usize) -> TriMesh {
    let mut positions = Vec::with_capacity(side * side);
    for row in 0..side {
        for col in 0..side {
            let (x, y) = (col as f32 * 0.001, row as f32 * 0.001);
            positions.push(Vec3::new(
                x,
                y,
                1.5 + 0.01 * (x * 7.0).sin() * (y * 5.0).cos(),
            ));
        }
    }
    let mut triangles = Vec::with_capacity(2 * (side - 1) * (side - 1));
    for row in 0..side - 1 {
        for col in 0..side - 1 {
            let i = (row * side + col) as u32;
            let s = side as u32;
            triangles.push([i, i + 1, i + s]);
            triangles.push([i + 1, i + s + 1, i + s]);
        }
    }
    TriMesh::new(positions, triangles)
}

/// A 1M-point cloud with normals, colours and camera ids (a merged scan).
fn big_cloud(mesh: &TriMesh) -> PointCloud {
    let n = mesh.positions.len();
    PointCloud {
        positions: mesh.positions.clone(),
        normals: Some(vec![Vec3::Z; n]),
        colors: Some(
            (0..n)
                .map(|i| [(i % 251) as u8, (i % 241) as u8, 7])
                .collect(),
        ),
        camera_ids: Some((0..n).map(|i| (i % 6) as u16).collect()),
    }
}

fn ply_mesh(c: &mut Criterion) {
    let mesh = grid_mesh(1000); // 1M vertices, ~2M triangles
    let bytes = encode_mesh_ply(&mesh, PlyEncoding::BinaryLittleEndian).expect("valid mesh");
    let mut g = c.benchmark_group("ply_mesh_1M_verts_2M_faces");
    g.sample_size(10);
    g.bench_function("write_binary_le", |b| {
        b.iter(|| encode_mesh_ply(black_box(&mesh), PlyEncoding::BinaryLittleEndian))
    });
    g.bench_function("read_binary_le", |b| {
        b.iter(|| parse_ply(black_box(&bytes), "bench.ply"))
    });
    g.finish();
}

fn ply_cloud(c: &mut Criterion) {
    let cloud = big_cloud(&grid_mesh(1000));
    let bytes = encode_cloud_ply(&cloud, PlyEncoding::BinaryLittleEndian).expect("valid cloud");
    let mut g = c.benchmark_group("ply_cloud_1M_points");
    g.sample_size(10);
    g.bench_function("write_binary_le", |b| {
        b.iter(|| encode_cloud_ply(black_box(&cloud), PlyEncoding::BinaryLittleEndian))
    });
    g.bench_function("read_binary_le", |b| {
        b.iter(|| parse_ply(black_box(&bytes), "bench.ply"))
    });
    g.finish();
}

/// An OBJ the size of MakeHuman's base.obj (~19k vertices, quads, groups,
/// about 1.5 MB of text).
fn obj_base_sized(c: &mut Criterion) {
    use std::fmt::Write as _;
    let side = 139; // 19321 vertices
    let mut text = String::new();
    for row in 0..side {
        for col in 0..side {
            let _ = writeln!(
                text,
                "v {:.6} {:.6} {:.6}",
                col as f32 * 0.0731,
                row as f32 * 0.1173,
                0.5
            );
        }
    }
    for row in 0..side - 1 {
        if row % 20 == 0 {
            let _ = writeln!(text, "g group{}", row / 20);
        }
        for col in 0..side - 1 {
            let i = row * side + col + 1;
            let _ = writeln!(text, "f {} {} {} {}", i, i + 1, i + side + 1, i + side);
        }
    }
    let mut g = c.benchmark_group("obj_base_sized");
    g.bench_function("parse", |b| {
        b.iter(|| parse_obj(black_box(&text), "base.obj"))
    });
    g.finish();
}

// The depth PNG benchmark is benches/depth_png.rs.

criterion_group!(benches, ply_mesh, ply_cloud, obj_base_sized);
criterion_main!(benches);
