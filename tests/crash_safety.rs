//! Crash safety of the session writer: a child process writing a session is
//! killed with SIGKILL at seeded random moments; after every kill the
//! reader must find a valid session (or none yet, if the kill came before
//! the first manifest), and every frame it lists must read back bit-exact.
//!
//! The child is this very test binary, re-executed to run only
//! `crash_child_writer_helper` with `SCANBOOTH_CRASH_CHILD=<dir>` set.

mod common;
use common::SplitMix as Rng;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use scanbooth::calib::Rig;
use scanbooth::io::depth_png::{ColorImage, DepthImage};
use scanbooth::io::session::{Session, SessionError, SessionStatus, SessionWriter, ShotFrame};

const CHILD_DIR_VAR: &str = "SCANBOOTH_CRASH_CHILD";
const CHILD_CAMS_VAR: &str = "SCANBOOTH_CRASH_CAMS";
const W: u32 = 64;
const H: u32 = 48;

fn rig(n: u16) -> Rig {
    common::small_rig(n, W, H, 60.0)
}

/// The deterministic depth frame of (shot, camera).
fn depth(shot: usize, cam: u16) -> DepthImage {
    let mut rng = Rng(0xD0 ^ ((shot as u64) << 20) ^ u64::from(cam));
    DepthImage::from_data(W, H, (0..W * H).map(|_| rng.next_u64() as u16).collect())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The deterministic colour frame of (shot, camera 0).
fn color(shot: usize) -> ColorImage {
    let mut rng = Rng(0xC0 ^ ((shot as u64) << 20));
    ColorImage::from_rgb(W, H, (0..W * H * 3).map(|_| rng.next_u64() as u8).collect())
        .unwrap_or_else(|e| panic!("{e}"))
}

fn timestamp(shot: usize, cam: u16) -> u64 {
    5_000_000 + shot as u64 * 33_000_000 + u64::from(cam)
}

/// Writes shots `0..shots` (colour on camera 0) into a new session at `dir`.
fn write_shots(dir: &Path, cams: u16, shots: usize) -> SessionWriter {
    let mut w = SessionWriter::create(dir, &rig(cams), "crash").unwrap_or_else(|e| panic!("{e}"));
    for s in 0..shots {
        let depths: Vec<DepthImage> = (0..cams).map(|c| depth(s, c)).collect();
        let col = color(s);
        let frames: Vec<ShotFrame<'_>> = depths
            .iter()
            .zip(0u16..)
            .map(|(d, c)| ShotFrame {
                camera: c,
                depth: d,
                color: (c == 0).then_some(&col),
                timestamp_ns: timestamp(s, c),
            })
            .collect();
        assert_eq!(w.add_shot(&frames).unwrap_or_else(|e| panic!("{e}")), s);
    }
    w
}

/// Opens `dir` and checks every listed frame against its regenerated
/// original; returns the session (or `None` if no manifest exists yet).
fn check_session(dir: &Path, cams: u16) -> Option<Session> {
    let s = match Session::open(dir) {
        Ok(s) => s,
        Err(SessionError::NoManifest { .. }) => return None,
        Err(SessionError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            return None;
        }
        Err(e) => panic!("torn session after kill: {e}"),
    };
    assert_eq!(s.manifest().cameras, (0..cams).collect::<Vec<_>>());
    for shot in 0..s.shot_count() {
        assert!(s.manifest().shots[shot].complete);
        for cam in 0..cams {
            assert_eq!(
                s.frame(shot, cam).unwrap_or_else(|e| panic!("{e}")),
                depth(shot, cam),
                "shot {shot} cam {cam}"
            );
            assert_eq!(
                s.frame_entry(shot, cam).map(|f| f.timestamp_ns),
                Some(timestamp(shot, cam))
            );
        }
        assert_eq!(
            s.color(shot, 0).unwrap_or_else(|e| panic!("{e}")),
            Some(color(shot))
        );
    }
    Some(s)
}

/// In helper mode (env var set by the parent) this is the child writer: it
/// writes shots until killed. Otherwise it is an ordinary test: 3 shots
/// written and read back bit-exact.
#[test]
fn crash_child_writer_helper() {
    if let Ok(dir) = std::env::var(CHILD_DIR_VAR) {
        let cams: u16 = std::env::var(CHILD_CAMS_VAR)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(3);
        // Far more shots than fit before the parent's kill.
        let w = write_shots(Path::new(&dir), cams, 10_000);
        w.finish(SessionStatus::Complete)
            .unwrap_or_else(|e| panic!("{e}"));
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    let m = write_shots(&dir, 4, 3)
        .finish(SessionStatus::Complete)
        .unwrap();
    let s = check_session(&dir, 4).unwrap();
    assert_eq!((s.shot_count(), s.manifest()), (3, &m));
}

/// Whether the session's manifest exists and lists at least one shot.
fn manifest_lists_a_shot(dir: &std::path::Path) -> bool {
    std::fs::read(dir.join("session.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v["shots"].as_array().map(|a| !a.is_empty()))
        .unwrap_or(false)
}

#[test]
fn sigkill_at_random_points_never_tears_a_session() {
    const KILLS: usize = 100;
    let exe = std::env::current_exe().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Rng(0x5EED);
    let (mut none_yet, mut with_shots, mut total_shots, mut temp_left, mut unlisted_left) =
        (0, 0, 0, 0, 0);
    let start = Instant::now();
    for kill in 0..KILLS {
        let cams = 2 + rng.below(5) as u16;
        let delay = Duration::from_micros(rng.below(50_000) as u64);
        let dir = tmp.path().join(format!("kill{kill:02}"));
        let mut child = Command::new(&exe)
            .args([
                "crash_child_writer_helper",
                "--exact",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_DIR_VAR, &dir)
            .env(CHILD_CAMS_VAR, cams.to_string())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        if kill % 2 == 1 {
            // Odd kills count the delay from the first acknowledged shot, so
            // that on a slow or loaded machine kills still land while shots
            // are being written (the manifest is replaced atomically, so a
            // poll sees either the old or the new one).
            let waiting = Instant::now();
            while !manifest_lists_a_shot(&dir) && waiting.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        std::thread::sleep(delay);
        child.kill().unwrap(); // SIGKILL
        let status = child.wait().unwrap();
        assert!(
            !status.success(),
            "kill {kill}: the child finished before it was killed; raise its shot count"
        );
        match check_session(&dir, cams) {
            None => none_yet += 1,
            Some(s) => {
                with_shots += usize::from(s.shot_count() > 0);
                total_shots += s.shot_count();
                temp_left += s.temp_files();
                unlisted_left += s.unlisted_files();
            }
        }
    }
    eprintln!(
        "crash safety: {KILLS} kills in {:.1} s: {none_yet} before the first manifest, {with_shots} with shots \
         ({total_shots} shots verified bit-exact), {temp_left} torn temp files and {unlisted_left} \
         unacknowledged frames left by kills mid-write (all ignored by the reader)",
        start.elapsed().as_secs_f64()
    );
    // The kills must have landed while shots were being written, not only at start-up.
    assert!(
        with_shots >= KILLS / 2,
        "only {with_shots} of {KILLS} kills came after a shot was written"
    );
}
