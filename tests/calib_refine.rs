//! `scanbooth calib refine`: a rig whose camera 2 is
//! rotated by 5° about an axis through its centre and shifted by 3 cm,
//! refined from synthetic 320×240 booth sessions (Kinect-v1 sensor model)
//! recorded through the TRUE rig; weak evidence refused; sessions of other
//! cameras refused with the file and field.
//!
//! The bodies are the committed fixtures' ground-truth meshes
//! (fixtures/sessions/*/ground_truth/body.ply: three different synthetic
//! people of the population), so no MakeHuman assets are needed.

use glam::{DMat3, DVec3};
use scanbooth::calib::Rig;
use scanbooth::calib::booth::booth6;
use scanbooth::geom::{RigidTransform, TriMesh};
use scanbooth::io::ply::read_ply;
use scanbooth::io::session::{SessionStatus, SessionWriter, ShotFrame};
use scanbooth::register::rig_refine::{RefineOptions, RefineOutput, refine_from_sessions};
use scanbooth::synth::analytic::{Scene, Shape, render_depth};
use scanbooth::synth::scan::{ScanOptions, write_synthetic_session};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The perturbed camera.
const K: usize = 2;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The true rig of the committed 320×240 session (booth6(320, 240)).
fn truth() -> Rig {
    Rig::load(&root().join("fixtures/sessions/lowres-320/ground_truth/rig.json")).unwrap()
}

/// `rig` with camera `k` rotated by `deg` about the axis (1, 1, 0)/√2
/// through its centre and its centre moved by `shift_m` along (0.6, 0, 0.8).
fn perturbed(rig: &Rig, k: usize, deg: f64, shift_m: f64) -> Rig {
    let mut out = rig.clone();
    let pose = out.cameras[k].camera_to_world().unwrap();
    let r = DMat3::from_axis_angle(DVec3::new(1.0, 1.0, 0.0).normalize(), deg.to_radians());
    let moved = RigidTransform::new(
        r * pose.rotation,
        pose.translation + DVec3::new(0.6, 0.0, 0.8) * shift_m,
    );
    out.cameras[k].camera_to_world = moved.to_rows();
    out
}

/// Per camera (rotation deg, camera-centre distance mm) of `rig` vs `truth`.
fn errors(rig: &Rig, truth: &Rig) -> Vec<(f64, f64)> {
    rig.cameras
        .iter()
        .zip(&truth.cameras)
        .map(|(a, b)| {
            let (rad, m) = a
                .camera_to_world()
                .unwrap()
                .difference(&b.camera_to_world().unwrap());
            (rad.to_degrees(), m * 1000.0)
        })
        .collect()
}

fn body(fixture: &str) -> TriMesh {
    read_ply(&root().join(format!("fixtures/sessions/{fixture}/ground_truth/body.ply")))
        .unwrap()
        .into_mesh()
}

/// A 320×240 session of `mesh` (turned by `yaw_deg` about the booth axis)
/// through the true rig, with the sensor model (seeded).
fn person_session(dir: &Path, mesh: &TriMesh, yaw_deg: f64, seed: u64) -> PathBuf {
    let r = glam::Mat3::from_rotation_y(yaw_deg.to_radians() as f32);
    let turned = TriMesh::new(
        mesh.positions.iter().map(|p| r * *p).collect(),
        mesh.triangles.clone(),
    );
    write_synthetic_session(
        dir,
        "refine",
        &truth(),
        &turned,
        None,
        &ScanOptions {
            seed,
            ..Default::default()
        },
    )
    .unwrap();
    dir.to_path_buf()
}

/// A one-shot session of an analytic scene (exact depth) seen by `rig`.
fn analytic_session(dir: &Path, rig: &Rig, scene: &Scene) -> PathBuf {
    let images: Vec<_> = rig
        .cameras
        .iter()
        .map(|c| render_depth(c, scene).unwrap())
        .collect();
    let mut w = SessionWriter::create(dir, rig, "analytic").unwrap();
    let frames: Vec<ShotFrame<'_>> = rig
        .cameras
        .iter()
        .zip(&images)
        .enumerate()
        .map(|(k, (c, depth))| ShotFrame {
            camera: c.id,
            depth,
            color: None,
            timestamp_ns: 1_000_000 + k as u64 * 1000,
        })
        .collect();
    w.add_shot(&frames).unwrap();
    w.finish(SessionStatus::Complete).unwrap();
    dir.to_path_buf()
}

fn floor() -> Shape {
    Shape::Plane {
        point: DVec3::ZERO,
        normal: DVec3::Y,
    }
}

fn refine(sessions: &[PathBuf], rig: &Rig) -> RefineOutput {
    refine_from_sessions(sessions, rig, "IN.json", None, &RefineOptions::default()).unwrap()
}

fn cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .args(args)
        .output()
        .unwrap()
}

/// One session: camera 2 from 5° / 30 mm off to within 0.45° / 17 mm of the
/// truth (measured 0.34° / 13.7 mm: the 320×240 bias of docs/registration.md),
/// the others within 0.35° / 14 mm (measured ≤ 0.26° / 10.2 mm), the residual of camera 2 lower after than before
/// and its inliers more; through the CLI, which writes OUT and the JSON.
#[test]
fn one_session_recovers_a_camera_rotated_5_degrees_and_shifted_3_cm() {
    let tmp = tempfile::tempdir().unwrap();
    let truth = truth();
    let input = perturbed(&truth, K, 5.0, 0.03);
    let before = errors(&input, &truth);
    assert!((before[K].0 - 5.0).abs() < 1e-9 && (before[K].1 - 30.0).abs() < 1e-6);
    let in_file = tmp.path().join("in.json");
    input.save(&in_file).unwrap();
    let out_file = tmp.path().join("out.json");
    let session = root().join("fixtures/sessions/lowres-320");
    let o = cli(&[
        "calib",
        "refine",
        session.to_str().unwrap(),
        "--rig",
        in_file.to_str().unwrap(),
        "--out",
        out_file.to_str().unwrap(),
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let report: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}\n{stderr}", String::from_utf8_lossy(&o.stdout)));
    for cam in report["cameras"].as_array().unwrap() {
        eprintln!(
            "person: camera {} points {} inliers {} → {} overlap {} conditioning {} ({}) 1σ {} mm {} deg, correction {} mm {} deg, residual {} → {} mm, floor {} mm",
            cam["camera"],
            cam["points"],
            cam["inliers_before"],
            cam["inliers_after"],
            cam["overlap_fraction"],
            cam["conditioning"],
            cam["weakest_direction"],
            cam["sigma_mm"],
            cam["sigma_deg"],
            cam["correction_mm"],
            cam["correction_deg"],
            cam["residual_before_mm"],
            cam["residual_after_mm"],
            cam["floor_height_mm"]
        );
    }
    eprintln!(
        "person: before {} after {} iterations {}",
        report["before"], report["after"], report["iterations"]
    );
    assert_eq!(o.status.code(), Some(0), "{stderr}\n{report:#}");
    assert_eq!(report["accepted"], true);
    let refined = Rig::load(&out_file).unwrap();
    let after = errors(&refined, &truth);
    eprintln!("one session: per camera (deg, mm) after {after:?}");
    assert!(after[K].0 < 0.45 && after[K].1 < 17.0, "{after:?}");
    for (c, e) in after.iter().enumerate().filter(|(c, _)| *c != K) {
        assert!(e.0 < 0.35 && e.1 < 14.0, "camera {c}: {e:?}");
    }
    // Everything but the extrinsics is IN's.
    for (a, b) in refined.cameras.iter().zip(&input.cameras) {
        assert_eq!(
            (a.id, a.fx, a.width, &a.sensor),
            (b.id, b.fx, b.width, &b.sensor)
        );
    }
    let cam = &report["cameras"][K];
    assert_eq!(cam["verdict"], "refined");
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    assert!(
        f(&cam["residual_after_mm"]) < f(&cam["residual_before_mm"]),
        "{cam:#}"
    );
    assert!(
        f(&cam["inliers_after"]) > 2.0 * f(&cam["inliers_before"]),
        "{cam:#}"
    );
    assert!((f(&cam["correction_deg"]) - 5.0).abs() < 0.6, "{cam:#}");
    assert!(
        f(&report["after"]["fitness"]) > f(&report["before"]["fitness"]),
        "{report:#}"
    );
    assert_eq!(report["cameras"][0]["verdict"], "fixed");
}

/// Three sessions (three people, turned 0°, 40°, −35°) in one joint solve:
/// camera 2 at least as close to the truth as from one session (measured
/// 0.30° / 10.5 mm vs 0.34° / 13.7 mm; guard 0.4° / 14 mm) and its formal 1σ smaller than one session's.
#[test]
fn three_sessions_are_at_least_as_good_and_more_certain() {
    let tmp = tempfile::tempdir().unwrap();
    let truth = truth();
    let input = perturbed(&truth, K, 5.0, 0.03);
    let one_dir = root().join("fixtures/sessions/lowres-320");
    let sessions = vec![
        one_dir.clone(),
        person_session(&tmp.path().join("b"), &body("demo"), 40.0, 21),
        person_session(&tmp.path().join("c"), &body("lowres-160"), -35.0, 22),
    ];
    let one = refine(std::slice::from_ref(&one_dir), &input);
    let three = refine(&sessions, &input);
    assert!(one.report.accepted, "{:?}", one.report.refusals);
    assert!(three.report.accepted, "{:?}", three.report.refusals);
    assert_eq!(three.report.shots, 3);
    let e1 = errors(&one.rig, &truth);
    let e3 = errors(&three.rig, &truth);
    eprintln!("one session {e1:?}\nthree sessions {e3:?}");
    assert!(e3[K].0 < 0.4 && e3[K].1 < 14.0, "{e3:?}");
    assert!(
        e3[K].1 <= e1[K].1 + 0.5 && e3[K].0 <= e1[K].0 + 0.02,
        "one {:?} three {:?}",
        e1[K],
        e3[K]
    );
    for c in (0..6).filter(|&c| c != K) {
        assert!(e3[c].0 < 0.45 && e3[c].1 < 17.0, "camera {c}: {:?}", e3[c]);
    }
    let s1 = one.report.cameras[K].sigma_mm.unwrap();
    let s3 = three.report.cameras[K].sigma_mm.unwrap();
    eprintln!("1σ camera {K}: one {s1:.3} mm, three {s3:.3} mm");
    assert!(s3 < 0.8 * s1, "one {s1} three {s3}");
}

/// The empty booth (floor only): refused, exit 1, OUT not written, every
/// camera named with its reason (no points after processing).
#[test]
fn an_empty_booth_is_refused_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let truth = truth();
    let session = analytic_session(
        &tmp.path().join("empty"),
        &truth,
        &Scene {
            shapes: vec![floor()],
        },
    );
    let in_file = tmp.path().join("in.json");
    perturbed(&truth, K, 5.0, 0.03).save(&in_file).unwrap();
    let out_file = tmp.path().join("out.json");
    let o = cli(&[
        "calib",
        "refine",
        session.to_str().unwrap(),
        "--rig",
        in_file.to_str().unwrap(),
        "--out",
        out_file.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(!out_file.exists());
    assert!(stderr.contains("refused"), "{stderr}");
    for c in 0..6 {
        let named = format!("camera {c}");
        assert!(stderr.contains(&named), "{named} not in {stderr}");
    }
    assert!(stderr.contains("points after processing"), "{stderr}");
}

/// A small ball (8 cm radius, 1.1 m up) above the floor: every camera sees
/// it, but a sphere cannot fix a camera's rotation about its centre and
/// the overlap is a few hundred points: refused, exit 1, the JSON report on
/// stdout gives the verdict and reason per camera, OUT not written.
#[test]
fn a_tiny_object_is_refused_per_camera() {
    let tmp = tempfile::tempdir().unwrap();
    let truth = truth();
    let session = analytic_session(
        &tmp.path().join("ball"),
        &truth,
        &Scene {
            shapes: vec![
                floor(),
                Shape::Sphere {
                    center: DVec3::new(0.0, 1.1, 0.0),
                    radius: 0.08,
                },
            ],
        },
    );
    let in_file = tmp.path().join("in.json");
    truth.save(&in_file).unwrap();
    let out_file = tmp.path().join("out.json");
    let o = cli(&[
        "calib",
        "refine",
        session.to_str().unwrap(),
        "--rig",
        in_file.to_str().unwrap(),
        "--out",
        out_file.to_str().unwrap(),
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(!out_file.exists());
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["accepted"], false);
    for cam in report["cameras"].as_array().unwrap() {
        eprintln!(
            "ball: camera {} points {} inliers {} overlap {} conditioning {}",
            cam["camera"],
            cam["points"],
            cam["inliers_after"],
            cam["overlap_fraction"],
            cam["conditioning"]
        );
    }
    let mut refused = 0;
    for cam in report["cameras"].as_array().unwrap() {
        if cam["verdict"] == "refused" {
            refused += 1;
            let reason = cam["reasons"][0].as_str().unwrap();
            let id = format!("camera {}", cam["camera"]);
            assert!(reason.starts_with(&id), "{reason}");
            assert!(stderr.contains(reason), "{reason} not on stderr");
            assert!(
                reason.contains("points after processing")
                    || reason.contains("too little overlap")
                    || reason.contains("does not fix its pose"),
                "{reason}"
            );
        }
    }
    assert_eq!(refused, 6, "{report:#}");
}

/// A session recorded with five cameras against a six-camera IN: exit 2,
/// naming the session's manifest and the field `rig.cameras`.
#[test]
fn a_session_of_other_cameras_is_bad_input_naming_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let mut five = booth6(160, 120);
    five.cameras.pop();
    let session = analytic_session(&tmp.path().join("five"), &five, &Scene::person_proxy());
    let in_file = tmp.path().join("in.json");
    booth6(160, 120).save(&in_file).unwrap();
    let out_file = tmp.path().join("out.json");
    let o = cli(&[
        "calib",
        "refine",
        session.to_str().unwrap(),
        "--rig",
        in_file.to_str().unwrap(),
        "--out",
        out_file.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(!out_file.exists());
    let manifest = session.join("session.json");
    assert!(
        stderr.contains(&format!(
            "{}: field `rig.cameras` is 5 camera(s); expected 6 camera(s)",
            manifest.display()
        )),
        "{stderr}"
    );
    // The library says the same, and it is bad input.
    let err = refine_from_sessions(
        &[session],
        &booth6(160, 120),
        "in.json",
        None,
        &RefineOptions::default(),
    )
    .unwrap_err();
    assert_eq!(
        scanbooth::error::Classify::class(&err),
        scanbooth::ErrorClass::BadInput
    );
}
