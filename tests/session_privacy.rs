//! `scanbooth session purge|anonymize`: a purge removes
//! every file of the session and of the named outputs (and refuses a folder
//! that is not a session), an anonymised copy keeps the depth frames
//! bit-exact and drops colour frames and identifying metadata.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use scanbooth::calib::booth::booth6;
use scanbooth::io::depth_png::{ColorImage, DepthImage};
use scanbooth::io::session::{
    CameraEvent, CameraEventKind, Session, SessionStatus, SessionWriter, ShotFrame,
};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A 3-shot session of six 8×6 cameras with colour frames on camera 1 and a
/// camera event, id `jane-doe-2026-12-14`.
fn customer_session(dir: &Path) {
    let rig = booth6(8, 6);
    let mut w = SessionWriter::create(dir, &rig, "jane-doe-2026-12-14").unwrap();
    for shot in 0..3u64 {
        let depths: Vec<DepthImage> = (0..6u16)
            .map(|c| {
                DepthImage::from_data(
                    8,
                    6,
                    (0..48)
                        .map(|i| 1000 + i as u16 * 7 + c * 3 + shot as u16)
                        .collect(),
                )
                .unwrap()
            })
            .collect();
        let color = ColorImage {
            width: 8,
            height: 6,
            rgb: vec![200; 8 * 6 * 3],
        };
        let frames: Vec<ShotFrame<'_>> = (0..6u16)
            .map(|c| ShotFrame {
                camera: c,
                depth: &depths[c as usize],
                color: (c == 1).then_some(&color),
                timestamp_ns: 5_000_000_000_000 + shot * 33_333_333 + u64::from(c) * 1000,
            })
            .collect();
        w.add_shot(&frames).unwrap();
        if shot == 1 {
            w.add_camera_event(CameraEvent {
                camera: 4,
                kind: CameraEventKind::Stalled,
                at_shot: 2,
                at_ns: 5_000_000_050_000,
            })
            .unwrap();
        }
    }
    w.finish(SessionStatus::Complete).unwrap();
}

fn files_below(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files_below(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn purge_without_yes_removes_nothing_and_with_yes_removes_session_and_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let session = tmp.path().join("s");
    customer_session(&session);
    let outputs = tmp.path().join("out");
    std::fs::create_dir_all(outputs.join("sub")).unwrap();
    std::fs::write(outputs.join("fit.json"), b"{\"person\": 1}").unwrap();
    std::fs::write(outputs.join("sub/body.ply"), vec![7u8; 5000]).unwrap();
    let keep = tmp.path().join("keep.txt");
    std::fs::write(&keep, b"not the customer's").unwrap();
    std::os::unix::fs::symlink(&keep, outputs.join("link")).unwrap();
    let before = files_below(&session).len();
    assert_eq!(before, 1 + 18 + 3); // manifest, 18 depth, 3 colour

    let o = bin()
        .args(["session", "purge"])
        .arg(&session)
        .arg("--outputs")
        .arg(&outputs)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("nothing removed"), "{stdout}");
    assert!(stdout.contains("000002.depth.png"), "{stdout}");
    assert_eq!(files_below(&session).len(), before);

    let o = bin()
        .args(["session", "purge", "--yes", "--json"])
        .arg(&session)
        .arg("--outputs")
        .arg(&outputs)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["files"], 22 + 2, "{report}");
    assert_eq!(report["links"], 1, "{report}");
    assert_eq!(report["dirs"], 1 + 6 + 2, "{report}");
    assert!(!session.exists());
    assert!(!outputs.exists());
    // The link was removed, not followed.
    assert_eq!(std::fs::read(&keep).unwrap(), b"not the customer's");
}

#[test]
fn purge_refuses_a_folder_that_is_not_a_session() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("photos");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("session.json"), br#"{"format": "holiday"}"#).unwrap();
    let o = bin()
        .args(["session", "purge", "--yes"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("session.json: field `format` is \"holiday\""),
        "{stderr}"
    );
    assert!(dir.join("session.json").exists());
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = bin()
        .args(["session", "purge", "--yes"])
        .arg(&empty)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(empty.exists());
}

#[test]
fn purge_overwrites_before_unlinking() {
    // The library call on a session whose frame is also hard-linked
    // elsewhere: the other name sees the zeros, proof the blocks were
    // overwritten before the unlink.
    let tmp = tempfile::tempdir().unwrap();
    let session = tmp.path().join("s");
    customer_session(&session);
    let frame = session.join("cam0/000000.depth.png");
    let len = std::fs::metadata(&frame).unwrap().len();
    let witness = tmp.path().join("witness");
    std::fs::hard_link(&frame, &witness).unwrap();
    let report = scanbooth::io::session::privacy::purge(&session, &[]).unwrap();
    assert_eq!(report.files, 22);
    assert!(!session.exists());
    let left = std::fs::read(&witness).unwrap();
    assert_eq!(left.len() as u64, len);
    assert!(left.iter().all(|&b| b == 0));
}

#[test]
fn anonymized_copy_keeps_depth_bit_exact_and_drops_identity() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("s");
    customer_session(&src);
    std::fs::create_dir(src.join("ground_truth")).unwrap();
    std::fs::write(src.join("ground_truth/notes.txt"), b"Jane Doe, 555-0100").unwrap();
    // The parent folder does not exist yet: anonymize makes it.
    let dst = tmp.path().join("outbox/shared");
    let o = bin()
        .args(["session", "anonymize", "--json"])
        .arg(&src)
        .arg("--out")
        .arg(&dst)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["shots"], 3);
    assert_eq!(report["depth_frames"], 18);
    assert_eq!(report["color_frames_dropped"], 3);
    assert_eq!(report["unlisted_not_copied"], 1);

    let a = Session::open(&src).unwrap();
    let b = Session::open(&dst).unwrap();
    assert!(b.verified());
    let (ma, mb) = (a.manifest(), b.manifest());
    assert_eq!(mb.id, "anonymous");
    assert_eq!(mb.created, format!("{}T00:00:00Z", &ma.created[..10]));
    assert_eq!(mb.status, SessionStatus::Complete);
    assert_eq!(mb.shots.len(), 3);
    for (sa, sb) in ma.shots.iter().zip(&mb.shots) {
        for (fa, fb) in sa.frames.iter().zip(&sb.frames) {
            assert_eq!(fa.camera, fb.camera);
            assert_eq!(
                a.frame(sa.index, fa.camera).unwrap(),
                b.frame(sb.index, fb.camera).unwrap()
            );
            assert!(fb.color.is_none());
            // Rebased to start at 1 s, intervals kept.
            assert_eq!(
                fb.timestamp_ns,
                fa.timestamp_ns - 5_000_000_000_000 + 1_000_000_000
            );
        }
    }
    assert_eq!(mb.camera_events.len(), 1);
    assert_eq!(mb.camera_events[0].at_ns, 1_000_050_000);
    assert_eq!(mb.camera_events[0].at_shot, 2);
    for cam in &mb.rig.cameras {
        assert_eq!(cam.serial, format!("cam{}", cam.id));
        assert_eq!(cam.device, "");
    }
    // No trace of the name anywhere in the copy.
    for f in files_below(&dst) {
        let bytes = std::fs::read(&f).unwrap();
        assert!(
            !String::from_utf8_lossy(&bytes).contains("jane"),
            "{}",
            f.display()
        );
        assert!(!f.to_string_lossy().contains("color"), "{}", f.display());
    }
}
