//! Calibration by the ball: the detection of one shot's six views (the ball
//! at the booth centre, 1.1 m high, every view searched in parallel as
//! `calib target` does) and the joint solve of a whole ball session (every
//! planned position, floor gauge), on booth6 at 640×480 and 320×240 with
//! the Kinect-v1 sensor model, 20 % outlier and 30 % missing pixels, from a
//! rig perturbed by σ 1.5° and 15 mm per camera.

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use rayon::prelude::*;
use scanbooth::calib::builtin::builtin;
use scanbooth::calib::target::calibrate::calibrate_observations;
use scanbooth::calib::target::{
    CalibrateOptions, DetectOptions, PlanOptions, ViewObservation, observe_view, plan_positions,
};
use scanbooth::calib::{ExtrinsicError, Rig};
use scanbooth::geom::RigidTransform;
use scanbooth::io::depth_png::DepthImage;
use scanbooth::synth::sensor::perturb_rig;
use scanbooth::synth::target::{Corruption, held_at, render_ball};
use std::hint::black_box;

const CORRUPT: Corruption = Corruption {
    outliers: 0.2,
    missing: 0.3,
};

/// The true rig `name` and what the booth believes (seeded perturbation).
fn rigs(name: &str) -> (Rig, Rig) {
    let truth = builtin(name).expect("a built-in rig").rig();
    let mut noisy = truth.clone();
    for c in &mut noisy.cameras {
        c.sensor.extrinsic_error = Some(ExtrinsicError {
            rotation_deg: 1.5,
            translation: 0.015,
        });
    }
    let mut recorded = perturb_rig(&noisy, 7).expect("a perturbed rig");
    for (c, t) in recorded.cameras.iter_mut().zip(&truth.cameras) {
        c.sensor = t.sensor.clone();
    }
    (truth, recorded)
}

/// Every view of one shot observed with the believed rig, in parallel.
fn detect_shot(
    recorded: &Rig,
    poses: &[RigidTransform],
    images: &[DepthImage],
    radius: f64,
) -> Vec<ViewObservation> {
    recorded
        .cameras
        .par_iter()
        .zip(images.par_iter())
        .zip(poses.par_iter())
        .map(|((camera, image), pose)| {
            observe_view(
                image,
                camera,
                pose,
                recorded.floor.height,
                radius,
                &DetectOptions::default(),
            )
            .expect("a view observed")
        })
        .collect()
}

fn bench_rig(c: &mut Criterion, name: &str) {
    let (truth, recorded) = rigs(name);
    let radius = recorded.calibration_target().radius();
    let poses: Vec<RigidTransform> = recorded
        .cameras
        .iter()
        .map(|c| c.camera_to_world().expect("a rigid pose"))
        .collect();
    let centre = held_at(DVec3::new(0.0, 1.1, 0.0), radius, 0.0, 1);
    let images = render_ball(&centre, &truth, 3, true, &CORRUPT).expect("rendered");
    let seen = detect_shot(&recorded, &poses, &images, radius)
        .iter()
        .filter(|v| v.ball.is_some())
        .count();
    eprintln!("{name}: the ball at the centre seen by {seen} of 6 views");
    c.bench_function(&format!("target_detect_one_shot_six_views_{name}"), |b| {
        b.iter(|| black_box(detect_shot(&recorded, &poses, black_box(&images), radius)));
    });

    let plan = plan_positions(&recorded, radius, &PlanOptions::default());
    let views: Vec<Vec<Option<ViewObservation>>> = plan
        .positions
        .iter()
        .enumerate()
        .map(|(shot, p)| {
            let ball = held_at(p.centre, radius, 0.03, 11 ^ ((p.index as u64) << 20));
            let images =
                render_ball(&ball, &truth, 0x1000 * shot as u64, true, &CORRUPT).expect("rendered");
            detect_shot(&recorded, &poses, &images, radius)
                .into_iter()
                .map(Some)
                .collect()
        })
        .collect();
    let options = CalibrateOptions::default();
    let output = calibrate_observations("bench", "bench", &recorded, views.clone(), &options)
        .expect("a calibration");
    eprintln!(
        "{name}: {} shots, {} positions used, residual {:.3} mm, accepted {}",
        output.report.shots,
        output.report.positions,
        output.report.residual_mm,
        output.report.accepted
    );
    c.bench_function(&format!("target_solve_session_{name}"), |b| {
        b.iter(|| {
            black_box(
                calibrate_observations("bench", "bench", &recorded, views.clone(), &options)
                    .expect("a calibration"),
            )
        });
    });
}

fn bench(c: &mut Criterion) {
    bench_rig(c, "booth6");
    bench_rig(c, "booth6-320x240");
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
