//! Multi-view merge accuracy: the committed booth sessions
//! (rendered through the TRUE booth6 rig with the Kinect-v1 sensor model)
//! merged from a rig whose every camera is perturbed by up to 3° and 3 cm,
//! against the true rig; with outliers and missing pixels; and on real data
//! (slambook2's five views).

mod common;

use glam::{DVec3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::calib::{Camera, Rig};
use scanbooth::depth::{ProcessOptions, process_view};
use scanbooth::geom::RigidTransform;
use scanbooth::io::depth_png::{DepthImage, read_depth_png};
use scanbooth::io::session::Session;
use scanbooth::register::{
    Kernel, MultiviewOptions, Stage, Termination, View, merge_shot, refine_views,
};
use std::path::PathBuf;

/// What the merge reaches at 640×480 from perturbation seed 11 (worst
/// camera): measured 0.075° / 1.53 mm with camera 0 fixed and 0.059° /
/// 1.49 mm with camera 3 (denoised symmetric point-to-plane after radius +
/// plane outlier removal), so the pose bar (0.2°, 2 mm) is asserted for
/// the camera centre and a tighter guard for the rotation **at this seed**.
/// Other perturbations of the same session land at 1.5-3.3 mm (the
/// world-frame voxel grid's phase changes the point set;
/// `clean_demo_from_other_perturbations_guard` and docs/registration.md,
/// "Grid normals across holes"): the bar is not met in general.
const GUARD_ROTATION_DEG: f64 = 0.1;
const GUARD_TRANSLATION_MM: f64 = 2.0;

fn session(name: &str) -> (Session, Rig) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/sessions")
        .join(name);
    let session = Session::open(&dir).unwrap();
    let truth_file = dir.join("ground_truth/rig.json");
    let truth = if truth_file.is_file() {
        Rig::load(&truth_file).unwrap()
    } else {
        session.manifest().rig.clone()
    };
    (session, truth)
}

fn images(session: &Session, rig: &Rig) -> Vec<DepthImage> {
    rig.cameras
        .iter()
        .map(|c| session.frame(0, c.id).unwrap())
        .collect()
}

/// Every camera's pose moved by a rotation about its centre by an angle
/// uniform in [max/2, max] about a uniform axis, then by a translation of
/// length uniform in [max/2, max] in a uniform direction (seeded).
fn perturb(rig: &Rig, seed: u64, max_deg: f64, max_m: f64) -> Rig {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = |rng: &mut ChaCha8Rng| loop {
        let v = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if (0.1..=1.0).contains(&v.length()) {
            return v.normalize();
        }
    };
    let mut out = rig.clone();
    for cam in &mut out.cameras {
        let pose = cam.camera_to_world().unwrap();
        let axis = unit(&mut rng);
        let angle = rng.random_range(0.5..1.0) * max_deg.to_radians();
        let dir = unit(&mut rng);
        let shift = dir * rng.random_range(0.5..1.0) * max_m;
        let rotated = pose.compose(&RigidTransform::from_axis_angle(axis, angle, DVec3::ZERO));
        let moved = RigidTransform::new(rotated.rotation, rotated.translation + shift);
        cam.camera_to_world = moved.to_rows();
    }
    out
}

/// Per camera (rotation deg, centre distance mm) of the corrected poses vs
/// the truth, after aligning the corrected rig to the truth by the fixed
/// camera (the merge fixes the gauge with it).
/// Every camera's camera-to-world pose of `rig`.
fn poses_of(rig: &Rig) -> Vec<RigidTransform> {
    rig.cameras
        .iter()
        .map(|c| c.camera_to_world().unwrap())
        .collect()
}

fn pose_errors(corrected: &[RigidTransform], truth: &Rig, fixed_index: usize) -> Vec<(f64, f64)> {
    let true_poses = poses_of(truth);
    let align = true_poses[fixed_index].compose(&corrected[fixed_index].inverse());
    corrected
        .iter()
        .zip(&true_poses)
        .map(|(c, t)| {
            let (angle, dist) = t.difference(&align.compose(c));
            (angle.to_degrees(), dist * 1000.0)
        })
        .collect()
}

/// Prints per camera the corrected centre minus the true one (mm) in the
/// true camera's frame (x right, y down, z along the view), after aligning
/// by the fixed camera.
fn print_offsets(corrected: &[RigidTransform], truth: &Rig, fixed_index: usize) {
    let true_poses = poses_of(truth);
    let align = true_poses[fixed_index].compose(&corrected[fixed_index].inverse());
    for (k, (c, t)) in corrected.iter().zip(&true_poses).enumerate() {
        let d = align.compose(c).translation - t.translation;
        let local = t.rotation.transpose() * d * 1e3;
        eprintln!(
            "  camera {k}: centre offset in its frame {:+.2} {:+.2} {:+.2} mm",
            local.x, local.y, local.z
        );
    }
}

/// Experiment (`MERGE_FLOORSNAP=1`): each corrected pose moved by the
/// smallest rigid motion (a rotation about the camera centre, then a shift
/// along the floor normal) that puts the floor its own view found onto the
/// floor camera 0's view found (the corrected rig keeps the fixed camera's
/// recorded gauge, so the rig's `y = height` is not the target): the floor
/// decides each camera's height and tilt relative to camera 0, the merge the
/// rest.
fn floor_snapped(
    corrected: &[RigidTransform],
    recorded: &Rig,
    images: &[DepthImage],
    process: &ProcessOptions,
) -> Vec<RigidTransform> {
    // Per camera its floor in the corrected world: (normal, a point).
    let floors: Vec<Option<(DVec3, DVec3)>> = corrected
        .iter()
        .zip(&recorded.cameras)
        .zip(images)
        .map(|((pose, cam), image)| {
            let pv = process_view(image, cam, &recorded.volume, &recorded.floor, process).unwrap();
            let fit = pv.floor?;
            let inv = cam.camera_to_world().unwrap().inverse();
            let (n, q) = (fit.plane.normal, fit.plane.normal * fit.plane.offset);
            let (n_c, q_c) = (inv.rotation * n, inv.apply_point_f64(q));
            Some((pose.rotation * n_c, pose.apply_point_f64(q_c)))
        })
        .collect();
    let Some((n0, q0)) = floors[0] else {
        return corrected.to_vec();
    };
    corrected
        .iter()
        .zip(&floors)
        .map(|(pose, floor)| {
            let Some((n, q)) = *floor else {
                return *pose;
            };
            let c = pose.translation;
            let axis = n.cross(n0);
            let snap = if axis.length() > 1e-12 {
                let r = glam::DMat3::from_axis_angle(
                    axis.normalize(),
                    n.dot(n0).clamp(-1.0, 1.0).acos(),
                );
                RigidTransform::new(r, c - r * c)
            } else {
                RigidTransform::new(glam::DMat3::IDENTITY, DVec3::ZERO)
            };
            let shift = n0 * n0.dot(q0 - snap.apply_point_f64(q));
            let moved = snap.compose(pose);
            RigidTransform::new(moved.rotation, moved.translation + shift)
        })
        .collect()
}

fn worst(errors: &[(f64, f64)]) -> (f64, f64) {
    errors
        .iter()
        .fold((0.0f64, 0.0f64), |a, e| (a.0.max(e.0), a.1.max(e.1)))
}

fn views(rig: &Rig, images: &[DepthImage], process: &ProcessOptions) -> Vec<View> {
    rig.cameras
        .iter()
        .zip(images)
        .map(|(cam, image)| View {
            camera: cam.id,
            camera_to_world: cam.camera_to_world().unwrap(),
            points_world: {
                let pv = process_view(image, cam, &rig.volume, &rig.floor, process).unwrap();
                if std::env::var("MERGE_STATS").is_ok() {
                    eprintln!("STATS cam {}: {:?}", cam.id, pv.stats);
                    if let Some(f) = &pv.floor {
                        // The floor found, in this rig's world frame: tilt
                        // from +Y and height at the camera's foot point.
                        let c = cam.camera_to_world().unwrap().translation;
                        let foot = DVec3::new(c.x, 0.0, c.z);
                        let h = -f.plane.distance(foot) / f.plane.normal.y;
                        eprintln!(
                            "FLOOR cam {}: tilt {:.4}°, height below the camera {:+.2} mm, {} inliers",
                            cam.id,
                            f.plane.tilt_deg(),
                            -h * 1e3,
                            f.inliers
                        );
                    }
                }
                let mut cloud = pv.points_world;
                if let Ok(size) = std::env::var("MERGE_CAMVOXEL") {
                    // Voxels in the camera frame (process.voxel_size 0).
                    let pose = cam.camera_to_world().unwrap();
                    cloud.transform(&pose.inverse());
                    let grid = scanbooth::depth::VoxelGrid::new(size.parse().unwrap()).unwrap();
                    cloud = grid.downsample(&cloud);
                    cloud.transform(&pose);
                }
                cloud
            },
            noise: Some(scanbooth::register::gicp::DepthNoise::of_camera(cam)),
        })
        .collect()
}

#[test]
fn demo_640_merge_recovers_every_pose_whichever_camera_is_fixed() {
    let (session, truth) = session("demo");
    let imgs = images(&session, &truth);
    let recorded = perturb(&truth, 11, 3.0, 0.03);
    let before = pose_errors(&poses_of(&recorded), &truth, 0);
    eprintln!("perturbed (relative to camera 0): {before:.2?}");
    let options = MultiviewOptions::default();
    let process = ProcessOptions::default();
    let mut corrected_by_fixed = Vec::new();
    for fixed in [0u16, 3] {
        let out = merge_shot(&recorded, &imgs, &process, &options, fixed).unwrap();
        let poses = poses_of(&out.rig);
        let errors = pose_errors(&poses, &truth, fixed as usize);
        let (deg, mm) = worst(&errors);
        eprintln!(
            "640x480 fixed {fixed}: {} iterations, {:?}, before {:?}, after {:?}\n  errors {errors:.3?}\n  worst {deg:.4}° {mm:.3} mm",
            out.report.iterations, out.report.termination, out.report.before, out.report.after
        );
        assert!(
            deg < GUARD_ROTATION_DEG && mm < GUARD_TRANSLATION_MM,
            "{deg}° {mm} mm"
        );
        assert!(out.report.after.inlier_rmse_mm < out.report.before.inlier_rmse_mm);
        assert!(out.report.after.fitness > out.report.before.fitness);
        assert_eq!(out.cloud.len(), out.report.merged_points);
        let ids = out.cloud.camera_ids.as_ref().unwrap();
        assert!((0..6u16).all(|c| ids.contains(&c)));
        let fixed_report = &out.report.cameras[fixed as usize];
        assert!(fixed_report.fixed && fixed_report.correction_mm == 0.0);
        assert!(out.report.cameras.iter().all(|c| c.overlap_fraction > 0.05));
        // The JSON report round-trips.
        let json = serde_json::to_string(&out.report).unwrap();
        let back: scanbooth::register::MergeReport = serde_json::from_str(&json).unwrap();
        assert_eq!(back.iterations, out.report.iterations);
        assert_eq!(back.termination, out.report.termination);
        for (b, o) in back.cameras.iter().zip(&out.report.cameras) {
            assert_eq!((b.camera, b.fixed, b.points), (o.camera, o.fixed, o.points));
            for (rb, ro) in b.camera_to_world.iter().zip(&o.camera_to_world) {
                for (x, y) in rb.iter().zip(ro) {
                    assert!((x - y).abs() < 1e-12);
                }
            }
        }
        corrected_by_fixed.push(poses);
    }
    // The same rig up to the gauge: express both in camera 0's frame.
    let rel = |poses: &[RigidTransform]| -> Vec<RigidTransform> {
        let inv0 = poses[0].inverse();
        poses.iter().map(|p| inv0.compose(p)).collect()
    };
    let (a, b) = (rel(&corrected_by_fixed[0]), rel(&corrected_by_fixed[1]));
    for (pa, pb) in a.iter().zip(&b) {
        let (angle, dist) = pa.difference(pb);
        eprintln!(
            "fixed 0 vs fixed 3: {:.4}° {:.3} mm",
            angle.to_degrees(),
            dist * 1e3
        );
        assert!(angle.to_degrees() < 0.02 && dist < 0.5e-3);
    }
}

/// Guard, not the bar: the clean demo merged from three more perturbations
/// (seeds 13, 23, 31; camera 0 fixed). Measured 3.28 / 2.37 / 2.09 mm worst
/// camera centre (mean 2.58), rotations 0.07-0.10°: the bar's 2 mm is met at
/// seed 11 (the test above) and 31-like seeds, not at 13 or 23.
#[test]
fn clean_demo_from_other_perturbations_guard() {
    let (session, truth) = session("demo");
    let imgs = images(&session, &truth);
    let mut centres = Vec::new();
    for seed in [13u64, 23, 31] {
        let recorded = perturb(&truth, seed, 3.0, 0.03);
        let out = merge_shot(
            &recorded,
            &imgs,
            &ProcessOptions::default(),
            &MultiviewOptions::default(),
            0,
        )
        .unwrap();
        let poses = poses_of(&out.rig);
        let (deg, mm) = worst(&pose_errors(&poses, &truth, 0));
        eprintln!("clean demo, perturbation {seed}: worst {deg:.4}° {mm:.3} mm");
        assert!(deg < 0.12 && mm < 3.6, "seed {seed}: {deg}° {mm} mm");
        centres.push(mm);
    }
    let mean = centres.iter().sum::<f64>() / centres.len() as f64;
    assert!(mean < 2.9, "mean worst centre {mean} mm");
}

#[test]
fn lowres_320_merge_accuracy() {
    let (session, truth) = session("lowres-320");
    let imgs = images(&session, &truth);
    let recorded = perturb(&truth, 12, 3.0, 0.03);
    let out = merge_shot(
        &recorded,
        &imgs,
        &ProcessOptions::default(),
        &MultiviewOptions::default(),
        0,
    )
    .unwrap();
    let poses = poses_of(&out.rig);
    let errors = pose_errors(&poses, &truth, 0);
    let (deg, mm) = worst(&errors);
    eprintln!(
        "320x240: {} iterations {:?}; errors {errors:.3?}; worst {deg:.4}° {mm:.3} mm",
        out.report.iterations, out.report.termination
    );
    // Guard: what 320×240 reaches (4× fewer points, coarser depth;
    // measured 0.363° / 13.9 mm, 0.345° / 13.4 mm before the outlier
    // removal, 0.53° / 19.7 mm before the denoised surface):
    // docs/registration.md.
    assert!(deg < 0.45 && mm < 17.0, "{deg}° {mm} mm");
}

#[test]
fn outliers_and_missing_pixels_stay_within_the_bound() {
    let (session, truth) = session("demo");
    let mut imgs = images(&session, &truth);
    let recorded = perturb(&truth, 13, 3.0, 0.03);
    // 30 % of the pixels missing.
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    for img in &mut imgs {
        for d in &mut img.data {
            if rng.random_range(0.0..1.0) < 0.3 {
                *d = 0;
            }
        }
    }
    let mut vs = views(&recorded, &imgs, &ProcessOptions::default());
    // 20 % outlier points (uniform in the view's box, random normals).
    for v in &mut vs {
        let cloud = &mut v.points_world;
        let b = cloud.bounds().unwrap();
        let count = cloud.len() / 5;
        let normals = cloud.normals.as_mut().unwrap();
        for _ in 0..count {
            let p = Vec3::new(
                rng.random_range(b.min.x..b.max.x),
                rng.random_range(b.min.y..b.max.y),
                rng.random_range(b.min.z..b.max.z),
            );
            let n = Vec3::new(
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            )
            .normalize_or(Vec3::Y);
            cloud.positions.push(p);
            normals.push(n);
        }
        cloud.camera_ids = None;
    }
    let result = refine_views(&vs, 0, &MultiviewOptions::default()).unwrap();
    let errors = pose_errors(&result.camera_to_world, &truth, 0);
    let (deg, mm) = worst(&errors);
    eprintln!(
        "outliers + missing: {} iterations {:?}; errors {errors:.3?}; worst {deg:.4}° {mm:.3} mm",
        result.iterations, result.termination
    );
    // Guard: measured 0.121° and 2.67 mm with the outlier removal (was
    // 0.160° / 5.37 mm without it, 0.27° / 10.4 mm before the denoised
    // surface); the 640×480 bar (0.2°, 2 mm) applies here too:
    // the rotation meets it, the camera centre misses it by 0.7 mm. Other
    // seeds (perturbation:corruption 13:24, 23:25, 31:32) give 3.07, 4.02
    // and 4.58 mm, and the same perturbation without any corruption
    // 3.28 mm: this guard holds for these seeds only (docs/registration.md,
    // "Grid normals across holes").
    assert!(deg < 0.2 && mm < 3.2, "{deg}° {mm} mm");
}

/// One slambook2 camera (intrinsics.json; the pose line tx ty tz qx qy qz qw,
/// camera to world).
fn slambook_camera(id: u16, pose_line: &str) -> Camera {
    let v: Vec<f64> = pose_line
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    let q = glam::DQuat::from_xyzw(v[3], v[4], v[5], v[6]).normalize();
    let pose = RigidTransform::new(glam::DMat3::from_quat(q), DVec3::new(v[0], v[1], v[2]));
    let mut cam = scanbooth::calib::booth::booth6(640, 480).cameras[0].clone();
    cam.id = id;
    cam.fx = 518.0;
    cam.fy = 519.0;
    cam.cx = 325.5;
    cam.cy = 253.5;
    cam.depth_min = 0.3;
    cam.depth_max = 7.0;
    cam.camera_to_world = pose.to_rows();
    cam
}

#[test]
fn slambook_five_real_views_align_better_after_the_merge() {
    let poses = std::fs::read_to_string(common::realdata("slambook-5view/pose.txt")).unwrap();
    let process = ProcessOptions {
        voxel_size: 0.02,
        floor: false,
        crop_to_volume: false,
        ..Default::default()
    };
    let mut vs = Vec::new();
    for (k, line) in poses.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        let cam = slambook_camera(k as u16, line);
        let image = read_depth_png(&common::realdata(&format!(
            "slambook-5view/depth{}.png",
            k + 1
        )))
        .unwrap();
        let rig = scanbooth::calib::booth::booth6(640, 480);
        let view = process_view(&image, &cam, &rig.volume, &rig.floor, &process).unwrap();
        vs.push(View {
            camera: cam.id,
            camera_to_world: cam.camera_to_world().unwrap(),
            points_world: view.points_world,
            noise: None,
        });
    }
    assert_eq!(vs.len(), 5);
    let stage = |d: f64, k: f64| Stage {
        max_correspondence_distance: d,
        max_iterations: 20,
        kernel: Kernel::Huber { k },
    };
    let options = MultiviewOptions {
        stages: vec![stage(0.1, 0.05), stage(0.05, 0.02)],
        stage_points: Vec::new(),
        // 2 cm voxels: a clean surface has fewer than the default's 8
        // points within 2.5 cm (that count is set for 5 mm voxels).
        outlier_min_neighbours: 0,
        outlier_plane_sigma: 0.0,
        ..Default::default()
    };
    let result = refine_views(&vs, 0, &options).unwrap();
    let (b, a) = (result.before, result.after);
    eprintln!(
        "slambook: {} points, {} iterations {:?}\n  before: fitness {:.4}, RMSE {:.2} mm\n  after:  fitness {:.4}, RMSE {:.2} mm\n  {:#?}",
        result.merged.len(),
        result.iterations,
        result.termination,
        b.fitness,
        b.inlier_rmse_mm,
        a.fitness,
        a.inlier_rmse_mm,
        result.cameras
    );
    assert_ne!(result.termination, Termination::Degenerate);
    assert!(a.inlier_rmse_mm < b.inlier_rmse_mm, "{a:?} vs {b:?}");
    assert!(a.fitness >= b.fitness, "{a:?} vs {b:?}");
}

#[test]
fn bad_merge_inputs_are_errors() {
    let (session, truth) = session("tiny");
    let imgs = images(&session, &truth);
    let process = ProcessOptions::default();
    let options = MultiviewOptions::default();
    let e = merge_shot(&truth, &imgs[..2], &process, &options, 0).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("2 depth images for a rig of 6 cameras"),
        "{e}"
    );
    let e = merge_shot(&truth, &imgs, &process, &options, 9).unwrap_err();
    assert!(
        e.to_string().contains("fixed camera 9 is not one of"),
        "{e}"
    );
    let mut bad = options.clone();
    bad.max_points_per_view = 0;
    let e = merge_shot(&truth, &imgs, &process, &bad, 0).unwrap_err();
    assert!(e.to_string().contains("max_points_per_view is 0"), "{e}");
}

// ---------------------------------------------------------------------------
// Bias diagnosis (docs/registration.md, "Where the 10 mm came from").

/// The demo body with the floor, as the sessions were rendered.
fn demo_scene() -> (scanbooth::geom::TriMesh, Vec<DVec3>) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo/ground_truth");
    let body = scanbooth::io::ply::read_ply(&dir.join("body.ply"))
        .unwrap()
        .into_mesh();
    let surface = body.positions.iter().map(|p| p.as_dvec3()).collect();
    (scanbooth::synth::scan::with_floor(&body, 2.0), surface)
}

/// Per camera the RMS and max displacement (mm) of the true surface points
/// `surface` between the corrected pose (aligned to the truth by the fixed
/// camera) and the true one: how far that camera's view of the body is
/// misplaced, `|A·C·T⁻¹·p − p|`.
fn surface_errors(
    corrected: &[RigidTransform],
    truth: &Rig,
    fixed_index: usize,
    surface: &[DVec3],
) -> Vec<(f64, f64)> {
    let true_poses = poses_of(truth);
    let align = true_poses[fixed_index].compose(&corrected[fixed_index].inverse());
    corrected
        .iter()
        .zip(&true_poses)
        .map(|(c, t)| {
            let m = align.compose(c).compose(&t.inverse());
            let (mut sum, mut max) = (0.0f64, 0.0f64);
            for p in surface {
                let d = (m.apply_point_f64(*p) - *p).length();
                sum += d * d;
                max = max.max(d);
            }
            ((sum / surface.len() as f64).sqrt() * 1e3, max * 1e3)
        })
        .collect()
}

/// With exact depth images (no sensor effects: the renderer's depth
/// rounded to the file's 1 mm) of the demo body through the true
/// booth6(640, 480) rig, the merge from perturbation seed 11 with the
/// quadric surface (`quadric`) stays at the truth: measured 0.025° /
/// 0.84 mm (worst camera), asserted under 0.05° / 1.5 mm. This is what
/// shows that renderer and back-projection agree and that the refinement
/// itself is unbiased; the default (plane) surface lands at 0.114° /
/// 4.80 mm on the same images (its silhouette bias, docs/registration.md,
/// "The denoised surface's own bias"), which the test prints.
#[test]
fn exact_depth_merge_with_the_quadric_surface_stays_at_the_truth() {
    let (scene, _) = demo_scene();
    let (_, truth) = session("demo");
    let mut rig = truth.clone();
    for cam in &mut rig.cameras {
        cam.sensor = scanbooth::calib::SensorModel::default();
    }
    let imgs = scanbooth::synth::scan::render_shot(&scene, &rig, 7, false).unwrap();
    let start = perturb(&rig, 11, 3.0, 0.03);
    let worst_with = |options: &MultiviewOptions| {
        let out = merge_shot(&start, &imgs, &ProcessOptions::default(), options, 0).unwrap();
        let poses = poses_of(&out.rig);
        worst(&pose_errors(&poses, &truth, 0))
    };
    let (deg, mm) = worst_with(&MultiviewOptions {
        quadric: true,
        ..Default::default()
    });
    let (plane_deg, plane_mm) = worst_with(&MultiviewOptions::default());
    eprintln!(
        "exact depth from seed 11: quadric surface {deg:.4}° {mm:.2} mm, plane surface {plane_deg:.4}° {plane_mm:.2} mm"
    );
    assert!(
        deg < 0.05 && mm < 1.5,
        "quadric, exact depth: {deg}° {mm} mm"
    );
}

/// Run with `cargo test --test merge diagnose_bias -- --ignored --nocapture`
/// (`MERGE_OPTIONS` and the process knobs as for `explore`;
/// `DIAG_ONLY=lateral` the configurations whose name contains it): renders the demo body through
/// booth6(640, 480) with exact depth and with each sensor effect alone,
/// merges from the true rig and from a perturbed one, and prints the worst
/// pose errors (docs/registration.md). Prints only; the exact-depth claim
/// is asserted by `exact_depth_merge_with_the_quadric_surface_stays_at_the_truth`.
#[test]
#[ignore]
fn diagnose_bias() {
    let (scene, surface) = demo_scene();
    let (_, truth) = session("demo");
    let full = truth.cameras[0].sensor.clone();
    let ideal = scanbooth::calib::SensorModel::default();
    type Edit = fn(&mut scanbooth::calib::SensorModel, &scanbooth::calib::SensorModel);
    let configs: Vec<(&str, bool, Edit)> = vec![
        ("exact depth", false, |_, _| {}),
        ("axial_noise", true, |s, f| s.axial_noise = f.axial_noise),
        ("disparity", true, |s, f| s.disparity = f.disparity),
        ("lateral_jitter", true, |s, f| {
            s.lateral_jitter_px = f.lateral_jitter_px
        }),
        ("grazing_dropout", true, |s, f| {
            s.grazing_dropout_deg = f.grazing_dropout_deg
        }),
        ("flying_pixels", true, |s, f| {
            s.flying_pixel_prob = f.flying_pixel_prob
        }),
        ("missing", true, |s, f| {
            s.missing_fraction = f.missing_fraction
        }),
        ("full model", true, |s, f| *s = f.clone()),
    ];
    let only: Option<String> = std::env::var("DIAG_ONLY").ok();
    for (name, sensor, edit) in configs {
        if only.as_deref().is_some_and(|o| !name.contains(o)) {
            continue;
        }
        let mut rig = truth.clone();
        for cam in &mut rig.cameras {
            let mut s = ideal.clone();
            edit(&mut s, &full);
            cam.sensor = s;
        }
        let imgs = scanbooth::synth::scan::render_shot(&scene, &rig, 7, sensor).unwrap();
        for (start_name, start) in [
            ("truth", rig.clone()),
            ("perturbed", perturb(&rig, 11, 3.0, 0.03)),
        ] {
            let mut options = explore_options();
            if let Ok(v) = std::env::var("DIAG_INCIDENCE") {
                options.max_incidence_deg = v.parse().unwrap();
            }
            if let Ok(v) = std::env::var("DIAG_POINTS") {
                options.max_points_per_view = v.parse().unwrap();
            }
            if let Ok(v) = std::env::var("DIAG_NORMAL_RADIUS") {
                options.normal_radius = v.parse().unwrap();
            }
            let out = merge_shot(&start, &imgs, &explore_process(), &options, 0).unwrap();
            let poses = poses_of(&out.rig);
            let (deg, mm) = worst(&pose_errors(&poses, &truth, 0));
            let surf = surface_errors(&poses, &truth, 0, &surface);
            let rms = surf.iter().fold(0.0f64, |a, e| a.max(e.0));
            let max = surf.iter().fold(0.0f64, |a, e| a.max(e.1));
            eprintln!(
                "DIAG {name:16} from {start_name:9}: worst {deg:.4}° {mm:.2} mm centre; surface worst RMS {rms:.2} mm, max {max:.2} mm; {} it",
                out.report.iterations
            );
        }
    }
}

/// Run with `cargo test --test merge diagnose_surface_offsets -- --ignored
/// --nocapture` (`DIAG_ONLY=lateral|axial|disparity|full` the sensor
/// effect, exact depth without it; `MERGE_OPTIONS` for the refinement
/// surface and the process knobs as for `explore`): every view of the demo scene processed with its TRUE
/// pose; per bin of incidence (angle between the true surface normal and
/// the ray to the camera) the mean and RMS signed distance (mm, + outside
/// the body) of the processed points and of the refinement's surface
/// (`refinement_cloud`) to the true body mesh. Prints only.
#[test]
#[ignore]
fn diagnose_surface_offsets() {
    let (scene, _) = demo_scene();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo/ground_truth");
    let body = scanbooth::io::ply::read_ply(&dir.join("body.ply"))
        .unwrap()
        .into_mesh();
    let normals = body.vertex_normals();
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); body.positions.len()];
    for (t, tri) in body.triangles.iter().enumerate() {
        for &v in tri {
            incident[v as usize].push(t);
        }
    }
    let tree = scanbooth::geom::KdTree::build(&body.positions);
    // Signed distance (m) and unit normal at the closest point, from the
    // triangles around the nearest vertex.
    let signed = |p: Vec3| -> (f64, Vec3) {
        let v = tree.nearest(p).unwrap().index;
        let mut best = (f32::INFINITY, Vec3::ZERO, Vec3::ZERO);
        for &t in &incident[v] {
            let [a, b, c] = body.triangles[t].map(|i| body.positions[i as usize]);
            let q = scanbooth::register::larap::eval::closest_point_on_triangle(p, a, b, c);
            let d = (p - q).length();
            if d < best.0 {
                best = (d, q, (b - a).cross(c - a).normalize_or(normals[v]));
            }
        }
        let n = if best.2.dot(normals[v]) < 0.0 {
            -best.2
        } else {
            best.2
        };
        (f64::from((p - best.1).dot(n)), n)
    };
    let (_, truth) = session("demo");
    let full = truth.cameras[0].sensor.clone();
    let only = std::env::var("DIAG_ONLY").unwrap_or_default();
    let mut rig = truth.clone();
    for cam in &mut rig.cameras {
        let mut s = scanbooth::calib::SensorModel::default();
        match only.as_str() {
            "lateral" => s.lateral_jitter_px = full.lateral_jitter_px,
            "axial" => s.axial_noise = full.axial_noise,
            "disparity" => s.disparity = full.disparity,
            "full" => s = full.clone(),
            _ => {}
        }
        cam.sensor = s;
    }
    let sensor = !only.is_empty();
    let imgs = scanbooth::synth::scan::render_shot(&scene, &rig, 7, sensor).unwrap();
    let options = explore_options();
    let bins = [0.0, 45.0, 60.0, 70.0, 78.0, 84.0, 90.0, 100.0, 180.1];
    let mut raw = vec![(0usize, 0.0f64, 0.0f64); bins.len() - 1];
    let mut surf = raw.clone();
    for (cam, image) in rig.cameras.iter().zip(&imgs) {
        let pv = process_view(image, cam, &rig.volume, &rig.floor, &explore_process()).unwrap();
        let centre = cam.camera_to_world().unwrap().translation;
        let refined = scanbooth::register::refinement_cloud(&pv.points_world, centre, &options);
        for (cloud, acc) in [(&pv.points_world, &mut raw), (&refined, &mut surf)] {
            for &p in &cloud.positions {
                if p.y < 0.05 {
                    continue; // the floor band
                }
                let (d, n) = signed(p);
                if d.abs() > 0.02 {
                    continue;
                }
                let ray = (centre.as_vec3() - p).normalize();
                let inc = f64::from(n.dot(ray).clamp(-1.0, 1.0)).acos().to_degrees();
                if let Some(k) = bins.windows(2).position(|w| inc >= w[0] && inc < w[1]) {
                    acc[k].0 += 1;
                    acc[k].1 += d;
                    acc[k].2 += d * d;
                }
            }
        }
    }
    for (k, w) in bins.windows(2).enumerate() {
        let show = |(n, s, q): (usize, f64, f64)| {
            let n1 = n.max(1) as f64;
            format!(
                "{n:6} pts mean {:+.3} rms {:.3}",
                s / n1 * 1e3,
                (q / n1).sqrt() * 1e3
            )
        };
        eprintln!(
            "OFFSETS {only:9} incidence {:4.0}-{:4.0}°: measured {} | refinement surface {}",
            w[0],
            w[1].min(180.0),
            show(raw[k]),
            show(surf[k])
        );
    }
}

// ---------------------------------------------------------------------------
// Option exploration (docs/registration.md, "Closing the bias").

/// `ProcessOptions::default()` with the exploration's process knobs from
/// the environment (`explore` docs; `MERGE_JUMP` the flying-pixel jump
/// fraction, `MERGE_FLYJUMPS` its `flying_min_jumps`).
fn explore_process() -> ProcessOptions {
    let var = |name: &str| std::env::var(name).ok();
    let defaults = ProcessOptions::default();
    ProcessOptions {
        silhouette_trim_px: var("MERGE_TRIM").map_or(0, |v| v.parse().unwrap()),
        normal_reach_px: var("MERGE_REACH")
            .map_or(defaults.normal_reach_px, |v| v.parse().unwrap()),
        crop_to_volume: var("MERGE_NOCROP").is_none(),
        floor: var("MERGE_KEEPFLOOR").is_none(),
        voxel_size: var("MERGE_VOXEL").map_or(defaults.voxel_size, |v| v.parse().unwrap()),
        max_relative_jump: var("MERGE_JUMP")
            .map_or(defaults.max_relative_jump, |v| v.parse().unwrap()),
        flying_min_jumps: var("MERGE_FLYJUMPS")
            .map_or(defaults.flying_min_jumps, |v| v.parse().unwrap()),
        ..defaults
    }
}

/// `MultiviewOptions::default()` with the JSON object in `$MERGE_OPTIONS`
/// (if any) merged over it field by field.
fn explore_options() -> MultiviewOptions {
    let mut value = serde_json::to_value(MultiviewOptions::default()).unwrap();
    if let Ok(patch) = std::env::var("MERGE_OPTIONS") {
        let patch: serde_json::Value = serde_json::from_str(&patch).unwrap();
        for (k, v) in patch.as_object().unwrap() {
            value[k] = v.clone();
        }
    }
    serde_json::from_value(value).unwrap()
}

/// Run with `cargo test --test merge explore -- --ignored --nocapture`
/// (`MERGE_OPTIONS='{"symmetric": false}'`, `MERGE_TRIM=2`, `MERGE_CASES=demo0,truth0,demo3,outliers,lowres`):
/// the worst camera of each case with the given options. Prints only;
/// the figures are asserted by the tests above. Cases `outliers`,
/// `missing_only`, `outliers_only`, `clean` (neither corruption) and
/// `trueproc` (clean, each view processed with its TRUE pose and then placed
/// by the perturbed one) take seeds as `outliers:P:C`: perturbation seed P
/// and corruption seed C (default 13 and 14, the test's). Process knobs:
/// `MERGE_REACH` (grid-normal reach, px), `MERGE_VOXEL` (voxel side, m),
/// `MERGE_NOCROP=1` (no booth-volume crop), `MERGE_CAMVOXEL=0.005` (voxels
/// in each camera's frame; set `MERGE_VOXEL=0` with it), `MERGE_TRUEPROC=1`
/// (the corrupted cases processed with the true poses, as `trueproc`),
/// `MERGE_KEEPFLOOR=1` (no floor removal), `MERGE_STATS=1` (print each
/// view's `ProcessStats` and floor), `MERGE_VERBOSE=1` (per-camera centre
/// offsets, corrupted cases), `MERGE_FLOORSNAP=1` ([`floor_snapped`] after
/// the merge, corrupted cases; case `snaptruth` applies it to the true rig).
#[test]
#[ignore]
fn explore() {
    let options = explore_options();
    let process = explore_process();
    let cases =
        std::env::var("MERGE_CASES").unwrap_or_else(|_| "demo0,truth0,demo3,outliers".into());
    let (demo, truth) = session("demo");
    for spec in cases.split(',') {
        let t0 = std::time::Instant::now();
        // `outliers:P:C` etc.: perturbation seed P and corruption seed C
        // (default 13 and 14, as the test).
        let mut parts = spec.split(':');
        let case = parts.next().unwrap_or_default();
        let perturb_seed: u64 = parts.next().map_or(13, |s| s.parse().unwrap());
        let corrupt_seed: u64 = parts.next().map_or(14, |s| s.parse().unwrap());
        let (deg, mm) = match case {
            "demo0" | "truth0" | "demo3" => {
                let imgs = images(&demo, &truth);
                let start = if case == "truth0" {
                    truth.clone()
                } else {
                    perturb(&truth, 11, 3.0, 0.03)
                };
                let fixed = if case == "demo3" { 3 } else { 0 };
                let out = merge_shot(&start, &imgs, &process, &options, fixed).unwrap();
                let poses = poses_of(&out.rig);
                worst(&pose_errors(&poses, &truth, fixed as usize))
            }
            "trueproc" => {
                // Diagnosis: each view processed with the TRUE pose (crop and
                // floor band in the true frame), then placed by the perturbed
                // one, so the point sets do not depend on the perturbation.
                let imgs = images(&demo, &truth);
                let recorded = perturb(&truth, perturb_seed, 3.0, 0.03);
                let mut vs = views(&truth, &imgs, &process);
                for (v, cam) in vs.iter_mut().zip(&recorded.cameras) {
                    let pose = cam.camera_to_world().unwrap();
                    let m = pose.compose(&v.camera_to_world.inverse());
                    v.points_world.transform(&m);
                    v.camera_to_world = pose;
                }
                let result = refine_views(&vs, 0, &options).unwrap();
                worst(&pose_errors(&result.camera_to_world, &truth, 0))
            }
            "snaptruth" => {
                let imgs = images(&demo, &truth);
                let poses = poses_of(&truth);
                let poses = floor_snapped(&poses, &truth, &imgs, &process);
                print_offsets(&poses, &truth, 0);
                worst(&pose_errors(&poses, &truth, 0))
            }
            "lowres" => {
                let (low, low_truth) = session("lowres-320");
                let imgs = images(&low, &low_truth);
                let start = perturb(&low_truth, 12, 3.0, 0.03);
                let out = merge_shot(&start, &imgs, &process, &options, 0).unwrap();
                let poses = poses_of(&out.rig);
                worst(&pose_errors(&poses, &low_truth, 0))
            }
            "outliers" | "missing_only" | "outliers_only" | "clean" => {
                let mut imgs = images(&demo, &truth);
                let recorded = perturb(&truth, perturb_seed, 3.0, 0.03);
                let mut rng = ChaCha8Rng::seed_from_u64(corrupt_seed);
                for img in &mut imgs {
                    for d in &mut img.data {
                        if rng.random_range(0.0..1.0) < 0.3
                            && case != "outliers_only"
                            && case != "clean"
                        {
                            *d = 0;
                        }
                    }
                }
                let mut vs = if std::env::var("MERGE_TRUEPROC").is_ok() {
                    let mut vs = views(&truth, &imgs, &process);
                    for (v, cam) in vs.iter_mut().zip(&recorded.cameras) {
                        let pose = cam.camera_to_world().unwrap();
                        v.points_world
                            .transform(&pose.compose(&v.camera_to_world.inverse()));
                        v.camera_to_world = pose;
                    }
                    vs
                } else {
                    views(&recorded, &imgs, &process)
                };
                for v in vs
                    .iter_mut()
                    .filter(|_| case != "missing_only" && case != "clean")
                {
                    let cloud = &mut v.points_world;
                    let b = cloud.bounds().unwrap();
                    let count = cloud.len() / 5;
                    let normals = cloud.normals.as_mut().unwrap();
                    for _ in 0..count {
                        let p = Vec3::new(
                            rng.random_range(b.min.x..b.max.x),
                            rng.random_range(b.min.y..b.max.y),
                            rng.random_range(b.min.z..b.max.z),
                        );
                        let n = Vec3::new(
                            rng.random_range(-1.0f32..1.0),
                            rng.random_range(-1.0f32..1.0),
                            rng.random_range(-1.0f32..1.0),
                        )
                        .normalize_or(Vec3::Y);
                        cloud.positions.push(p);
                        normals.push(n);
                    }
                    cloud.camera_ids = None;
                }
                let result = refine_views(&vs, 0, &options).unwrap();
                let mut poses = result.camera_to_world.clone();
                if std::env::var("MERGE_FLOORSNAP").is_ok() {
                    poses = floor_snapped(&poses, &recorded, &imgs, &process);
                }
                if std::env::var("MERGE_VERBOSE").is_ok() {
                    print_offsets(&poses, &truth, 0);
                }
                worst(&pose_errors(&poses, &truth, 0))
            }
            other => panic!("unknown case {other}"),
        };
        eprintln!(
            "EXPLORE {spec:9}: worst {deg:.4}° {mm:.2} mm ({:.1} s)",
            t0.elapsed().as_secs_f64()
        );
    }
}
