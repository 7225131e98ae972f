//! Crash safety end to end: `scanbooth capture` killed
//! with SIGKILL at 100 seeded moments — while it renders the simulated
//! views, creates the session, or records — and every session left behind
//! is valid: it opens and verifies, every listed frame reads back through
//! its CRC, and a session with shots replays end to end (`scanbooth replay`:
//! merge, fit, outputs; every tenth one, to keep the test short).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use scanbooth::io::session::{Session, SessionStatus};

mod common;
use common::SplitMix;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

/// What a killed capture left: `None` when it died before its first
/// manifest (no session yet, which is valid), else the listed shot count.
fn check_left_behind(dir: &Path, what: &str) -> Option<usize> {
    if !dir.join("session.json").exists() {
        return None;
    }
    let session = Session::open(dir).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(session.verified(), "{what}");
    assert_eq!(
        session.manifest().status,
        SessionStatus::Recording,
        "{what}"
    );
    for shot in &session.manifest().shots {
        for f in &shot.frames {
            let depth = session
                .frame(shot.index, f.camera)
                .unwrap_or_else(|e| panic!("{what}: shot {} camera {}: {e}", shot.index, f.camera));
            assert_eq!((depth.width, depth.height), (160, 120), "{what}");
        }
    }
    Some(session.shot_count())
}

/// Counts of what the kills left: (no session, session without shots,
/// session with shots, merged).
type Tally = (usize, usize, usize, usize);

/// Kills `count` captures at seeded moments (stream `seed`) into `tmp`.
fn kill_captures(tmp: &Path, worker: usize, count: usize) -> Tally {
    let rig = root().join("calib/booth6-160x120.json");
    let body = root().join("fixtures/sessions/demo/ground_truth/body.ply");
    let mut rng = SplitMix(0x5161_4B11 + worker as u64);
    let (mut none, mut empty, mut with_shots, mut merged) = (0, 0, 0, 0);
    for k in 0..count {
        let delay = Duration::from_millis(30 + rng.below(870) as u64);
        let dir = tmp.join(format!("killed{worker}-{k}"));
        let mut child = bin()
            .args(["capture", "--rig", rig.to_str().unwrap()])
            .args(["--simulate", body.to_str().unwrap()])
            .args(["--seconds", "30", "--out"])
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let started = Instant::now();
        while started.elapsed() < delay {
            std::thread::sleep(Duration::from_millis(2));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let what = format!("kill {worker}-{k} after {delay:?}");
        match check_left_behind(&dir, &what) {
            None => none += 1,
            Some(0) => empty += 1,
            Some(shots) => {
                with_shots += 1;
                if with_shots % 10 == 1 {
                    // Replayable end to end: merge, fit, every output.
                    let out = tmp.join(format!("replayed{worker}-{k}"));
                    let o = bin()
                        .arg("replay")
                        .arg(&dir)
                        .arg("--out")
                        .arg(&out)
                        .output()
                        .unwrap();
                    assert_eq!(
                        o.status.code(),
                        Some(0),
                        "{what} ({shots} shots): {}",
                        String::from_utf8_lossy(&o.stderr)
                    );
                    assert!(out.join("fit.json").is_file(), "{what}");
                    merged += 1;
                }
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }
    (none, empty, with_shots, merged)
}

#[test]
fn a_hundred_sigkills_leave_only_valid_sessions() {
    let tmp = tempfile::tempdir().unwrap();
    // Four killers of 25 captures each run side by side (the wait before
    // each kill dominates; the moments are relative to each spawn).
    let tallies: Vec<Tally> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..4)
            .map(|w| {
                let tmp = tmp.path();
                scope.spawn(move || kill_captures(tmp, w, 25))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let (none, empty, with_shots, merged) = tallies.iter().fold((0, 0, 0, 0), |a, t| {
        (a.0 + t.0, a.1 + t.1, a.2 + t.2, a.3 + t.3)
    });
    eprintln!(
        "100 kills: {none} before the session existed, {empty} with no shot yet, \
         {with_shots} with shots ({merged} replayed)"
    );
    // The moments cover every phase, recording included.
    assert_eq!(none + empty + with_shots, 100);
    assert!(with_shots >= 20, "only {with_shots} kills while recording");
    assert!(merged >= 2);
}
