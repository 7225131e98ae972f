//! One bad camera degrades a replay, never stops it: the committed 320×240
//! session with one camera broken in each way a booth meets (a `depth_scale`
//! 10× or 5× off in the rig file, a lens cap, a camera turned away) is merged
//! from the five others, with the camera named and its likely cause in the
//! warning; the merge is exactly the one of the session with that camera
//! removed, so the fit is too. With four cameras broken, the replay stops
//! with exit 2 naming each. The screen's rules: docs/replay.md "Bad cameras".

use std::path::{Path, PathBuf};

mod common;
use common::{copy_dir, per_vertex_mean_mm};
use std::process::Command;

use scanbooth::io::depth_png::{DepthImage, encode_depth_png};
use scanbooth::io::session::Session;
use scanbooth::register::multiview::{PartialMerge, Unusable, merge_session_available};
use serde_json::{Value, json};

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/lowres-320")
}

/// How a camera is broken.
#[derive(Debug, Clone, Copy)]
enum Break {
    /// The rig file's `depth_scale` multiplied by this factor.
    DepthScale(f64),
    /// Every pixel of its frame without depth (a lens cap on a
    /// structured-light or time-of-flight sensor).
    LensCap,
    /// Its `camera_to_world` turned by 70° about the vertical through the
    /// camera: the rig file no longer says where it looks.
    Turned,
    /// Its frame removed from the shot, as a capture records a camera that
    /// sent nothing (the reference the others are compared with).
    Removed,
}

fn read_manifest(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("session.json")).unwrap()).unwrap()
}

/// A copy of the fixture in `tmp/name` with `camera` broken in each way
/// of `breaks`.
fn broken(tmp: &Path, name: &str, cameras: &[u16], how: Break) -> PathBuf {
    let dir = tmp.join(name);
    copy_dir(&fixture(), &dir);
    let mut m = read_manifest(&dir);
    for &camera in cameras {
        let c = usize::from(camera);
        assert_eq!(m["rig"]["cameras"][c]["id"], camera);
        match how {
            Break::DepthScale(f) => {
                let s = m["rig"]["cameras"][c]["depth_scale"].as_f64().unwrap();
                m["rig"]["cameras"][c]["depth_scale"] = json!(s * f);
            }
            Break::LensCap => {
                let frame = &mut m["shots"][0]["frames"][c];
                assert_eq!(frame["camera"], camera);
                let file = dir.join(frame["file"].as_str().unwrap());
                let (w, h) = (
                    m["rig"]["cameras"][c]["width"].as_u64().unwrap() as u32,
                    m["rig"]["cameras"][c]["height"].as_u64().unwrap() as u32,
                );
                let png = encode_depth_png(&DepthImage::new(w, h)).unwrap();
                std::fs::write(&file, &png).unwrap();
                m["shots"][0]["frames"][c]["crc32"] = json!(crc32fast::hash(&png));
            }
            Break::Turned => {
                let rows = &mut m["rig"]["cameras"][c]["camera_to_world"];
                let (s, co) = 70f64.to_radians().sin_cos();
                let r: Vec<Vec<f64>> = (0..3)
                    .map(|i| {
                        (0..4)
                            .map(|j| rows[i][j].as_f64().unwrap())
                            .collect::<Vec<f64>>()
                    })
                    .collect();
                // R' = Ry(70°)·R, the centre kept.
                for j in 0..3 {
                    let (x, z) = (r[0][j], r[2][j]);
                    rows[0][j] = json!(co * x + s * z);
                    rows[2][j] = json!(-s * x + co * z);
                }
            }
            Break::Removed => {
                let shot = &mut m["shots"][0];
                let frames = shot["frames"].as_array_mut().unwrap();
                let i = frames.iter().position(|f| f["camera"] == camera).unwrap();
                let file = frames.remove(i)["file"].as_str().unwrap().to_string();
                std::fs::remove_file(dir.join(file)).unwrap();
                shot["complete"] = json!(false);
                let mut missing: Vec<u64> = shot["missing"]
                    .as_array()
                    .map(|a| a.iter().filter_map(Value::as_u64).collect())
                    .unwrap_or_default();
                missing.push(u64::from(camera));
                shot["missing"] = json!(missing);
            }
        }
    }
    std::fs::write(
        dir.join("session.json"),
        serde_json::to_vec_pretty(&m).unwrap(),
    )
    .unwrap();
    dir
}

fn merge(dir: &Path) -> PartialMerge {
    let session = Session::open(dir).unwrap();
    merge_session_available(&session, 0, &Default::default(), &Default::default(), 0).unwrap()
}

#[test]
fn each_broken_camera_is_left_out_and_the_merge_is_the_one_without_it() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = merge(&broken(tmp.path(), "removed", &[1], Break::Removed));
    assert_eq!(reference.missing.len(), 1);
    assert_eq!(reference.missing[0].unusable, None);
    let cases = [
        (
            Break::DepthScale(10.0),
            "depths are 10× too small",
            "check depth_scale in the rig file (it says 10000 raw units per metre)",
        ),
        (
            Break::DepthScale(0.2),
            "depths are 5× too large",
            "check depth_scale in the rig file (it says 200 raw units per metre)",
        ),
        (
            Break::LensCap,
            "its image holds no depth (0.0 % of the pixels): a lens cap",
            "uncover it or check its cable",
        ),
        (
            Break::Turned,
            "its view keeps",
            "the camera has moved or turned, or its camera_to_world in the rig file is wrong; run `scanbooth rig check`",
        ),
    ];
    for (i, (how, cause, fix)) in cases.into_iter().enumerate() {
        let merged = merge(&broken(tmp.path(), &format!("case{i}"), &[1], how));
        assert_eq!(merged.missing.len(), 1, "{how:?}: {:?}", merged.missing);
        let m = &merged.missing[0];
        assert_eq!(m.camera, 1, "{how:?}");
        assert!(m.unusable.is_some(), "{how:?}");
        assert!(m.reason.starts_with(cause), "{how:?}: {}", m.reason);
        assert!(m.reason.contains(fix), "{how:?}: {}", m.reason);
        if let Break::DepthScale(_) = how {
            assert!(matches!(m.unusable, Some(Unusable::DepthScale { .. })));
        }
        assert_eq!(merged.output.report.cameras.len(), 5, "{how:?}");
        assert_eq!(
            merged.output.cloud.positions, reference.output.cloud.positions,
            "{how:?}: the merge differs from the one without camera 1"
        );
    }
    // A sound shot leaves nobody out.
    assert!(merge(&fixture()).missing.is_empty());
}

fn scanbooth(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_replay_with_a_wrong_depth_scale_exits_0_names_the_camera_and_fits_as_without_it() {
    let tmp = tempfile::tempdir().unwrap();
    let session = broken(tmp.path(), "scale", &[1], Break::DepthScale(10.0));
    let out = tmp.path().join("out");
    let run = scanbooth(&[
        "replay".as_ref(),
        session.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(0), "{stdout}\n{stderr}");
    let said = format!("{stdout}\n{stderr}");
    assert!(
        said.contains("camera 1: depths are 10× too small"),
        "the warning names the camera and the cause:\n{said}"
    );
    let fit: Value = serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["missing_cameras"], json!([1]));
    assert_eq!(
        fit["cameras_left_out"][0]["unusable"]["cause"],
        "depth_scale"
    );
    // The same session with camera 1 removed, replayed by the library.
    let removed = broken(tmp.path(), "removed", &[1], Break::Removed);
    let model = scanbooth::model::Model::embedded_default().unwrap();
    let out_removed = tmp.path().join("out-removed");
    scanbooth::replay::replay_session(&removed, model, &out_removed, &Default::default()).unwrap();
    let truth = session.join("ground_truth/body.ply");
    let broken_mm = per_vertex_mean_mm(&out.join("body.ply"), &truth);
    let removed_mm = per_vertex_mean_mm(&out_removed.join("body.ply"), &truth);
    eprintln!("per-vertex mean: camera 1 broken {broken_mm:.2} mm, removed {removed_mm:.2} mm");
    assert!(
        broken_mm <= 1.5 * removed_mm,
        "{broken_mm:.2} mm against {removed_mm:.2} mm"
    );
}

#[test]
fn four_broken_cameras_stop_the_replay_with_exit_2_naming_each() {
    let tmp = tempfile::tempdir().unwrap();
    let session = broken(tmp.path(), "four", &[0, 2, 3, 5], Break::LensCap);
    let out = tmp.path().join("out");
    let run = scanbooth(&[
        "replay".as_ref(),
        session.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("only 2 of 6 cameras are usable; a body needs at least 3: camera 0: its image holds no depth"),
        "{stderr}"
    );
    for camera in [0, 2, 3, 5] {
        assert!(
            stderr.contains(&format!("camera {camera}: its image holds no depth")),
            "{stderr}"
        );
    }
    assert!(!out.join("fit.json").exists());
}
