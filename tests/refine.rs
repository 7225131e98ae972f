//! The optional non-rigid refinement after the fit (`fit::refine`,
//! `--refine`, docs/fit.md "Refinement"): LARAP with the fitted body as the
//! template, on the demo session replayed with the embedded default model.
//! No MakeHuman assets needed.

use glam::Vec3;
use scanbooth::error::{Classify, ErrorClass};
use scanbooth::fit::refine::{RefineError, RefineOptions, refine};
use scanbooth::geom::TriMesh;
use scanbooth::io::ply::read_ply;
use scanbooth::model::Model;
use scanbooth::replay::{ReplayOptions, fit_model, replay_session};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn mean_p95_mm(a: &[Vec3], b: &[Vec3]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let mut d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| 1e3 * f64::from(p.distance(*q)))
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    (mean, d[(0.95 * (d.len() - 1) as f64).round() as usize])
}

fn face_normal(m: &TriMesh, t: [u32; 3]) -> Vec3 {
    let [a, b, c] = t.map(|i| m.positions[i as usize]);
    (b - a).cross(c - a)
}

#[test]
fn refinement_brings_the_demo_fit_closer_to_the_truth_without_folds() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let session = root().join("fixtures/sessions/demo");
    let model = Model::embedded_default().unwrap();
    replay_session(&session, model, &out, &ReplayOptions::default()).unwrap();
    // The refinement starts from the model fit (as `--refine` does), not from
    // the detailed body that body.ply holds.
    let fitted = read_ply(&out.join("body_model.ply")).unwrap().into_mesh();
    let scan = read_ply(&out.join("merged.ply")).unwrap().cloud;
    let truth = read_ply(&session.join("ground_truth/body.ply"))
        .unwrap()
        .cloud
        .positions;
    let fm = fit_model(model).unwrap();
    let r = refine(&fm, &fitted, &scan, &RefineOptions::default()).unwrap();
    let (fit_mean, fit_p95) = mean_p95_mm(&fitted.positions, &truth);
    let (ref_mean, ref_p95) = mean_p95_mm(&r.scan_mesh.positions, &truth);
    eprintln!(
        "demo: fit {fit_mean:.2} / {fit_p95:.2} mm → refined {ref_mean:.2} / {ref_p95:.2} mm; moved mean {:.2} max {:.2} mm, {} iterations, {:.0} ms",
        r.moved_mean * 1e3,
        r.moved_max * 1e3,
        r.iterations,
        r.time_ms
    );
    // Measured (2026-12-14, commit 3dc2d75): 3.71 / 9.40 → 3.18 / 8.49 mm, moved 0.99 mm
    // on average, 3.4 mm at most.
    assert!(
        ref_mean < fit_mean - 0.2 && ref_p95 < fit_p95,
        "refined {ref_mean:.2} / {ref_p95:.2} mm vs fit {fit_mean:.2} / {fit_p95:.2} mm"
    );
    assert!(
        r.moved_mean < 0.002 && r.moved_max < 0.01,
        "moved {:.2} / {:.2} mm",
        r.moved_mean * 1e3,
        r.moved_max * 1e3
    );
    // No folds: every triangle keeps its orientation.
    let flipped = fitted
        .triangles
        .iter()
        .filter(|t| face_normal(&fitted, **t).dot(face_normal(&r.scan_mesh, **t)) <= 0.0)
        .count();
    assert_eq!(flipped, 0, "flipped triangles");
    // The canonical body: the model's topology, finite, standing (1.6-1.7 m
    // tall, as the fit's: truth 1659.1 mm).
    assert_eq!(r.canonical_mesh.positions.len(), fitted.positions.len());
    assert!(r.canonical_mesh.positions.iter().all(|p| p.is_finite()));
    let (lo, hi) = r
        .canonical_mesh
        .positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    let stature = f64::from(hi - lo) * 1e3;
    assert!((stature - 1659.1).abs() < 15.0, "stature {stature:.1} mm");
}

#[test]
fn a_fitted_mesh_of_another_topology_is_refused_naming_it() {
    let model = Model::embedded_default().unwrap();
    let fm = fit_model(model).unwrap();
    let mesh = TriMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]);
    let scan = scanbooth::geom::PointCloud::from_positions(vec![Vec3::Y; 3]);
    let e = refine(&fm, &mesh, &scan, &RefineOptions::default()).unwrap_err();
    assert!(matches!(e, RefineError::Topology { found: 3, .. }), "{e}");
    assert!(e.to_string().contains("fitted.positions"), "{e}");
    assert_eq!(e.class(), ErrorClass::BadInput);
}
