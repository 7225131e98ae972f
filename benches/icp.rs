//! Registration benchmarks: one point-to-plane ICP iteration on two booth
//! views (5 mm voxels), the six-view merge of the 640×480 demo session (the
//! default options and the previous schedule: every stage at 6000 points,
//! no outlier removal), and back-projection + grid normals of one 640×480
//! frame.

use criterion::{Criterion, criterion_group, criterion_main};
use scanbooth::depth::{ProcessOptions, backproject, estimate_grid_normals, process_view};
use scanbooth::geom::{PointCloud, RigidTransform};
use scanbooth::io::session::Session;
use scanbooth::register::{IcpTarget, Kernel, MultiviewOptions, PointToPlane, merge_session};
use std::hint::black_box;
use std::path::PathBuf;

fn demo() -> Session {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo");
    Session::open(&dir).expect("the committed demo session")
}

fn views(session: &Session) -> Vec<PointCloud> {
    let rig = &session.manifest().rig;
    rig.cameras
        .iter()
        .map(|cam| {
            let image = session.frame(0, cam.id).expect("demo frame");
            process_view(
                &image,
                cam,
                &rig.volume,
                &rig.floor,
                &ProcessOptions::default(),
            )
            .expect("demo view")
            .points_world
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let session = demo();
    let clouds = views(&session);
    let (source, target) = (&clouds[1], &clouds[0]);
    eprintln!(
        "ICP pair: {} source, {} target points",
        source.len(),
        target.len()
    );
    let prepared = IcpTarget::new(target, "target").expect("target with normals");
    let p2p = PointToPlane {
        positions: &source.positions,
        normals: source.normals.as_deref(),
        stride: 1,
    };
    c.bench_function("icp_iteration_two_booth_views", |b| {
        b.iter(|| {
            let eq = p2p.equations(
                &prepared,
                &RigidTransform::IDENTITY,
                &RigidTransform::IDENTITY,
                0.05,
                None,
                &Kernel::L2,
            );
            black_box(eq.solve())
        })
    });
    let tree = scanbooth::geom::KdTree::build(&target.positions);
    c.bench_function("kdtree_nearest_sequential_pair", |b| {
        b.iter(|| {
            black_box(
                source
                    .positions
                    .iter()
                    .filter_map(|&q| tree.nearest(q))
                    .count(),
            )
        })
    });
    let mut group = c.benchmark_group("merge");
    group.sample_size(10);
    group.bench_function("six_view_merge_demo_640", |b| {
        b.iter(|| {
            black_box(
                merge_session(
                    &session,
                    0,
                    &ProcessOptions::default(),
                    &MultiviewOptions::default(),
                    0,
                )
                .expect("merge"),
            )
        })
    });
    // The schedule before the per-stage point budgets and the outlier
    // removal (6000 points per view in every stage), for a ratio measured
    // in the same run.
    let previous = MultiviewOptions {
        stage_points: Vec::new(),
        outlier_min_neighbours: 0,
        outlier_plane_sigma: 0.0,
        ..MultiviewOptions::default()
    };
    group.bench_function("six_view_merge_demo_640_previous_schedule", |b| {
        b.iter(|| {
            black_box(
                merge_session(&session, 0, &ProcessOptions::default(), &previous, 0)
                    .expect("merge"),
            )
        })
    });
    group.finish();
    let rig = &session.manifest().rig;
    let image = session.frame(0, 0).expect("demo frame");
    c.bench_function("backproject_normals_640", |b| {
        b.iter(|| {
            let mut view = backproject(&image, &rig.cameras[0]).expect("backproject");
            black_box(estimate_grid_normals(&mut view))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
