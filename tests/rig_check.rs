//! `scanbooth rig check`: synthetic empty-booth sessions,
//! healthy and with one camera broken, checked through the replay source;
//! verdicts asserted per camera. Then the binary: exit codes, JSON, a bad
//! rig file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use scanbooth::acquire::{Pacing, ReplaySource};
use scanbooth::calib::Rig;
use scanbooth::calib::booth::booth6;
use scanbooth::geom::TriMesh;
use scanbooth::health::{
    CheckKind, RigBreak, RigCheckOptions, RigCheckReport, Verdict, check_rig,
    write_empty_booth_session,
};
use scanbooth::synth::scan::{ScanOptions, write_synthetic_session};

const SHOTS: usize = 4;

fn rig() -> Rig {
    booth6(160, 120)
}

fn scan_options() -> ScanOptions {
    ScanOptions {
        seed: 7,
        shots: SHOTS,
        ..ScanOptions::default()
    }
}

/// Records the empty booth with `brk` and checks it against the recorded
/// (broken) rig.
fn check_broken(brk: Option<RigBreak>) -> RigCheckReport {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("empty");
    let manifest =
        write_empty_booth_session(&dir, "empty", &rig(), brk.as_ref(), &scan_options()).unwrap();
    let source = ReplaySource::open(&dir, Pacing::AsFastAsPossible).unwrap();
    check_rig(&manifest.rig, Box::new(source), &RigCheckOptions::default()).unwrap()
}

fn verdicts(report: &RigCheckReport) -> Vec<Verdict> {
    report.cameras.iter().map(|c| c.verdict).collect()
}

fn all_ok_but(report: &RigCheckReport, broken: u16) {
    for c in &report.cameras {
        if c.camera != broken {
            assert_eq!(c.verdict, Verdict::Ok, "camera {}: {report}", c.camera);
        }
    }
}

#[test]
fn healthy_empty_booth_every_camera_ok() {
    // The ordinary synthetic-session writer, with an empty mesh: the floor alone.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("healthy");
    let empty = TriMesh::new(Vec::new(), Vec::new());
    write_synthetic_session(&dir, "healthy", &rig(), &empty, None, &scan_options()).unwrap();
    let source = ReplaySource::open(&dir, Pacing::AsFastAsPossible).unwrap();
    let report = check_rig(&rig(), Box::new(source), &RigCheckOptions::default()).unwrap();
    assert_eq!(verdicts(&report), [Verdict::Ok; 6], "{report}");
    assert_eq!(report.verdict, Verdict::Ok);
    for c in &report.cameras {
        assert_eq!(c.frames, SHOTS, "camera {}", c.camera);
        let fps = c.fps.unwrap();
        assert!((fps - 30.0).abs() < 0.01, "camera {}: {fps}", c.camera);
        let floor = c.floor.as_ref().unwrap();
        assert!(floor.floor_height_m.abs() < 0.015, "{report}");
        assert!(floor.tilt_deg < 0.75, "{report}");
        assert!((floor.scale_ratio - 1.0).abs() < 0.02, "{report}");
        assert_eq!(
            c.finding(CheckKind::Overlap).map(|f| f.verdict),
            Some(Verdict::Ok),
            "{report}"
        );
    }
    // The rig predicts overlaps and the data measured them, all agreeing.
    let measured: Vec<_> = report
        .overlaps
        .iter()
        .filter(|p| p.agree.is_some())
        .collect();
    assert!(measured.len() >= 3, "{:?}", report.overlaps);
    assert!(
        measured.iter().all(|p| p.agree == Some(true)),
        "{:?}",
        report.overlaps
    );
}

#[test]
fn missing_camera_fails_with_no_frames_and_the_others_are_ok() {
    let report = check_broken(Some(RigBreak::Missing { camera: 3 }));
    let c = report.camera(3).unwrap();
    assert_eq!(c.verdict, Verdict::Fail, "{report}");
    assert_eq!(c.frames, 0);
    let f = c.finding(CheckKind::Streaming).unwrap();
    assert_eq!(f.verdict, Verdict::Fail);
    assert!(f.message.contains("no frames"), "{}", f.message);
    all_ok_but(&report, 3);
    assert_eq!(report.verdict, Verdict::Fail);
}

#[test]
fn depth_scale_ten_times_too_small_is_named_on_that_camera_only() {
    // The rig says 100 (10 mm units) where the camera reports 1 mm.
    let report = check_broken(Some(RigBreak::DepthScale {
        camera: 2,
        factor: 0.1,
    }));
    let c = report.camera(2).unwrap();
    assert_eq!(c.verdict, Verdict::Fail, "{report}");
    let f = c.finding(CheckKind::DepthUnits).unwrap();
    assert_eq!(f.verdict, Verdict::Fail);
    assert!(
        f.message.contains("depth_scale looks 10× too small")
            && f.message.contains("set depth_scale to 1000"),
        "{}",
        f.message
    );
    let ratio = c.floor.as_ref().unwrap().scale_ratio;
    assert!((ratio - 10.0).abs() < 0.5, "{ratio}");
    all_ok_but(&report, 2);
}

#[test]
fn depth_scale_five_times_too_large_is_named_on_that_camera_only() {
    let report = check_broken(Some(RigBreak::DepthScale {
        camera: 5,
        factor: 5.0,
    }));
    let c = report.camera(5).unwrap();
    assert_eq!(c.verdict, Verdict::Fail, "{report}");
    let f = c.finding(CheckKind::DepthUnits).unwrap();
    assert!(
        f.message.contains("depth_scale looks 5× too large")
            && f.message.contains("set depth_scale to 1000"),
        "{}",
        f.message
    );
    all_ok_but(&report, 5);
}

#[test]
fn camera_rotated_by_five_degrees_fails_with_the_angle() {
    for (camera, degrees) in [(1u16, 5.0), (4, -5.0)] {
        let report = check_broken(Some(RigBreak::Rotate { camera, degrees }));
        let c = report.camera(camera).unwrap();
        assert_eq!(c.verdict, Verdict::Fail, "{report}");
        let f = c.finding(CheckKind::Pose).unwrap();
        assert_eq!(f.verdict, Verdict::Fail, "{report}");
        assert!(
            f.message.contains("looks rotated by") && f.action.contains("calib refine"),
            "{f:?}"
        );
        let tilt = c.floor.as_ref().unwrap().tilt_deg;
        assert!((tilt - 5.0).abs() < 1.0, "camera {camera}: {tilt}°");
        // Depth units are still judged fine: the rotation keeps the distance.
        assert_eq!(
            c.finding(CheckKind::DepthUnits).map(|f| f.verdict),
            Some(Verdict::Ok)
        );
        all_ok_but(&report, camera);
    }
}

// ---- the binary ----

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

fn run(args: &[&str], cwd: &Path) -> Output {
    bin().args(args).current_dir(cwd).output().unwrap()
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn synth_empty(dir: &Path, name: &str, brk: Option<&str>) -> PathBuf {
    let rig = root().join("calib/booth6-160x120.json");
    let out = dir.join(name);
    let mut args = vec![
        "synth",
        "session",
        "--empty",
        "--rig",
        rig.to_str().unwrap(),
        "--shots",
        "3",
        "--out",
        out.to_str().unwrap(),
    ];
    if let Some(b) = brk {
        args.extend(["--break", b]);
    }
    let o = run(&args, dir);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

#[test]
fn binary_json_carries_per_camera_verdicts_and_exit_codes() {
    let tmp = tempfile::tempdir().unwrap();
    let healthy = synth_empty(tmp.path(), "healthy", None);
    let o = run(
        &[
            "rig",
            "check",
            "--session",
            healthy.to_str().unwrap(),
            "--json",
        ],
        tmp.path(),
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["verdict"], "ok");
    let cams = v["cameras"].as_array().unwrap();
    assert_eq!(cams.len(), 6);
    for (i, c) in cams.iter().enumerate() {
        assert_eq!(c["camera"], i as u64);
        assert_eq!(c["verdict"], "ok", "{c}");
        assert_eq!(c["frames"], 3);
    }

    let broken = synth_empty(tmp.path(), "missing", Some("missing:1"));
    let o = run(
        &["rig", "check", "--session", broken.to_str().unwrap()],
        tmp.path(),
    );
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("camera 1: fail: no frames"), "{text}");
    assert!(text.contains("rig: FAIL"), "{text}");
    // Every other camera's table row says ok.
    for cam in [0, 2, 3, 4, 5] {
        assert!(
            text.lines().any(|l| l
                .split_whitespace()
                .take(2)
                .eq([cam.to_string().as_str(), "ok"])),
            "camera {cam}: {text}"
        );
    }
}

#[test]
fn binary_bad_rig_file_exits_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let session = synth_empty(tmp.path(), "s", None);
    std::fs::write(
        tmp.path().join("bad-rig.json"),
        b"{\"version\": 1, \"name\": ",
    )
    .unwrap();
    let o = run(
        &[
            "rig",
            "check",
            "--rig",
            "bad-rig.json",
            "--session",
            session.to_str().unwrap(),
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad-rig.json"), "{err}");
    // A session folder that does not exist is bad input too, named.
    let o = run(
        &["rig", "check", "--session", "no-such-session"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such-session"));
    // A malformed --break is refused before anything is written.
    let o = run(
        &[
            "synth", "session", "--empty", "--break", "spin:1", "--out", "x",
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--break \"spin:1\""));
    assert!(!tmp.path().join("x").exists());
}
