//! `scanbooth eval accuracy` on a few people of the evaluation population
//! (docs/accuracy.md): the command's files, and **guards** on the figures it
//! reached. A handful of people says little about a customer — the
//! benchmark's tables (N ≥ 30-60 per rig and resolution) are in
//! docs/accuracy.md; these bounds only stop a change from making the fit
//! worse on bodies outside the model's span without anyone noticing. Each
//! bound is the figure measured on this small set (stated beside it, with
//! the date) plus a margin for the floating-point differences between
//! machines; the benchmark's bars are the goal, not these.
//!
//! Seeds: the population seed 3 is not the one the fit was tuned on (seed
//! 1, people 0-19) nor the one of the tables (seed 2026).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

// The guards: each the figure measured on its set on 2026-12-22 (in the
// comment) plus a margin.
/// booth6 640×480, three people: 5.92 mm mean per vertex.
const GUARD_BOOTH6_VERTEX_MM: f64 = 7.0;
/// Their p95: 19.66 mm.
const GUARD_BOOTH6_P95_MM: f64 = 22.0;
/// Their canonical shape: 9.72 mm.
const GUARD_BOOTH6_CANONICAL_MM: f64 = 11.5;
/// Their worst |stature error|: 13.9 mm.
const GUARD_STATURE_MM: f64 = 17.0;
/// ring6 320×288, two people: 4.92 mm mean per vertex.
const GUARD_RING6_LOW_VERTEX_MM: f64 = 6.0;
/// The extreme band on booth6, two people: 13.67 mm mean per vertex.
const GUARD_EXTREME_VERTEX_MM: f64 = 16.0;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

/// Runs the benchmark and returns its JSON summary (stdout) after checking
/// the files it writes.
fn accuracy(rig: &str, band: &str, count: usize, out: &Path) -> Value {
    let o = bin()
        .args([
            "eval", "accuracy", "--rig", rig, "--band", band, "--seed", "3",
        ])
        .args(["--count", &count.to_string(), "--json", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "eval accuracy --rig {rig}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    for file in [
        "accuracy.json",
        "people.csv",
        "measurements.csv",
        "summary.md",
        "measurement_errors.png",
        "vertex_error_vs_stature.png",
        "vertex_error_vs_bmi.png",
    ] {
        let len = std::fs::metadata(out.join(file)).map_or(0, |m| m.len());
        assert!(len > 100, "{rig}: {file} missing or empty ({len} bytes)");
    }
    // One row per person (and the header) in the people table.
    let people = std::fs::read_to_string(out.join("people.csv")).unwrap();
    assert_eq!(people.lines().count(), count + 1, "{rig}: people.csv");
    serde_json::from_slice(&o.stdout).unwrap()
}

fn f(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for k in path {
        x = &x[*k];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("summary field {path:?} is not a number: {x}"))
}

fn temp() -> (tempfile::TempDir, PathBuf) {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().to_path_buf();
    (t, p)
}

#[test]
fn guard_booth6_full_resolution_three_people() {
    let (_t, dir) = temp();
    let s = accuracy("booth6", "standard", 3, &dir.join("booth6"));
    assert_eq!(s["fitted"], 3, "{}", s["failures"]);
    assert_eq!(s["flips"].as_array().map(Vec::len), Some(0));
    // Guards (measured 2026-12-22: see the figures in the assertion messages).
    let vertex = f(&s, &["vertex_mean_mm", "mean"]);
    assert!(
        vertex < GUARD_BOOTH6_VERTEX_MM,
        "vertex mean {vertex:.2} mm"
    );
    let p95 = f(&s, &["vertex_p95_mm", "mean"]);
    assert!(p95 < GUARD_BOOTH6_P95_MM, "vertex p95 {p95:.2} mm");
    let canonical = f(&s, &["canonical_mean_mm", "mean"]);
    assert!(
        canonical < GUARD_BOOTH6_CANONICAL_MM,
        "canonical {canonical:.2} mm"
    );
    let stature = f(&s, &["stature_abs_error_mm", "worst"]);
    assert!(stature < GUARD_STATURE_MM, "stature error {stature:.1} mm");
    let facing = f(&s, &["facing_abs_error_deg", "worst"]);
    assert!(facing < 5.0, "facing error {facing:.1}°");
}

#[test]
fn guard_ring6_low_resolution_and_the_extreme_band() {
    let (_t, dir) = temp();
    let s = accuracy("ring6-320x288", "standard", 2, &dir.join("ring6"));
    assert_eq!(s["fitted"], 2, "{}", s["failures"]);
    assert_eq!(s["flips"].as_array().map(Vec::len), Some(0));
    let vertex = f(&s, &["vertex_mean_mm", "mean"]);
    assert!(
        vertex < GUARD_RING6_LOW_VERTEX_MM,
        "vertex mean {vertex:.2} mm"
    );
    // The extreme band (statures 1.40-2.10 m, BMI over 40) must fit.
    let s = accuracy("booth6", "extreme", 2, &dir.join("extreme"));
    assert_eq!(s["fitted"], 2, "{}", s["failures"]);
    assert_eq!(s["flips"].as_array().map(Vec::len), Some(0));
    let vertex = f(&s, &["vertex_mean_mm", "mean"]);
    assert!(
        vertex < GUARD_EXTREME_VERTEX_MM,
        "vertex mean {vertex:.2} mm"
    );
}
