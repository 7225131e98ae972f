//! The binary as an operator installs it (`cargo install --path .`): run
//! from an empty folder with nothing of the checkout around it, it lists its
//! built-in rigs, captures with the default rig and with `--rig
//! booth6-320x240` by name, replays what it captured, and writes the report.
//! (`cargo install` itself would rebuild the crate in release, minutes on
//! two cores; the binary under test is the same `scanbooth` target.)
//!
//! `capture --seed` draws a person of the synthetic population, which needs
//! the MakeHuman assets (fetched by `fixtures/makehuman/fetch`, found through
//! `$SCANBOOTH_MAKEHUMAN_DIR` or the checkout the binary was built from):
//! that is the simulated customer, not something a booth with cameras needs.

use std::path::Path;
use std::process::{Command, Output};

/// The binary, run in `dir` with no rig- or asset-related environment.
fn scanbooth(dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_scanbooth"));
    c.current_dir(dir).env_remove("SCANBOOTH_MAKEHUMAN_DIR");
    c
}

fn run(dir: &Path, args: &[&str]) -> Output {
    let o = scanbooth(dir).args(args).output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "scanbooth {}:\nstdout:\n{}\nstderr:\n{}",
        args.join(" "),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn json_of(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// The folder's entries, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Capture → replay → report of one rig, from `dir`; returns the replay's
/// fit.json.
fn capture_replay_report(dir: &Path, rig: Option<&str>, session: &str) -> serde_json::Value {
    let mut args = vec!["capture", "--seed", "7", "--out", session, "--seconds", "2"];
    if let Some(rig) = rig {
        args.extend(["--rig", rig]);
    }
    run(dir, &args);
    let manifest = json_of(&dir.join(session).join("session.json"));
    assert_eq!(
        manifest["status"]["state"], "complete",
        "{}",
        manifest["status"]
    );
    let expected = rig.unwrap_or("booth6");
    assert_eq!(manifest["rig"]["name"], expected);
    let out = format!("{session}-out");
    let o = run(dir, &["replay", session, "--out", &out]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("quality: "), "{stdout}");
    let report = std::fs::read_to_string(dir.join(&out).join("report.html")).unwrap();
    assert!(report.contains("<h2>Quality checks</h2>"));
    assert!(report.contains("<title>Body scan report — "));
    json_of(&dir.join(&out).join("fit.json"))
}

#[test]
fn the_binary_captures_replays_and_reports_from_an_empty_folder_by_rig_name() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    assert!(entries(dir).is_empty());

    let list = run(dir, &["calib", "list"]);
    let list = String::from_utf8_lossy(&list.stdout);
    for name in ["booth6 ", "booth6-320x240 ", "booth6-160x120 ", "ring6 "] {
        assert!(list.contains(&format!("  {name}")), "{name}: {list}");
    }
    let show = run(dir, &["calib", "show", "booth6-320x240", "--json"]);
    let shown: serde_json::Value = serde_json::from_slice(&show.stdout).unwrap();
    assert_eq!(shown["name"], "booth6-320x240");
    assert_eq!(shown["cameras"].as_array().unwrap().len(), 6);
    assert_eq!(shown["cameras"][0]["width"], 320);

    // The default rig (booth6, 640×480), then booth6-320x240 by name.
    let fit = capture_replay_report(dir, None, "s");
    let fit_320 = capture_replay_report(dir, Some("booth6-320x240"), "s320");
    let session_320 = json_of(&dir.join("s320/session.json"));
    assert_eq!(session_320["rig"]["cameras"][0]["width"], 320);
    assert_eq!(session_320["rig"]["cameras"][0]["height"], 240);
    for (f, out) in [(&fit, "s-out"), (&fit_320, "s320-out")] {
        // Two seconds of shots: the gate compared the last two, so every
        // check ran and none is listed as not checked.
        let checks = f["quality"]["checks"].as_array().unwrap();
        assert_eq!(checks.len(), 4, "{}", f["quality"]);
        assert!(
            checks.iter().all(|c| c["verdict"] != "not_checked"),
            "{}",
            f["quality"]
        );
        assert_eq!(f["quality"]["not_checked"], serde_json::json!([]));
        let m = json_of(&dir.join(out).join("measurements.json"));
        let stature = m["measurements"]
            .as_array()
            .and_then(|m| m.iter().find(|m| m["id"] == "stature"))
            .and_then(|m| m["value_mm"].as_f64())
            .unwrap();
        assert!(
            (1400.0..2100.0).contains(&stature),
            "{out}: stature {stature} mm"
        );
    }
    // Everything it wrote is in the folder it ran in: the two sessions and
    // the two replays.
    assert_eq!(entries(dir), ["s", "s-out", "s320", "s320-out"]);
}
