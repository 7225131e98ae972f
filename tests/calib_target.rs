//! Calibration by the ball (`calib target`): booth6 (Kinect-class
//! structured light) and ring6 (time of flight), each at full and low
//! resolution, from a rig whose every camera is perturbed by 1.5-3° and
//! 1.5-3 cm, with 20 % outlier and 30 % missing pixels; the refusal; the
//! session and command-line path; the merge of a body session pinned by the
//! calibration.

use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::calib::Rig;
use scanbooth::calib::builtin::builtin;
use scanbooth::calib::target::calibrate::{TargetOutput, calibrate_observations};
use scanbooth::calib::target::solve::yaw_and_shift;
use scanbooth::calib::target::{
    CalibrateOptions, DetectOptions, Gauge, PlanOptions, ViewObservation, observe_view,
    plan_positions,
};
use scanbooth::geom::RigidTransform;
use scanbooth::synth::target::{Corruption, HeldBall, held_at, render_ball};

/// Every camera's pose moved by a rotation about its centre by an angle
/// uniform in [max/2, max] about a uniform axis, then by a translation of
/// length uniform in [max/2, max] in a uniform direction (seeded; as in
/// tests/merge.rs).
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
        cam.camera_to_world =
            RigidTransform::new(rotated.rotation, rotated.translation + shift).to_rows();
    }
    out
}

fn poses(rig: &Rig) -> Vec<RigidTransform> {
    rig.cameras
        .iter()
        .map(|c| c.camera_to_world().unwrap())
        .collect()
}

/// Per camera (degrees, mm at the centre) of `solved` against `truth`,
/// after removing what the gauge leaves to convention: with the floor
/// gauge the turn about +Y and the horizontal shift (fitted over the
/// camera centres), with a camera gauge that camera's pose.
fn pose_errors(solved: &Rig, truth: &Rig, gauge: Gauge) -> Vec<(f64, f64)> {
    let (s, t) = (poses(solved), poses(truth));
    let align = match gauge {
        Gauge::Floor => {
            let pairs: Vec<(DVec3, DVec3)> = s
                .iter()
                .zip(&t)
                .map(|(a, b)| (a.translation, b.translation))
                .collect();
            yaw_and_shift(&pairs)
        }
        Gauge::Camera(id) => {
            let k = truth.cameras.iter().position(|c| c.id == id).unwrap();
            t[k].compose(&s[k].inverse())
        }
    };
    s.iter()
        .zip(&t)
        .map(|(a, b)| {
            let (angle, dist) = b.difference(&align.compose(a));
            (angle.to_degrees(), dist * 1e3)
        })
        .collect()
}

fn worst(e: &[(f64, f64)]) -> (f64, f64) {
    e.iter()
        .fold((0.0f64, 0.0f64), |a, x| (a.0.max(x.0), a.1.max(x.1)))
}

/// The balls the operator held for the plan of `recorded` (seeded).
fn balls(recorded: &Rig, seed: u64) -> Vec<HeldBall> {
    let radius = recorded.calibration_target().radius();
    plan_positions(recorded, radius, &PlanOptions::default())
        .positions
        .iter()
        .map(|p| held_at(p.centre, radius, 0.03, seed ^ ((p.index as u64) << 20)))
        .collect()
}

/// Renders the balls with `truth` and observes every view with `recorded`.
fn observe(
    truth: &Rig,
    recorded: &Rig,
    balls: &[HeldBall],
    corruption: &Corruption,
    detect: &DetectOptions,
    seed: u64,
) -> Vec<Vec<Option<ViewObservation>>> {
    let radius = recorded.calibration_target().radius();
    let rec_poses = poses(recorded);
    balls
        .iter()
        .enumerate()
        .map(|(shot, ball)| {
            let images =
                render_ball(ball, truth, seed + 0x1000 * shot as u64, true, corruption).unwrap();
            recorded
                .cameras
                .iter()
                .zip(&images)
                .zip(&rec_poses)
                .map(|((camera, image), pose)| {
                    let o = DetectOptions {
                        seed: shot as u64,
                        ..*detect
                    };
                    Some(
                        observe_view(image, camera, pose, recorded.floor.height, radius, &o)
                            .unwrap(),
                    )
                })
                .collect()
        })
        .collect()
}

/// [`observe`] then the solve.
fn calibrate(
    truth: &Rig,
    recorded: &Rig,
    balls: &[HeldBall],
    corruption: &Corruption,
    options: &CalibrateOptions,
    seed: u64,
) -> TargetOutput {
    let views = observe(truth, recorded, balls, corruption, &options.detect, seed);
    calibrate_observations("test", "test", recorded, views, options).unwrap()
}

const CORRUPT: Corruption = Corruption {
    outliers: 0.2,
    missing: 0.3,
};

/// A bar case's data: the true rig, the perturbed one the booth believes,
/// and every view's observation (20 % outlier, 30 % missing pixels).
struct Observed {
    truth: Rig,
    recorded: Rig,
    views: Vec<Vec<Option<ViewObservation>>>,
}

/// The observations of rig `name` from perturbation `seed`, made once per
/// test binary (the renders are what costs).
fn observed(name: &str, seed: u64) -> &'static Observed {
    use std::collections::BTreeMap;
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<BTreeMap<(String, u64), &'static Observed>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(BTreeMap::new()));
    let key = (name.to_string(), seed);
    if let Some(o) = cache.lock().unwrap().get(&key) {
        return o;
    }
    let truth = builtin(name).unwrap().rig();
    let recorded = perturb(&truth, seed, 3.0, 0.03);
    let held = balls(&recorded, seed);
    let t0 = std::time::Instant::now();
    let views = observe(
        &truth,
        &recorded,
        &held,
        &CORRUPT,
        &DetectOptions::default(),
        seed,
    );
    eprintln!(
        "{name}: rendered and observed in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    let o: &'static Observed = Box::leak(Box::new(Observed {
        truth,
        recorded,
        views,
    }));
    cache.lock().unwrap().entry(key).or_insert(o)
}

/// The rig calibrated (floor gauge) from [`observed`].
fn calibrated(name: &str, seed: u64) -> Rig {
    let o = observed(name, seed);
    calibrate_observations(
        "test",
        "test",
        &o.recorded,
        o.views.clone(),
        &CalibrateOptions::default(),
    )
    .unwrap()
    .rig
}

/// One bar case: rig `name`, perturbation `seed`, 20 % outliers and 30 %
/// missing pixels; both gauges; returns the worst (°, mm) per gauge.
fn bar_case(name: &str, seed: u64) -> [(f64, f64); 2] {
    let Observed {
        truth,
        recorded,
        views,
    } = observed(name, seed);
    let mut out = [(0.0, 0.0); 2];
    for (i, gauge) in [Gauge::Floor, Gauge::Camera(0)].into_iter().enumerate() {
        let mut options = CalibrateOptions::default();
        options.solve.gauge = gauge;
        let output =
            calibrate_observations("test", "test", recorded, views.clone(), &options).unwrap();
        assert!(
            output.report.accepted,
            "{name}: {:?}",
            output.report.refusals
        );
        let errors = pose_errors(&output.rig, truth, gauge);
        let before = worst(&pose_errors(recorded, truth, gauge));
        out[i] = worst(&errors);
        eprintln!(
            "{name} seed {seed} gauge {gauge:?}: {} shots, {} positions, residual {:.3} mm; before {:.2}° {:.1} mm; after {errors:.4?}; worst {:.4}° {:.3} mm",
            output.report.shots,
            output.report.positions,
            output.report.residual_mm,
            before.0,
            before.1,
            out[i].0,
            out[i].1
        );
        for c in &output.report.cameras {
            eprintln!(
                "  camera {}: {} positions, residual {:.3} mm, 1σ {:.4}° {:.3} mm, floor {:?} mm {:?}°",
                c.camera,
                c.positions,
                c.residual_mm,
                c.sigma_deg,
                c.sigma_mm,
                c.floor_height_mm,
                c.floor_tilt_deg
            );
        }
    }
    out
}

#[test]
fn booth6_640_every_camera_within_the_bar() {
    for (deg, mm) in bar_case("booth6", 11) {
        assert!(deg < 0.05 && mm < 1.0, "{deg}° {mm} mm");
    }
}

#[test]
fn ring6_640_every_camera_within_the_bar() {
    for (deg, mm) in bar_case("ring6", 12) {
        assert!(deg < 0.05 && mm < 1.0, "{deg}° {mm} mm");
    }
}

#[test]
fn booth6_320_every_camera_within_the_low_resolution_bar() {
    for (deg, mm) in bar_case("booth6-320x240", 13) {
        assert!(deg < 0.1 && mm < 2.0, "{deg}° {mm} mm");
    }
}

#[test]
fn ring6_320_every_camera_within_the_low_resolution_bar() {
    for (deg, mm) in bar_case("ring6-320x288", 14) {
        assert!(deg < 0.1 && mm < 2.0, "{deg}° {mm} mm");
    }
}

/// Exploration (`TARGET_CASE=booth6:11`): per detection its distance to the
/// solved centre, with the ball's distance and where it is in the image.
#[test]
#[ignore = "exploration: prints per-detection residuals"]
fn explore_residuals() {
    let spec = std::env::var("TARGET_CASE").unwrap_or_else(|_| "booth6:11".into());
    let (name, seed) = spec.split_once(':').unwrap();
    let seed: u64 = seed.parse().unwrap();
    let truth = builtin(name).unwrap().rig();
    let recorded = perturb(&truth, seed, 3.0, 0.03);
    let held = balls(&recorded, seed);
    let mut options = CalibrateOptions::default();
    options.solve.gauge = Gauge::Camera(0);
    let output = calibrate(&truth, &recorded, &held, &CORRUPT, &options, seed);
    let true_poses = poses(&truth);
    // Each camera's floors under its true pose: height below it, tilt.
    for (k, pose) in true_poses.iter().enumerate() {
        let hs: Vec<(f64, f64)> = output
            .views
            .iter()
            .filter_map(|row| row[k].as_ref().and_then(|v| v.floor))
            .map(|f| f.height_and_tilt(pose))
            .collect();
        let n = hs.len() as f64;
        eprintln!(
            "floor cam {k} (true pose): {} shots, height {:+.3} mm, tilt {:.4}° (mean)",
            hs.len(),
            hs.iter().map(|h| h.0).sum::<f64>() / n * 1e3,
            hs.iter().map(|h| h.1).sum::<f64>() / n
        );
    }
    for (shot, row) in output.views.iter().enumerate() {
        for (k, v) in row.iter().enumerate() {
            let Some(v) = v else { continue };
            // The truth in the camera frame.
            let truth_c = true_poses[k].inverse().apply_point_f64(held[shot].centre);
            let Some(b) = v.ball else {
                let cam = &truth.cameras[k];
                eprintln!(
                    "shot {shot} cam {k}: none at z {:.2} px ({:.0},{:.0}): {}",
                    truth_c.z,
                    cam.fx * truth_c.x / truth_c.z + cam.cx,
                    cam.fy * truth_c.y / truth_c.z + cam.cy,
                    v.note
                );
                continue;
            };
            let e = (b.centre - truth_c) * 1e3;
            let cam = &truth.cameras[k];
            let u = cam.fx * truth_c.x / truth_c.z + cam.cx;
            let vv = cam.fy * truth_c.y / truth_c.z + cam.cy;
            let world = true_poses[k].apply_point_f64(b.centre);
            eprintln!(
                "  held {:.3?} detected (true pose) {:.3?}",
                held[shot].centre.to_array(),
                world.to_array()
            );
            eprintln!(
                "shot {shot} cam {k}: z {:.2} m px ({u:.0},{vv:.0}) err {:+.2} {:+.2} {:+.2} mm |{:.2}| inl {} cov {:.2} nrms {:.2}",
                truth_c.z,
                e.x,
                e.y,
                e.z,
                e.length(),
                b.inliers,
                b.coverage,
                b.normalised_rms
            );
        }
    }
}

/// Exploration: the floor fit of camera 1 (booth6, high) under each part of
/// the sensor model alone, on the empty booth: height below the camera and
/// tilt under the true pose.
#[test]
#[ignore = "exploration: prints the floor fit per sensor step"]
fn explore_floor_steps() {
    use scanbooth::calib::target::floor::{FloorSearch, find_floor};
    use scanbooth::calib::target::points::{RangeNoise, ViewPoints};
    use scanbooth::synth::target::render_ball_view;
    let name = std::env::var("TARGET_RIG").unwrap_or_else(|_| "booth6".into());
    let base = builtin(&name).unwrap().rig();
    let full = base.cameras[1].sensor.clone();
    use scanbooth::calib::SensorModel;
    let mut variants = vec![("exact", SensorModel::default())];
    variants.push((
        "noise",
        SensorModel {
            axial_noise: full.axial_noise,
            ..SensorModel::default()
        },
    ));
    variants.push((
        "quant",
        SensorModel {
            disparity: full.disparity,
            ..SensorModel::default()
        },
    ));
    variants.push((
        "noise+quant",
        SensorModel {
            axial_noise: full.axial_noise,
            disparity: full.disparity,
            ..SensorModel::default()
        },
    ));
    variants.push((
        "jitter",
        SensorModel {
            lateral_jitter_px: full.lateral_jitter_px,
            ..SensorModel::default()
        },
    ));
    variants.push(("full", full.clone()));
    for (label, sensor) in variants {
        let mut cam = base.cameras[1].clone();
        cam.sensor = sensor;
        let pose = cam.camera_to_world().unwrap();
        let (mut hs, mut ts) = (0.0, 0.0);
        let n = 8;
        for seed in 0..n {
            let image = render_ball_view(None, &cam, seed, true, &Corruption::default()).unwrap();
            let view = ViewPoints::new(&image, &cam, 0.03).unwrap();
            let (f, _) = find_floor(
                &view,
                &RangeNoise::of_camera(&cam),
                &pose,
                0.0,
                &FloorSearch::default(),
            );
            let Some(f) = f else {
                eprintln!(
                    "{label}: seed {seed}: no floor ({} points)",
                    view.points.len()
                );
                continue;
            };
            let (h, t) = f.height_and_tilt(&pose);
            hs += h;
            ts += t;
        }
        eprintln!(
            "{label:12}: height {:+.3} mm, tilt {:.4}°",
            hs / n as f64 * 1e3,
            ts / n as f64
        );
    }
}

/// `capture --target ball` in the simulated booth (booth6-320x240): every
/// planned position asked, a position whose first ask no camera saw is
/// asked again, every shot persisted, and every accepted shot's ball
/// placed (by the rig's poses) within 5 mm of where the simulated operator
/// held it.
#[test]
fn the_ball_capture_guides_the_operator_and_reasks_unseen_shots() {
    use scanbooth::acquire::ball::{BallHandle, BallRigOptions, SimulatedBallRig};
    use scanbooth::acquire::operator::SimulatedOperator;
    use scanbooth::acquire::{FrameSource, SystemClock};
    use scanbooth::calib::target::capture::{BallCaptureOptions, BallSession, capture_ball};
    use scanbooth::io::session::Session;
    use std::time::Duration;
    let rig = builtin("booth6-320x240").unwrap().rig();
    let handle = BallHandle::default();
    let source = SimulatedBallRig::new(&rig, handle.clone(), BallRigOptions::default()).unwrap();
    let streams = Box::new(source).into_streams().unwrap();
    let plan = plan_positions(&rig, 0.1, &PlanOptions::default());
    // A miss on a third of the first asks.
    let mut operator = SimulatedOperator::new(handle, 0.1, 0.03, 0.33, 5);
    let dir = tempfile::tempdir().unwrap();
    let session_dir = dir.path().join("ball");
    let options = BallCaptureOptions {
        settle: Duration::ZERO,
        ..BallCaptureOptions::default()
    };
    let report = capture_ball(
        streams,
        BallSession {
            rig: &rig,
            plan: &plan,
            dir: &session_dir,
            id: "ball",
        },
        &mut operator,
        &SystemClock,
        &options,
    )
    .unwrap();
    let held = operator.held();
    assert_eq!(held.len(), report.shots.len());
    let missed = held.iter().filter(|b| b.is_none()).count();
    assert!(missed >= 2, "{missed} misses");
    let mut asked = std::collections::BTreeSet::new();
    for (shot, ball) in report.shots.iter().zip(held) {
        asked.insert(shot.position);
        match ball {
            None => {
                assert!(!shot.accepted, "shot {} without a ball accepted", shot.shot);
                assert!(shot.seen_by.is_empty(), "{:?}", shot.seen_by);
                // The next shot asks the same position again.
                let next = &report.shots[shot.shot + 1];
                assert_eq!(
                    (next.position, next.attempt),
                    (shot.position, shot.attempt + 1)
                );
            }
            Some(b) if shot.accepted => {
                let c = shot.centre.unwrap();
                assert!(
                    (c - b.centre).length() < 0.005,
                    "shot {}: {:?} vs held {:?}",
                    shot.shot,
                    c,
                    b.centre
                );
            }
            Some(_) => {}
        }
    }
    assert_eq!(asked.len(), plan.positions.len());
    assert!(report.given_up.is_empty(), "{:?}", report.given_up);
    let session = Session::open(&session_dir).unwrap();
    assert_eq!(session.shot_count(), report.shots.len());
    assert!(session_dir.join("outputs/target-capture.json").is_file());
}

/// The merge of a body session (the demo: booth6 at 640×480, Kinect-v1
/// sensor model) on a rig calibrated by the ball from a 1.5-3°/1.5-3 cm
/// perturbation: every camera keeps its calibrated pose (the body's
/// corrections stay below the pin limits) and is within 1 mm and 0.05° of
/// the truth. Then camera 3 is knocked by 2° after the calibration (its
/// pose in the rig file and in the calibration record turned, while the
/// images still come from the true pose): the merge finds it, corrects it
/// from the body, and keeps the others.
#[test]
fn a_body_session_merged_from_the_target_calibration_keeps_every_camera_within_1_mm() {
    use scanbooth::depth::ProcessOptions;
    use scanbooth::io::session::Session;
    use scanbooth::register::pinned::PinVerdict;
    use scanbooth::register::{MultiviewOptions, merge_shot};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/demo");
    let session = Session::open(&dir).unwrap();
    let truth = Rig::load(&dir.join("ground_truth/rig.json")).unwrap();
    let images: Vec<_> = truth
        .cameras
        .iter()
        .map(|c| session.frame(0, c.id).unwrap())
        .collect();
    assert_eq!(truth, observed("booth6", 11).truth);
    let calibrated = calibrated("booth6", 11);
    let calibration_errors = pose_errors(&calibrated, &truth, Gauge::Floor);
    let merged = merge_shot(
        &calibrated,
        &images,
        &ProcessOptions::default(),
        &MultiviewOptions::default(),
        0,
    )
    .unwrap();
    let pin = merged.report.pinned.as_ref().unwrap();
    for c in &pin.cameras {
        eprintln!(
            "camera {}: body sees {:.3}° {:.2} mm from the calibration: {:?}",
            c.camera, c.body_deg, c.body_mm, c.verdict
        );
    }
    assert!(pin.cameras.iter().all(|c| c.verdict == PinVerdict::Kept));
    let errors = pose_errors(&merged.rig, &truth, Gauge::Floor);
    let (deg, mm) = worst(&errors);
    eprintln!(
        "calibrated {calibration_errors:.4?}\nmerged {errors:.4?}: worst {deg:.4}° {mm:.3} mm"
    );
    assert!(deg < 0.05 && mm < 1.0, "{deg}° {mm} mm");

    // Camera 3 knocked by 2° about its centre after the calibration.
    let mut knocked = calibrated.clone();
    let pose = knocked.cameras[3].camera_to_world().unwrap();
    let knock = RigidTransform::from_axis_angle(
        DVec3::new(0.3, 1.0, -0.4).normalize(),
        2f64.to_radians(),
        DVec3::ZERO,
    );
    let moved = RigidTransform::new(knock.rotation * pose.rotation, pose.translation);
    knocked.cameras[3].camera_to_world = moved.to_rows();
    if let Some(record) = knocked.target_calibration.as_mut() {
        record.cameras[3].camera_to_world = moved.to_rows();
    }
    let merged = merge_shot(
        &knocked,
        &images,
        &ProcessOptions::default(),
        &MultiviewOptions::default(),
        0,
    )
    .unwrap();
    eprintln!(
        "knocked merge: kept {} iterations {} {:?} before {:?} after {:?} refined {:.2} mm; {:?}",
        merged.report.kept_recorded,
        merged.report.iterations,
        merged.report.termination,
        merged.report.before,
        merged.report.after,
        merged.report.refined_rmse_mm,
        merged
            .report
            .cameras
            .iter()
            .map(|c| (c.correction_deg, c.correction_mm, c.overlap_fraction))
            .collect::<Vec<_>>()
    );
    let pin = merged.report.pinned.as_ref().unwrap();
    for c in &pin.cameras {
        eprintln!(
            "knocked: camera {}: body sees {:.3}° {:.2} mm: {:?}",
            c.camera, c.body_deg, c.body_mm, c.verdict
        );
    }
    let verdicts: Vec<PinVerdict> = pin.cameras.iter().map(|c| c.verdict).collect();
    assert_eq!(
        verdicts,
        [
            PinVerdict::Kept,
            PinVerdict::Kept,
            PinVerdict::Kept,
            PinVerdict::Corrected,
            PinVerdict::Kept,
            PinVerdict::Kept
        ]
    );
    let errors = pose_errors(&merged.rig, &truth, Gauge::Floor);
    eprintln!("knocked and merged: {errors:.4?}");
    for (k, &(deg, mm)) in errors.iter().enumerate() {
        if k == 3 {
            // Guard: the body-only estimate of the moved camera.
            assert!(deg < 0.3 && mm < 6.0, "camera 3: {deg}° {mm} mm");
        } else {
            assert!(deg < 0.05 && mm < 1.0, "camera {k}: {deg}° {mm} mm");
        }
    }
}

/// `rig check` on a rig calibrated by the ball (booth6-320x240): on the
/// empty booth seen by the true rig every camera's floor is where it was
/// when calibrated (drift ok); with camera 1 turned by 0.3° about a
/// horizontal axis since, it alone gets a warning, and with 1° a failure;
/// a pose edited in the rig file after the calibration is a warning.
#[test]
fn rig_check_reports_drift_since_the_target_calibration() {
    use scanbooth::acquire::{Pacing, ReplaySource};
    use scanbooth::health::{
        CheckKind, RigCheckOptions, Verdict, check_rig, write_empty_booth_session,
    };
    use scanbooth::synth::scan::ScanOptions;
    let truth = observed("booth6-320x240", 13).truth.clone();
    let rig = calibrated("booth6-320x240", 13);
    let check = |true_rig: &Rig, rig: &Rig| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("empty");
        let options = ScanOptions {
            seed: 3,
            shots: 3,
            ..ScanOptions::default()
        };
        write_empty_booth_session(&dir, "empty", true_rig, None, &options).unwrap();
        let source = ReplaySource::open(&dir, Pacing::AsFastAsPossible).unwrap();
        check_rig(rig, Box::new(source), &RigCheckOptions::default()).unwrap()
    };
    let drift_of = |report: &scanbooth::health::RigCheckReport| -> Vec<(Verdict, f64, f64)> {
        report
            .cameras
            .iter()
            .map(|c| {
                let d = c.drift.as_ref().unwrap();
                (
                    c.finding(CheckKind::Drift).unwrap().verdict,
                    d.floor_turn_deg.unwrap_or(f64::NAN),
                    d.floor_height_change_mm.unwrap_or(f64::NAN),
                )
            })
            .collect()
    };
    let report = check(&truth, &rig);
    let still = drift_of(&report);
    eprintln!("unmoved: {still:.4?}");
    assert!(still.iter().all(|d| d.0 == Verdict::Ok), "{report}");
    assert!(format!("{report}").contains("calibrated with the target on"));
    // Camera 1 turned about a horizontal axis through its centre.
    for (deg, expected) in [(0.3, Verdict::Warning), (1.0, Verdict::Fail)] {
        let mut moved = truth.clone();
        let pose = moved.cameras[1].camera_to_world().unwrap();
        let turn = glam::DMat3::from_axis_angle(
            DVec3::new(1.0, 0.0, 0.3).normalize(),
            f64::to_radians(deg),
        );
        moved.cameras[1].camera_to_world =
            RigidTransform::new(turn * pose.rotation, pose.translation).to_rows();
        let d = drift_of(&check(&moved, &rig));
        eprintln!("camera 1 turned {deg}°: {d:.4?}");
        assert_eq!(d[1].0, expected, "{d:?}");
        assert!((d[1].1 - deg).abs() < 0.08, "{d:?}");
        assert!(
            d.iter()
                .enumerate()
                .all(|(k, x)| k == 1 || x.0 == Verdict::Ok)
        );
    }
    // Edited after the calibration.
    let mut edited = rig.clone();
    edited.cameras[4].camera_to_world[1][3] += 0.004;
    let report = check(&truth, &edited);
    let c4 = report.camera(4).unwrap();
    assert_eq!(
        c4.finding(CheckKind::Drift).unwrap().verdict,
        Verdict::Warning
    );
    assert!(
        c4.drift
            .as_ref()
            .unwrap()
            .pose_changed
            .is_some_and(|(_, mm)| (mm - 4.0).abs() < 1e-6)
    );
}
