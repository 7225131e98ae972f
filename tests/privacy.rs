//! Privacy: the tool opens no socket — so nothing can
//! listen — while it captures, merges or replays a customer's scan.
//! Every 5 ms while the child runs, each of its file descriptors
//! (`/proc/PID/fd/*`) is read; a socket shows as `socket:[inode]`.
//! (Owner-only session folders and files are tested in tests/session.rs.)

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

struct Observation {
    /// Times the descriptor table was read while the child was alive and
    /// held at least stdin, stdout and stderr. A child that is exiting has
    /// already released its table and reads as empty: that read is not a
    /// sample.
    samples: usize,
    /// Socket descriptors seen (must be none).
    sockets: Vec<String>,
    status: Option<i32>,
}

/// Runs `scanbooth ARGS` and watches its descriptors until it exits.
fn watch(args: &[&str]) -> Observation {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_scanbooth"));
    cmd.args(args);
    watch_command(cmd, &format!("scanbooth {args:?}"))
}

fn watch_command(mut cmd: Command, what: &str) -> Observation {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let fd_dir = PathBuf::from(format!("/proc/{}/fd", child.id()));
    let mut obs = Observation {
        samples: 0,
        sockets: Vec::new(),
        status: None,
    };
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            obs.status = status.code();
            break;
        }
        assert!(Instant::now() < deadline, "{what} did not end");
        if let Ok(entries) = std::fs::read_dir(&fd_dir) {
            let mut seen = 0;
            for e in entries.flatten() {
                if let Ok(target) = std::fs::read_link(e.path()) {
                    seen += 1;
                    let t = target.to_string_lossy().to_string();
                    if t.starts_with("socket:") {
                        obs.sockets.push(t);
                    }
                }
            }
            if seen >= 3 {
                obs.samples += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    obs
}

fn check(args: &[&str]) {
    let obs = watch(args);
    assert_eq!(obs.status, Some(0), "scanbooth {args:?} failed");
    // Watched while it ran, not only after: several reads of a live
    // descriptor table (stdin, stdout, stderr at least).
    assert!(obs.samples >= 5, "{args:?}: only {} samples", obs.samples);
    assert!(obs.sockets.is_empty(), "{args:?} opened {:?}", obs.sockets);
}

#[test]
fn the_watch_sees_a_listening_socket() {
    // The detector itself: a child that listens on a TCP port for 0.5 s.
    let mut cmd = Command::new("python3");
    cmd.args([
        "-c",
        "import socket, time\ns = socket.socket()\ns.bind(('127.0.0.1', 0))\ns.listen()\ntime.sleep(0.5)",
    ]);
    let obs = watch_command(cmd, "python3 listener");
    assert_eq!(obs.status, Some(0));
    assert!(!obs.sockets.is_empty(), "{} samples", obs.samples);
}

#[test]
fn capture_opens_no_socket() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("session");
    let rig = root().join("calib/booth6-320x240.json");
    let body = root().join("fixtures/sessions/demo/ground_truth/body.ply");
    check(&[
        "capture",
        "--rig",
        rig.to_str().unwrap(),
        "--simulate",
        body.to_str().unwrap(),
        "--seconds",
        "1",
        "--process",
        "--out",
        out.to_str().unwrap(),
    ]);
}

#[test]
fn merge_opens_no_socket() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("merged.ply");
    let session = root().join("fixtures/sessions/lowres-320");
    check(&[
        "merge",
        session.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
}

#[test]
fn replay_opens_no_socket() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let session = root().join("fixtures/sessions/lowres-320");
    check(&[
        "replay",
        session.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
}
