//! `scanbooth capture` end to end with the simulated rig: six cameras at
//! 30 fps for 5 s, a camera that disconnects, and the process killed with
//! SIGKILL mid-capture, then `scanbooth merge` on a captured session.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use scanbooth::acquire::{FrameSource, Pacing, Poll, ReplaySource};
use scanbooth::io::session::{CameraEventKind, Session, SessionStatus};

/// The captures run one at a time: each one is six camera threads plus
/// persistence against real fsyncs, and two of them at once on a 2-core
/// machine would test the machine, not the pipeline.
static ONE_CAPTURE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_CAPTURE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

fn body() -> String {
    root()
        .join("fixtures/sessions/demo/ground_truth/body.ply")
        .display()
        .to_string()
}

fn rig_320() -> String {
    root()
        .join("calib/booth6-320x240.json")
        .display()
        .to_string()
}

fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Every frame of every camera through a replay source: count and
/// strictly increasing timestamps per camera.
fn replay_all(dir: &Path) -> Vec<(u16, Vec<u64>)> {
    let source = Box::new(ReplaySource::open(dir, Pacing::AsFastAsPossible).unwrap());
    let mut out = Vec::new();
    for mut stream in source.into_streams().unwrap() {
        let camera = stream.camera();
        let mut stamps = Vec::new();
        loop {
            match stream.poll(Duration::from_millis(50)).unwrap() {
                Poll::Frame(f) => stamps.push(f.timestamp_ns),
                Poll::Pending => {}
                Poll::End => break,
            }
        }
        out.push((camera, stamps));
    }
    out
}

/// The shots of `session`'s manifest that list a frame of `camera`.
fn frames_listed(session: &Session, camera: u16) -> usize {
    session
        .manifest()
        .shots
        .iter()
        .filter(|s| s.frames.iter().any(|f| f.camera == camera))
        .count()
}

#[test]
fn six_cameras_at_30_fps_for_5_s_persist_every_frame() {
    let _one = serial();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("session");
    let o = bin()
        .args(["capture", "--rig", &rig_320(), "--simulate", &body()])
        .args([
            "--fps",
            "30",
            "--seconds",
            "5",
            "--json",
            "--no-fit",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let session = Session::open(&dir).unwrap();
    assert!(session.verified());
    assert_eq!(session.manifest().status, SessionStatus::Complete);
    // 5 s of capture time (frame timestamps) at 30 fps: 150 frame slots,
    // plus the one at the boundary when its jitter puts it inside. Counted
    // by timestamps, so a loaded machine that delivers late loses none.
    let shots = session.shot_count();
    let kept_up = report["persistence_kept_up"] == true;
    let dropped: u64 = report["cameras"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["dropped"].as_u64().unwrap())
        .sum();
    if report["backstop_hit"] == true {
        // A machine so loaded that the simulated cameras could not render
        // 5 s of frames within the wall-clock backstop (2·5 + 2 s): the
        // report must say so, and every delivered frame is still accounted
        // for below.
        assert!(shots < 150, "backstop reported with {shots} shots");
        assert!(
            report["wall_time_ms"].as_f64().unwrap() >= 12_000.0,
            "{report}"
        );
    } else if !kept_up {
        // A disk that could not take 180 fsynced frames a second (seen once
        // under CI load: 143 shots): frames were dropped after the 100 ms
        // backpressure wait, never silently — the report says so and counts
        // them, the session records `dropped_frames` events, and every
        // frame is accounted for below.
        assert!(dropped > 0, "not kept up without drops: {report}");
        assert!(
            shots <= 151 && shots as u64 + dropped >= 150,
            "{shots} shots, {dropped} dropped"
        );
        assert!(
            session
                .manifest()
                .camera_events
                .iter()
                .any(|e| e.kind == scanbooth::io::session::CameraEventKind::DroppedFrames),
            "no dropped_frames event"
        );
        eprintln!("persistence did not keep up on this machine: {dropped} frames dropped");
    } else {
        assert!((150..=151).contains(&shots), "{shots} shots: {report}");
    }
    if kept_up {
        assert!(session.manifest().shots.iter().all(|s| s.complete));
    }
    for cam in report["cameras"].as_array().unwrap() {
        if kept_up {
            assert_eq!(cam["dropped"], 0, "{cam}");
        }
        assert_eq!(cam["lost"], 0, "{cam}");
        assert_eq!(cam["discarded"], 0, "{cam}");
        // Every frame received is persisted, dropped (counted) or came
        // after the capture time.
        let received = cam["received"].as_u64().unwrap();
        let persisted = cam["persisted"].as_u64().unwrap();
        let after = cam["after_limit"].as_u64().unwrap();
        let cam_dropped = cam["dropped"].as_u64().unwrap();
        assert_eq!(received, persisted + after + cam_dropped, "{cam}");
        if kept_up {
            assert_eq!(persisted, shots as u64, "{cam}");
        }
    }
    // The simulated rig draws fresh sensor noise per frame: the gate's
    // "standing still" compares the last two shots of the still body and
    // reads the sensor's noise floor (per camera 3.2-3.7 mm in five 5 s
    // captures, 2026-12-22), not the 0.0 mm of frames that repeat the first.
    let still = report["quality"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["id"] == "standing_still")
        .unwrap();
    assert_eq!(still["verdict"], "pass", "{still}");
    let figures = still["figures"].as_array().unwrap();
    assert!(!figures.is_empty(), "{still}");
    let values: Vec<String> = figures
        .iter()
        .map(|f| format!("{:.2}", f["value"].as_f64().unwrap()))
        .collect();
    eprintln!("standing still, per camera (mm): {}", values.join(", "));
    for f in figures {
        let mm = f["value"].as_f64().unwrap();
        assert!((1.0..=6.0).contains(&mm), "{f}");
    }
    for (camera, stamps) in replay_all(&dir) {
        let listed = frames_listed(&session, camera);
        assert_eq!(stamps.len(), listed, "camera {camera}");
        assert!(
            stamps.windows(2).all(|w| w[0] < w[1]),
            "camera {camera}: timestamps not increasing"
        );
        if !kept_up {
            continue; // dropped frames leave gaps in the 30 fps spacing
        }
        assert_eq!(stamps.len(), shots, "camera {camera}");
        // 30 fps: consecutive frames 33.3 ms apart within the jitter clamp.
        for w in stamps.windows(2) {
            let dt = w[1] - w[0];
            assert!(
                (20_000_000..=47_000_000).contains(&dt),
                "camera {camera}: {dt} ns"
            );
        }
    }
}

#[test]
fn a_disconnecting_camera_is_named_in_the_session_from_its_shot() {
    let _one = serial();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("session");
    let o = bin()
        .args(["capture", "--rig", &rig_320(), "--simulate", &body()])
        .args(["--shots", "40", "--fault", "disconnect:2@15", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let session = Session::open(&dir).unwrap();
    let m = session.manifest();
    assert_eq!(m.status, SessionStatus::Complete);
    assert_eq!(m.shots.len(), 40);
    let events: Vec<_> = m
        .camera_events
        .iter()
        .filter(|e| e.kind == CameraEventKind::Disconnected)
        .collect();
    assert_eq!(events.len(), 1, "{:?}", m.camera_events);
    assert_eq!((events[0].camera, events[0].at_shot), (2, 15));
    for shot in &m.shots {
        let has_2 = shot.frames.iter().any(|f| f.camera == 2);
        assert_eq!(has_2, shot.index < 15, "shot {}", shot.index);
        assert_eq!(
            shot.missing.contains(&2),
            shot.index >= 15,
            "shot {}",
            shot.index
        );
    }
    // The summary tells the operator.
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.lines()
            .any(|l| l.contains("camera 2") && l.contains("disconnected")),
        "{out}"
    );
    // After persisting, the last complete shot (14: camera 2 is gone from
    // shot 15 on) was gated and fitted into SESSION/outputs/, which the
    // session reader ignores (the session still verifies, nothing unlisted).
    assert!(out.contains("fit of shot 14:"), "{out}");
    assert!(out.lines().any(|l| l.starts_with("quality: ")), "{out}");
    let outputs = dir.join("outputs");
    for f in [
        "body.ply",
        "body.glb",
        "fit.json",
        "measurements.csv",
        "preview.png",
        "report.html",
    ] {
        assert!(
            outputs.join(f).is_file(),
            "{f} missing in {}",
            outputs.display()
        );
    }
    let fit: serde_json::Value =
        serde_json::from_slice(&std::fs::read(outputs.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["input"]["shot"], 14, "{}", fit["input"]);
    assert!(
        fit["quality"]["checks"]
            .as_array()
            .is_some_and(|c| c.len() == 4)
    );
    let reopened = Session::open(&dir).unwrap();
    assert!(reopened.verified());
    assert_eq!(reopened.unlisted_files(), 0);
}

#[test]
fn sigkill_mid_capture_leaves_a_valid_replayable_session_and_merge_works() {
    let _one = serial();
    let tmp = tempfile::tempdir().unwrap();
    // Seeded kill moments between 0.6 s and 2.4 s after start.
    for (k, delay_ms) in [600u64, 1500, 2400].into_iter().enumerate() {
        let dir = tmp.path().join(format!("killed{k}"));
        let mut child = bin()
            .args(["capture", "--rig", &rig_320(), "--simulate", &body()])
            .args(["--seconds", "30", "--out"])
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let started = Instant::now();
        while started.elapsed() < Duration::from_millis(delay_ms) {
            std::thread::sleep(Duration::from_millis(10));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        // Killed before the first manifest: no session yet, which is valid.
        if !dir.join("session.json").exists() {
            continue;
        }
        let session = Session::open(&dir).unwrap();
        assert!(session.verified());
        assert_eq!(session.manifest().status, SessionStatus::Recording);
        let listed = session.shot_count();
        // Every listed frame reads back (CRC-checked) through a replay.
        for (camera, stamps) in replay_all(&dir) {
            assert_eq!(
                stamps.len(),
                frames_listed(&session, camera),
                "camera {camera}"
            );
        }
        if k == 2 {
            assert!(listed > 0, "nothing persisted in 2.4 s");
            let out = tmp.path().join("merged.ply");
            let o = bin()
                .arg("merge")
                .arg(&dir)
                .arg("--out")
                .arg(&out)
                .output()
                .unwrap();
            assert_eq!(o.status.code(), Some(0), "{}", text(&o));
            let cloud = scanbooth::io::ply::read_ply(&out).unwrap().cloud;
            assert!(cloud.positions.len() > 10_000, "{}", cloud.positions.len());
            assert_eq!(
                cloud.camera_ids.map(|c| c.len()),
                Some(cloud.positions.len())
            );
            let report: serde_json::Value =
                serde_json::from_slice(&std::fs::read(out.with_extension("json")).unwrap())
                    .unwrap();
            assert_eq!(report["cameras"].as_array().unwrap().len(), 6);
        }
    }
}
