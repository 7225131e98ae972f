//! `scanbooth replay` end to end on the committed demo session with the
//! embedded default model, and `scanbooth fit` on the cloud it merged
//! and the two low-resolution fixture sessions. The accuracy
//! asserted is the fit accuracy bar: 6 mm mean / 15 mm p95 per-vertex distance to
//! the ground truth at 640×480 (measured 3.71 / 9.40 mm, 2026-12-14, commit 3dc2d75),
//! below 10 mm mean at 320×240 (4.68) and below 15 mm at 160×120 (7.92);
//! docs/fit.md says where the error sits.

use std::path::{Path, PathBuf};
use std::process::Command;

use scanbooth::io::ply::read_ply;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

fn per_vertex_mm(a: &Path, b: &Path) -> (f64, f64) {
    let a = read_ply(a).unwrap().cloud.positions;
    let b = read_ply(b).unwrap().cloud.positions;
    assert_eq!(a.len(), b.len());
    let mut d: Vec<f64> = a
        .iter()
        .zip(&b)
        .map(|(p, q)| 1e3 * f64::from(p.distance(*q)))
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (mean, d[(0.95 * (d.len() - 1) as f64).round() as usize])
}

const OUTPUTS: [&str; 12] = [
    "merged.ply",
    "body.ply",
    "body.obj",
    "body_canonical.ply",
    "body_canonical.obj",
    "body_model.ply",
    "body_model_canonical.ply",
    "measurements.json",
    "measurements.csv",
    "body.glb",
    "preview.png",
    "fit.json",
];

#[test]
fn replay_of_the_demo_session_writes_every_output_and_fits_the_body() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = bin()
        .arg("replay")
        .arg(root().join("fixtures/sessions/demo"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The operator summary: the measurement table, the fit quality, timings.
    for needle in [
        "Stature",
        "Waist girth",
        "fit: scan → body mean",
        "time: merge",
    ] {
        assert!(stdout.contains(needle), "{needle} missing in:\n{stdout}");
    }
    for f in OUTPUTS {
        let meta = std::fs::metadata(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(meta.len() > 500, "{f}: {} bytes", meta.len());
    }
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&out).unwrap().permissions().mode() & 0o777;
    assert_eq!(
        mode, 0o700,
        "customer data: the output folder is owner-only"
    );

    let fit: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["format"], "scanbooth-fit");
    assert_eq!(fit["model"]["encoding"], "local");
    // The kept facing trial starts from the feet's evidence (± 25°); the
    // fitted body's own turn is checked against the truth below.
    let facing = fit["facing_deg"].as_f64().unwrap();
    assert!(facing.abs() <= 55.0, "facing trial {facing}°");
    let r = &fit["residuals_mm"];
    let scan_mean = r["scan_to_model_mean"].as_f64().unwrap();
    assert!(scan_mean > 0.5 && scan_mean < 7.0, "{r}");
    assert!(r["inlier_fraction"].as_f64().unwrap() > 0.85, "{r}");

    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("measurements.json")).unwrap()).unwrap();
    assert_eq!(m["units"], "mm");
    let rows = m["measurements"].as_array().unwrap();
    assert_eq!(rows.len(), 15);
    let stature = rows.iter().find(|r| r["id"] == "stature").unwrap()["value_mm"]
        .as_f64()
        .unwrap();
    // Ground truth 1659.1 mm (docs/measurements.md); the fit is 4 mm tall
    // (2026-12-14, commit fea5bb6): a guard at 10 mm, ISO 20685-1 allows 4 mm
    // (tests/measure_accuracy.rs compares every measurement).
    assert!((stature - 1659.1).abs() < 10.0, "stature {stature} mm");
    let csv = std::fs::read_to_string(out.join("measurements.csv")).unwrap();
    assert_eq!(csv.lines().count(), 16, "{csv}");

    // Accuracy against the ground-truth mesh, in the scan pose.
    let (mean, p95) = per_vertex_mm(
        &out.join("body.ply"),
        &root().join("fixtures/sessions/demo/ground_truth/body.ply"),
    );
    eprintln!(
        "demo replay: per-vertex distance to ground truth mean {mean:.2} mm, p95 {p95:.2} mm"
    );
    assert!(
        mean < 6.0 && p95 < 15.0,
        "the bar is 6 / 15 mm: mean {mean:.2}, p95 {p95:.2}"
    );
    let truth = read_ply(&root().join("fixtures/sessions/demo/ground_truth/body.ply"))
        .unwrap()
        .cloud
        .positions;
    let fitted = read_ply(&out.join("body.ply")).unwrap().cloud.positions;
    let all: Vec<usize> = (0..truth.len()).collect();
    let turn = scanbooth::eval::accuracy::score::facing_error_deg(&truth, &fitted, &all);
    assert!(turn.abs() < 3.0, "the fitted body is turned {turn:.1}°");

    // The detail layer: body.ply is the model fit plus the layer, no worse
    // than the model fit alone (body_model.ply) against the truth, and
    // fit.json says what the layer did.
    let (model_mean, model_p95) = per_vertex_mm(
        &out.join("body_model.ply"),
        &root().join("fixtures/sessions/demo/ground_truth/body.ply"),
    );
    eprintln!("demo replay, the model fit alone: mean {model_mean:.2} mm, p95 {model_p95:.2} mm");
    assert!(
        mean <= model_mean + 0.05 && p95 <= model_p95 + 0.2,
        "detailed {mean:.2} / {p95:.2} mm against the model fit's {model_mean:.2} / {model_p95:.2}"
    );
    let d = &fit["detail"]["stats"];
    let covered = d["covered_fraction"].as_f64().unwrap();
    let moved = d["displacement_mean_abs_mm"].as_f64().unwrap();
    let (before, after) = (
        d["residual_before_mm"].as_f64().unwrap(),
        d["residual_after_mm"].as_f64().unwrap(),
    );
    assert!(covered > 0.7 && covered < 1.0, "covered share {covered}");
    assert!(moved > 0.1 && moved < 3.0, "the layer moved {moved} mm");
    assert!(after < before, "residual {before} → {after} mm");

    // The same cloud through `scanbooth fit` gives the same body; with
    // `--refine` also the refined one (docs/fit.md "Refinement").
    let out2 = tmp.path().join("fit");
    let o = bin()
        .arg("fit")
        .arg(out.join("merged.ply"))
        .arg("--out")
        .arg(&out2)
        .arg("--refine")
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let fit2: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (b1, b2) = (
        fit["beta_std"].as_array().unwrap(),
        fit2["beta_std"].as_array().unwrap(),
    );
    assert_eq!(b1.len(), b2.len());
    for (x, y) in b1.iter().zip(b2) {
        // Parallel sums may associate differently between runs.
        assert!((x.as_f64().unwrap() - y.as_f64().unwrap()).abs() < 1e-3);
    }
    let (same, _) = per_vertex_mm(&out.join("body.ply"), &out2.join("body.ply"));
    assert!(same < 0.1, "{same} mm");
    // The refinement of the model fit: closer to the truth than the model
    // fit it starts from (body_model.ply; measured 3.71 → 3.18 mm mean), a
    // small move (0.99 mm mean), reported in fit.json.
    let (refined, _) = per_vertex_mm(
        &out2.join("body_refined.ply"),
        &root().join("fixtures/sessions/demo/ground_truth/body.ply"),
    );
    let (fitted, _) = per_vertex_mm(
        &out2.join("body_model.ply"),
        &root().join("fixtures/sessions/demo/ground_truth/body.ply"),
    );
    assert!(
        refined < fitted - 0.2,
        "refined {refined:.2} mm vs fitted {fitted:.2} mm"
    );
    let moved = fit2["refinement"]["moved_mean_mm"].as_f64().unwrap();
    assert!(moved > 0.1 && moved < 2.0, "moved {moved} mm");
    let canonical = read_ply(&out2.join("body_refined_canonical.ply")).unwrap();
    assert_eq!(canonical.cloud.positions.len(), 13_380);
    assert!(fit.get("refinement").is_none(), "replay without --refine");
}

#[test]
fn replay_with_a_missing_model_file_names_it() {
    let tmp = tempfile::tempdir().unwrap();
    let o = bin()
        .arg("replay")
        .arg(root().join("fixtures/sessions/tiny"))
        .args(["--model", "no-such.sbmodel", "--out"])
        .arg(tmp.path().join("x"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no-such.sbmodel"), "{err}");
    assert!(!tmp.path().join("x").exists(), "nothing written");
}

#[test]
fn low_resolution_sessions_degrade_gracefully() {
    // The fit accuracy bars: below 10 mm mean at 320×240, below 15 mm at 160×120
    // (measured 4.82 / 12.87 and 7.95 / 16.10 mm mean / p95, 2026-12-14, commit fea5bb6).
    let tmp = tempfile::tempdir().unwrap();
    for (session, bar) in [("lowres-320", 10.0), ("lowres-160", 15.0)] {
        let dir = root().join("fixtures/sessions").join(session);
        let out = tmp.path().join(session);
        let o = bin()
            .arg("replay")
            .arg(&dir)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (mean, p95) = per_vertex_mm(&out.join("body.ply"), &dir.join("ground_truth/body.ply"));
        eprintln!(
            "{session}: per-vertex distance to ground truth mean {mean:.2} mm, p95 {p95:.2} mm"
        );
        assert!(
            mean < bar,
            "{session}: bar {bar} mm, mean {mean:.2} mm (p95 {p95:.2})"
        );
    }
}
