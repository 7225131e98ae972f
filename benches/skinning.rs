//! Skinning benchmarks: forward kinematics + LBS and FK + DQS of the
//! 13380-vertex MakeHuman body, for the 31-bone `cmu_mb` and the 163-bone
//! `default` rig, in a seeded random pose.
//!
//! Needs the MakeHuman cache (`fixtures/makehuman/fetch`).
//! Run with `cargo bench --bench skinning`.
use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DQuat, DVec3, Vec3};
use rand::{RngExt, SeedableRng};
use scanbooth::body::rig::RigFile;
use scanbooth::body::skeleton::{Pose, Skeleton};
use scanbooth::body::skinning::{dqs, lbs};
use scanbooth::body::weights::SkinWeights;
use scanbooth::io::obj::read_obj;
use std::hint::black_box;
use std::path::PathBuf;

fn cache_dir() -> PathBuf {
    let dir = std::env::var_os("SCANBOOTH_MAKEHUMAN_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/makehuman/cache")
        });
    assert!(
        dir.join("3dobjs/base.obj").is_file(),
        "MakeHuman assets missing in {}: run `fixtures/makehuman/fetch` first",
        dir.display()
    );
    dir
}

fn bench_skinning(c: &mut Criterion) {
    let dir = cache_dir();
    let obj = read_obj(&dir.join("3dobjs/base.obj")).unwrap();
    let positions: Vec<Vec3> = obj.positions.iter().map(|p| *p * 0.1).collect();
    let body = obj.group("body").unwrap().vertices.clone();
    let rest: Vec<Vec3> = body.iter().map(|&i| positions[i as usize]).collect();
    let map = SkinWeights::full_to_body_map(positions.len(), &body).unwrap();
    for rig_name in ["cmu_mb", "default"] {
        let rig = RigFile::load(&dir.join(format!("rigs/standard/rig.{rig_name}.json"))).unwrap();
        let sk = Skeleton::from_rig(&rig, &positions, |n| {
            obj.group(n).map(|g| g.vertices.as_slice())
        })
        .unwrap();
        let weights = SkinWeights::load(
            &dir.join(format!("rigs/standard/weights.{rig_name}.json")),
            &map,
            &sk.bone_names(),
        )
        .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut pose = Pose::rest(sk.len());
        for q in &mut pose.local_rotations {
            let axis = DVec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            *q = DQuat::from_axis_angle(axis.normalize(), rng.random_range(-0.5..0.5));
        }
        let n = sk.len();
        c.bench_function(&format!("fk_only_{rig_name}_{n}"), |b| {
            b.iter(|| black_box(sk.pose_transforms(black_box(&pose)).unwrap()))
        });
        c.bench_function(&format!("fk_lbs_{rig_name}_{n}_13380v"), |b| {
            b.iter(|| {
                let g = sk.pose_transforms(black_box(&pose)).unwrap();
                black_box(lbs(&rest, &weights, &g).unwrap())
            })
        });
        c.bench_function(&format!("fk_dqs_{rig_name}_{n}_13380v"), |b| {
            b.iter(|| {
                let g = sk.pose_transforms(black_box(&pose)).unwrap();
                black_box(dqs(&rest, &weights, &g).unwrap())
            })
        });
    }
}

criterion_group!(benches, bench_skinning);
criterion_main!(benches);
