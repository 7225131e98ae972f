//! `scanbooth eval robustness` on a small sample of the sweep
//! (docs/quality.md, "The robustness sweep"): six cases, one per built-in
//! rig, every body turned 90° from the booth's front, three of them with a
//! broken camera (a `depth_scale` 10× off, a lens cap, a dropped camera).
//! The command's files, and **guards**: no flip is written silently, every
//! broken camera a fitted case met is named in a warning, and the cases
//! fitted are at least those of the sample as measured (the sweep's table in
//! docs/quality.md is the figure; this only stops a change from making it
//! worse unnoticed).
//!
//! Seed 3: neither the seed the fit was tuned on (1) nor the table's (2026).

use serde_json::Value;
use std::process::Command;

/// Cases of the sample fitted (exit 0), measured on 2026-12-22: 6 of 6.
const GUARD_FITTED: u64 = 6;

#[test]
fn the_sweep_writes_its_tables_and_writes_no_flip_silently() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sweep");
    let o = Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .args([
            "eval",
            "robustness",
            "--seed",
            "3",
            "--first",
            "54",
            "--count",
            "6",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("6 cases:"), "{stdout}");
    let cases = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    assert_eq!(cases.lines().count(), 7, "{cases}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("| ring6-160x144 |"), "{summary}");
    let run: Value =
        serde_json::from_slice(&std::fs::read(out.join("robustness.json")).unwrap()).unwrap();
    let list = run["cases"].as_array().unwrap();
    assert_eq!(list.len(), 6);
    let rigs: Vec<&str> = list
        .iter()
        .map(|c| c["case"]["rig"].as_str().unwrap())
        .collect();
    assert_eq!(
        rigs,
        [
            "booth6",
            "booth6-320x240",
            "booth6-160x120",
            "ring6",
            "ring6-320x288",
            "ring6-160x144"
        ]
    );
    assert!(list.iter().all(|c| c["case"]["turn_deg"] == 90.0));
    let faults: Vec<&str> = list
        .iter()
        .map(|c| c["case"]["fault"]["kind"].as_str().unwrap())
        .collect();
    assert_eq!(
        faults,
        ["depth_scale", "none", "lens_cap", "none", "dropped", "none"]
    );
    let total = &run["total"];
    assert_eq!(total["silent_flips"], 0, "{total}");
    assert!(
        total["fitted"].as_u64().unwrap() >= GUARD_FITTED,
        "fitted {} (guard {GUARD_FITTED})",
        total["fitted"]
    );
    // Every broken camera of a fitted case is named in a warning.
    let named = total["fault_named"].as_array().unwrap();
    assert_eq!(named[0], named[1], "{total}");
    // A refused case carries its message.
    for c in list.iter().filter(|c| c["exit_code"] != 0) {
        assert!(c["message"].as_str().is_some_and(|m| !m.is_empty()), "{c}");
    }
}
