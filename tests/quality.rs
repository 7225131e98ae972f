//! The capture quality gate on synthetic sessions made to fail each check
//! (each test asserts its check's verdict AND that the other checks pass),
//! and a session missing one camera that still replays (merged from the
//! cameras present). Booth: `booth6(320, 240)` with the Kinect-v1 sensor
//! model; people from `synth::people` (needs `fixtures/makehuman/fetch`).

use std::path::{Path, PathBuf};

mod common;
use common::{copy_dir, per_vertex_mean_mm};
use std::sync::OnceLock;

use glam::Vec3;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::PopulationOptions;
use scanbooth::body::pose::PoseParams;
use scanbooth::calib::Rig;
use scanbooth::calib::booth::booth6;
use scanbooth::geom::TriMesh;
use scanbooth::io::session::Session;
use scanbooth::quality::{
    CheckId, QualityOptions, QualityReport, Verdict, check_shot, shot_images,
};
use scanbooth::register::multiview::merge_session_available;
use scanbooth::synth::people::PeopleGenerator;
use scanbooth::synth::scan::{ScanOptions, write_synthetic_shots};

fn people() -> &'static PeopleGenerator {
    static PEOPLE: OnceLock<PeopleGenerator> = OnceLock::new();
    PEOPLE.get_or_init(|| {
        let assets = Assets::locate().unwrap_or_else(|e| {
            panic!("MakeHuman assets missing ({e}): run fixtures/makehuman/fetch")
        });
        PeopleGenerator::new(
            &assets,
            PopulationOptions {
                seed: 4242,
                ..Default::default()
            },
        )
        .unwrap()
    })
}

fn rig() -> Rig {
    booth6(320, 240)
}

/// Person 1 of the test population in `pose` (the rest pose is the booth's
/// A-pose: upper arms about 50° below horizontal).
fn person(pose: PoseParams) -> TriMesh {
    people().person(1, Some(pose)).unwrap().mesh
}

fn moved(mesh: &TriMesh, by: Vec3) -> TriMesh {
    TriMesh::new(
        mesh.positions.iter().map(|p| *p + by).collect(),
        mesh.triangles.clone(),
    )
}

/// `mesh` scaled by `s` about the booth centre on the floor (feet stay on
/// the floor).
fn scaled(mesh: &TriMesh, s: f32) -> TriMesh {
    TriMesh::new(
        mesh.positions.iter().map(|p| *p * s).collect(),
        mesh.triangles.clone(),
    )
}

/// `mesh` plus an axis-aligned cube of side `side` (m) centred at `centre`.
fn with_box(mesh: &TriMesh, centre: Vec3, side: f32) -> TriMesh {
    let mut out = mesh.clone();
    let n = out.positions.len() as u32;
    let h = side / 2.0;
    for k in 0..8u32 {
        let s = |bit: u32| if k & bit != 0 { h } else { -h };
        out.positions.push(centre + Vec3::new(s(1), s(2), s(4)));
    }
    // Two triangles per face of the cube (corner k: bit 0 x, bit 1 y, bit 2 z).
    for quad in [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ] {
        out.triangles.push([n + quad[0], n + quad[1], n + quad[2]]);
        out.triangles.push([n + quad[0], n + quad[2], n + quad[3]]);
    }
    out
}

/// Records one session of the given shots (seed fixed) and runs the gate
/// on shot 0 with shot 1 (if any) as the consecutive shot.
fn gate(name: &str, truth: &TriMesh, shots: &[&TriMesh]) -> QualityReport {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join(name);
    let options = ScanOptions {
        seed: 77,
        ..Default::default()
    };
    write_synthetic_shots(&dir, name, &rig(), truth, shots, None, &options).unwrap();
    gate_session(&dir)
}

fn gate_session(dir: &Path) -> QualityReport {
    let session = Session::open(dir).unwrap();
    let merged =
        merge_session_available(&session, 0, &Default::default(), &Default::default(), 0).unwrap();
    let shot0 = shot_images(&session, 0);
    let shot1 = (session.shot_count() > 1).then(|| shot_images(&session, 1));
    let report = check_shot(
        &session.manifest().rig,
        &shot0,
        shot1.as_deref(),
        &merged.output.cloud,
        &QualityOptions::default(),
    )
    .unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&report).unwrap());
    report
}

fn verdict(report: &QualityReport, id: CheckId) -> Verdict {
    report.checks.iter().find(|c| c.id == id).unwrap().verdict
}

fn message(report: &QualityReport, id: CheckId) -> String {
    let c = report.checks.iter().find(|c| c.id == id).unwrap();
    format!("{} / {}", c.message, c.retake.as_deref().unwrap_or(""))
}

/// Every check but `failing` passes (standing still: `still` when two
/// shots were given).
fn assert_others_pass(report: &QualityReport, failing: Option<CheckId>) {
    for c in &report.checks {
        if Some(c.id) == failing {
            continue;
        }
        assert_eq!(
            c.verdict,
            Verdict::Pass,
            "{:?} should pass: {} ({:?})",
            c.id,
            c.message,
            c.figures
        );
    }
}

#[test]
fn a_healthy_still_person_passes_every_check() {
    let p = person(PoseParams::default());
    let report = gate("healthy", &p, &[&p, &p]);
    assert_others_pass(&report, None);
    assert!(report.passed);
    assert!(report.retake_lines().is_empty());
    assert_eq!(report.verdict_line(), "quality: PASS (all checks passed)");
    // Stillness: the noise floor of two shots of a static person is under
    // the threshold with margin.
    let worst = report
        .cameras
        .iter()
        .filter_map(|c| c.still_mean_mm)
        .fold(0.0, f64::max);
    assert!(worst > 0.5 && worst < 4.5, "noise floor {worst} mm");
}

#[test]
fn a_single_shot_leaves_stillness_not_checked_and_passes() {
    let p = person(PoseParams::default());
    let report = gate("single", &p, &[&p]);
    assert_eq!(
        verdict(&report, CheckId::StandingStill),
        Verdict::NotChecked
    );
    assert_others_pass(&report, Some(CheckId::StandingStill));
    assert!(report.passed, "not checked is not a failure");
    assert!(
        report
            .verdict_line()
            .contains("not checked: standing still")
    );
}

#[test]
fn a_customer_too_tall_for_the_booth_fails_body_in_view() {
    // 1.3 × a 1.78 m person (2.31 m): the head rises above the 2.2 m
    // volume.
    let p = scaled(&person(PoseParams::default()), 1.3);
    let report = gate("tall", &p, &[&p, &p]);
    assert_eq!(verdict(&report, CheckId::BodyInView), Verdict::Fail);
    let m = message(&report, CheckId::BodyInView);
    assert!(m.contains("head is out of view"), "{m}");
    assert!(m.contains("too tall for the booth"), "{m}");
    assert_others_pass(&report, Some(CheckId::BodyInView));
    assert!(!report.passed);
    assert!(report.retake_lines()[0].starts_with("RETAKE: whole body in view:"));
}

#[test]
fn a_box_in_front_of_camera_3_names_camera_3_as_blocked() {
    let p = person(PoseParams::default());
    let rig = rig();
    let cam = rig.camera(3).unwrap().camera_to_world().unwrap();
    let centre = cam.apply_point_f64(glam::DVec3::new(0.0, 0.0, 0.18));
    let scene = with_box(&p, centre.as_vec3(), 0.12);
    let report = gate("occluded", &p, &[&scene, &scene]);
    assert_eq!(verdict(&report, CheckId::CamerasClear), Verdict::Fail);
    let m = message(&report, CheckId::CamerasClear);
    assert!(m.contains("camera 3 is blocked"), "{m}");
    for other in [0, 1, 2, 4, 5] {
        assert!(!m.contains(&format!("camera {other} ")), "{m}");
    }
    assert_others_pass(&report, Some(CheckId::CamerasClear));
}

#[test]
fn a_customer_who_moves_2_5_cm_between_shots_fails_standing_still() {
    let p = person(PoseParams::default());
    let q = moved(&p, Vec3::new(0.025, 0.0, 0.0));
    let report = gate("moved", &p, &[&p, &q]);
    assert_eq!(verdict(&report, CheckId::StandingStill), Verdict::Fail);
    let m = message(&report, CheckId::StandingStill);
    assert!(m.contains("hold still and retake"), "{m}");
    assert_others_pass(&report, Some(CheckId::StandingStill));
}

#[test]
fn arms_down_against_the_torso_fail_the_arms_check() {
    // Rest pose: upper arms about 50° below horizontal; −40° more hangs
    // them straight down along the sides (measured gaps at the waist:
    // 48 and 53 mm, against 350+ mm in the A-pose; threshold 80 mm).
    let p = person(PoseParams {
        arm_abduction: [-40.0, -40.0],
        ..Default::default()
    });
    let report = gate("arms-down", &p, &[&p, &p]);
    assert_eq!(verdict(&report, CheckId::ArmsAway), Verdict::Fail);
    let m = message(&report, CheckId::ArmsAway);
    assert!(m.contains("A-pose"), "{m}");
    assert_others_pass(&report, Some(CheckId::ArmsAway));
}

/// The committed 320×240 session with camera 0 (the merge's default fixed
/// camera) removed from shot 0 as a capture records it (no frame entry, the
/// camera listed in `missing`): replay merges the five others with camera
/// 1 held still, fits, and says so in the warnings and fit.json.
#[test]
fn a_session_missing_one_camera_still_fits_with_a_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("lowres-320-no-cam0");
    copy_dir(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/lowres-320"),
        &dir,
    );
    let manifest_file = dir.join("session.json");
    let mut m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&manifest_file).unwrap()).unwrap();
    let shot = &mut m["shots"][0];
    let frames = shot["frames"].as_array_mut().unwrap();
    let file = frames[0]["file"].as_str().unwrap().to_string();
    assert_eq!(frames[0]["camera"], 0);
    frames.remove(0);
    shot["complete"] = serde_json::json!(false);
    shot["missing"] = serde_json::json!([0]);
    std::fs::write(&manifest_file, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
    std::fs::remove_file(dir.join(file)).unwrap();

    let model = scanbooth::model::Model::embedded_default().unwrap();
    let out = tmp.path().join("out");
    let report = scanbooth::replay::replay_session(&dir, model, &out, &Default::default()).unwrap();
    let w = report.warnings.join("\n");
    assert!(
        w.contains("camera 0 missing from shot 0: the fit uses 5 of 6 views; the region it sees is estimated"),
        "{w}"
    );
    assert!(
        w.contains("fixed camera 0 missing from shot 0: camera 1 was held still instead"),
        "{w}"
    );
    assert_eq!(report.merge.as_ref().unwrap().fixed_camera, 1);
    assert_eq!(report.merge.as_ref().unwrap().cameras.len(), 5);
    // The gate names the camera too.
    let q = report.quality.as_ref().unwrap();
    assert_eq!(verdict(q, CheckId::CamerasClear), Verdict::Fail);
    assert!(message(q, CheckId::CamerasClear).contains("camera 0 sent no usable frame"));
    assert!(
        w.contains("RETAKE: no camera blocked: camera 0 sent no usable frame"),
        "{w}"
    );
    let fit: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["missing_cameras"], serde_json::json!([0]));
    assert_eq!(fit["input"]["fixed_camera"], 1);
    assert_eq!(fit["quality"]["passed"], false);
    assert!(fit["warnings"].as_array().unwrap().iter().any(|x| {
        x.as_str()
            .unwrap()
            .starts_with("camera 0 missing from shot 0")
    }));
    // Accuracy: the full 320×240 session reaches 16.5 mm (docs/replay.md).
    let mean = per_vertex_mean_mm(&out.join("body.ply"), &dir.join("ground_truth/body.ply"));
    eprintln!("5 of 6 views: per-vertex mean distance to the ground truth {mean:.2} mm");
    assert!(mean < 20.0, "{mean:.2} mm");
}
