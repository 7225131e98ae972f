//! The paper's evaluation (`scanbooth::eval`) on a small
//! synthetic population: 36 people of population seed 3 in the relaxed
//! standing pose (`PoseVariation::default()`, posed by the 163-bone rig with
//! DQS), 3 folds of 12, so every fold's PCA has 23 components and the
//! comparison runs at M = 10; and the first 12 of them scanned (50k noisy
//! points) and registered by LARAP in the test (≈ 12 s), for two properties
//! of registered data (docs/evaluation.md "On LARAP registrations").
//!
//! Needs `fixtures/makehuman/fetch` (or `$SCANBOOTH_MAKEHUMAN_DIR`); fails
//! loudly when the cache is missing. Figures: `cargo test --test eval --
//! --nocapture`.

use glam::Vec3;
use rayon::prelude::*;
use scanbooth::body::assets::Assets;
use scanbooth::eval::clustering::{ClusteringReport, clustering};
use scanbooth::eval::context::{EncodingKind, EvalContext};
use scanbooth::eval::data::{Dataset, generate, load_dir};
use scanbooth::eval::generalization::{
    GeneralizationOptions, GeneralizationReport, encode_all, fit_pca, generalization,
    projection_errors_mm,
};
use scanbooth::eval::output::{Csv, write_all};
use scanbooth::eval::plot::PLOT_SIZE;
use scanbooth::eval::pose_invariance::{
    PoseInvarianceOptions, PoseInvarianceReport, pose_invariance,
};
use scanbooth::eval::variance::{VarianceReport, variance};
use scanbooth::eval::{EvalError, mean_distance_mm, quiet};
use scanbooth::geom::TriMesh;
use scanbooth::io::ply::{PlyEncoding, write_mesh_ply};
use scanbooth::model::scape::ScapeFeatures;
use scanbooth::register::larap::batch::{BodyRegistrar, StartMethod, registration_options};
use scanbooth::register::larap::eval::sample_surface;
use std::sync::OnceLock;
use std::time::Instant;

const PEOPLE: usize = 36;

struct World {
    ctx: EvalContext,
    data: Dataset,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let assets = Assets::locate()
            .expect("MakeHuman assets missing: run `fixtures/makehuman/fetch` first");
        let t0 = Instant::now();
        let ctx = EvalContext::new(&assets, 3, &|m| eprintln!("{m}")).unwrap();
        let data = generate(&ctx, PEOPLE, &quiet).unwrap();
        eprintln!(
            "context + {PEOPLE} people in {:.1} s",
            t0.elapsed().as_secs_f64()
        );
        World { ctx, data }
    })
}

fn report() -> &'static GeneralizationReport {
    static R: OnceLock<GeneralizationReport> = OnceLock::new();
    R.get_or_init(|| {
        let w = world();
        let r = generalization(
            &w.ctx,
            &w.data,
            &GeneralizationOptions {
                folds: 3,
                max_components: 30,
                seed: 11,
                encodings: EncodingKind::ALL.to_vec(),
            },
            &|m| eprintln!("{m}"),
        )
        .unwrap();
        for c in &r.curves {
            eprintln!(
                "{:>11}: mean only {:.2} mm; M=1 {:.2}, M=5 {:.2}, M=10 {:.2}, M={} {:.2} mm",
                c.label(),
                c.mean_only_mm,
                c.errors_mm[0],
                c.errors_mm[4],
                c.errors_mm[9],
                r.max_components,
                c.errors_mm[r.max_components - 1]
            );
        }
        for reach in &r.reach {
            eprintln!("{reach:?}");
        }
        eprintln!("generalization in {:.1} s", r.seconds);
        r
    })
}

fn variance_report() -> &'static VarianceReport {
    static R: OnceLock<VarianceReport> = OnceLock::new();
    R.get_or_init(|| {
        let w = world();
        let r = variance(&w.ctx, &w.data, &quiet).unwrap();
        for s in &r.sets {
            eprintln!(
                "{}: total {:.6} m² ({:.2} mm²/vertex), centred {:.6} m²",
                s.name, s.total_m2, s.per_vertex_mm2, s.centred_total_m2
            );
        }
        eprintln!(
            "ratio {:.3}, local {:.3}, centred {:.3}",
            r.ratio, r.ratio_local, r.ratio_centred
        );
        r
    })
}

fn pose_report() -> &'static PoseInvarianceReport {
    static R: OnceLock<PoseInvarianceReport> = OnceLock::new();
    R.get_or_init(|| {
        let r = pose_invariance(&world().ctx, &PoseInvarianceOptions::default(), &quiet).unwrap();
        eprintln!(
            "pose invariance: mean {:.3} mm, max {:.2} mm, {:.0} % < 1 mm, into pose 0 {:.3} mm; pairs {:?}",
            r.mean_mm,
            r.max_mm,
            r.fraction_below_1mm * 100.0,
            r.mean_mm_first_pose,
            r.pairs
        );
        for g in r.regions.iter().take(6) {
            eprintln!("  {g:?}");
        }
        r
    })
}

fn clustering_report() -> &'static ClusteringReport {
    static R: OnceLock<ClusteringReport> = OnceLock::new();
    R.get_or_init(|| {
        let w = world();
        let r = clustering(&w.ctx, &w.data, 4, &quiet).unwrap();
        for c in &r.clusters {
            eprintln!(
                "cluster {} at {:+.2} SD: {} people, rep {:?}, members {:?}",
                c.index, c.coefficient_sd, c.size, c.representative, c.members_mean
            );
        }
        r
    })
}

/// The expected ordering (the paper's). Measured here (36 people, M = 10): local 1.86,
/// global 2.55, SCAPE 11.4, vertex 18.1, SCAPE polar 22.7 mm — the skeletal
/// encodings beat all; our SCAPE (part-relative gradients) beats the vertex
/// model at M = 10 and the vertex model overtakes it from M = 14; at the
/// largest M this population allows (23) skeletal < vertex < SCAPE holds for
/// both variants (1.98 / 1.34 < 6.60 < 9.85, 22.1 mm). The paper's variant
/// (polar stretch only) is behind the vertex model at every M.
#[test]
fn skeletal_encodings_generalize_best_and_vertex_overtakes_scape() {
    let r = report();
    assert_eq!(
        r.max_components, 23,
        "3 folds of 12: training 24 → 23 components"
    );
    assert_eq!(r.reference_components, 10);
    let at = |k, m| r.error_at(k, m).unwrap();
    use EncodingKind::{Global, Local, Scape, Vertex};
    for m in [10, 23] {
        let (v, g, l, s) = (at(Vertex, m), at(Global, m), at(Local, m), at(Scape, m));
        assert!(l < g, "M = {m}: local {l:.2} vs global {g:.2} mm");
        assert!(
            g < v && g < s,
            "M = {m}: global {g:.2} vs vertex {v:.2} / SCAPE {s:.2} mm"
        );
    }
    // At M = 10 SCAPE is still ahead of the vertex model…
    assert!(at(Scape, 10) < at(Vertex, 10));
    // … at the largest M the vertex model has overtaken it.
    assert!(
        at(Vertex, 23) < at(Scape, 23),
        "vertex {} vs SCAPE {}",
        at(Vertex, 23),
        at(Scape, 23)
    );
    // Every curve falls from the mean-only error.
    for c in &r.curves {
        assert!(c.errors_mm[9] < c.mean_only_mm, "{:?}", c.encoding);
    }
    // The paper's SCAPE (polar stretch only) is behind the vertex model at
    // M = 10 and at 23: the expected ordering skeletal < vertex < SCAPE.
    let polar = |m| r.error_at_labelled("scape-polar", m).unwrap();
    assert!(
        at(Vertex, 10) < polar(10) && at(Vertex, 23) < polar(23),
        "vertex {:.2} / {:.2} vs SCAPE polar {:.2} / {:.2} mm",
        at(Vertex, 10),
        at(Vertex, 23),
        polar(10),
        polar(23)
    );
    // Vertex and SCAPE (both variants) need more than 10 eigenvectors to
    // reach the skeletal encodings' 10-eigenvector error (here: not within
    // 23).
    assert_eq!(r.reach.len(), 6);
    for reach in &r.reach {
        assert!(reach.components.is_none_or(|m| m > 10), "{reach:?}");
    }
}

/// Where the polar variant's error comes from: its features of a mesh do
/// not decode back to that mesh (the part rotation replaces each triangle's
/// own), in the rest pose as well as posed, while ours (part-relative) round
/// trips exactly. Measured on persons 0-3 of seed 3: polar rest 20.0 mm,
/// posed 20.9 mm (mean per vertex; so the loss is mostly the rotations a
/// change of *shape* gives the triangles, not the pose); part-relative
/// ≤ 1e-3 mm.
#[test]
fn scape_polar_stretch_round_trip_is_lossy_and_part_relative_is_exact() {
    let ctx = &world().ctx;
    let (mut rest_sum, mut posed_sum) = (0.0, 0.0);
    for i in 0..4 {
        let person = ctx.people.person(i, None).unwrap();
        for (mesh, sum) in [
            (&person.canonical.positions, &mut rest_sum),
            (&person.mesh.positions, &mut posed_sum),
        ] {
            let own = ctx.encode_scape(ScapeFeatures::PartRelative, mesh).unwrap();
            let back = ctx
                .decode_own_pose(EncodingKind::Scape, &own.features, &own)
                .unwrap();
            let exact = mean_distance_mm(&back, mesh);
            assert!(exact < 1e-3, "person {i}: part-relative {exact} mm");
            let own = ctx.encode_scape(ScapeFeatures::PolarStretch, mesh).unwrap();
            assert_eq!(own.scape_features, Some(ScapeFeatures::PolarStretch));
            let back = ctx
                .decode_own_pose(EncodingKind::Scape, &own.features, &own)
                .unwrap();
            *sum += mean_distance_mm(&back, mesh) / 4.0;
        }
    }
    eprintln!("SCAPE polar stretch round trip: rest {rest_sum:.2} mm, posed {posed_sum:.2} mm");
    assert!(
        rest_sum > 1.0 && posed_sum > 1.0,
        "{rest_sum} / {posed_sum} mm"
    );
    // The polar curve cannot fall below its round-trip error by much: PCA
    // only approximates the features.
    let r = report();
    let floor = r
        .error_at_labelled("scape-polar", r.max_components)
        .unwrap();
    assert!(
        floor > 0.5 * posed_sum,
        "floor {floor} vs round trip {posed_sum} mm"
    );
}

#[test]
fn folds_are_disjoint_and_cover_every_instance() {
    let r = report();
    assert_eq!(r.folds.len(), 3);
    let mut all: Vec<usize> = r.folds.concat();
    all.sort_unstable();
    assert_eq!(
        all,
        (0..PEOPLE).collect::<Vec<_>>(),
        "each instance exactly once"
    );
    assert!(r.folds.iter().all(|f| f.len() == PEOPLE / 3));
}

#[test]
fn vertex_pca_reproduces_its_training_data_at_full_rank() {
    let w = world();
    let rows: Vec<usize> = (0..12).collect();
    let encoded = encode_all(&w.ctx, EncodingKind::Vertex, &w.data.bodies[..12]).unwrap();
    let pca = fit_pca(&encoded, &rows, 11).unwrap();
    assert_eq!(pca.n_components(), 11);
    let errs = projection_errors_mm(
        &w.ctx,
        EncodingKind::Vertex,
        &pca,
        &encoded,
        &w.data.bodies,
        &rows,
        11,
    )
    .unwrap();
    let worst = errs.iter().map(|e| e[11]).fold(0.0, f64::max);
    let mean_only = errs.iter().map(|e| e[0]).sum::<f64>() / errs.len() as f64;
    eprintln!("training round trip at M = 11: worst {worst:.2e} mm (mean only {mean_only:.1} mm)");
    assert!(worst < 1e-2, "{worst} mm");
    assert!(mean_only > 5.0, "the data do vary: {mean_only} mm");
}

#[test]
fn pose_normalisation_reduces_the_total_variance() {
    let r = variance_report();
    assert_eq!(r.sets.len(), 3);
    assert_eq!(r.sets[0].name, "posed");
    assert!(r.ratio > 0.0 && r.ratio < 1.0, "ratio {}", r.ratio);
    assert!(r.ratio_local < 1.0, "local ratio {}", r.ratio_local);
    // The spectrum sums to the total (PCA of all K instances keeps K − 1).
    for s in &r.sets {
        let sum: f64 = s.spectrum_m2.iter().sum();
        assert!(
            (sum - s.total_m2).abs() < 1e-6 * s.total_m2,
            "{}: {sum} vs {}",
            s.name,
            s.total_m2
        );
    }
}

#[test]
fn local_encoding_decodes_four_poses_to_one_canonical_mesh_within_a_millimetre() {
    let r = pose_report();
    assert_eq!(r.poses.len(), 4);
    assert_eq!(r.pairs.len(), 6);
    assert!(r.mean_mm < 1.0, "mean {} mm", r.mean_mm);
    assert!(
        r.mean_mm > 0.0,
        "the 163-bone ground truth is not inverted exactly"
    );
    let share: f64 = r.regions.iter().map(|g| g.share).sum();
    assert!(
        (share - 1.0).abs() < 1e-9,
        "regions cover the error: {share}"
    );
    let vertices: usize = r.regions.iter().map(|g| g.vertices).sum();
    assert_eq!(vertices, world().ctx.body_vertex_count());
}

#[test]
fn clusters_partition_the_instances_along_the_first_eigenvector() {
    let r = clustering_report();
    assert_eq!(r.clusters.len(), 4);
    assert_eq!(r.clusters.iter().map(|c| c.size).sum::<usize>(), PEOPLE);
    let mut all: Vec<usize> = r.clusters.iter().flat_map(|c| c.members.clone()).collect();
    all.sort_unstable();
    assert_eq!(all, (0..PEOPLE).collect::<Vec<_>>());
    // Representatives are equidistant along the first coefficient.
    let c: Vec<f64> = r.clusters.iter().map(|c| c.coefficient).collect();
    let step = c[1] - c[0];
    assert!(step > 0.0);
    for w in c.windows(2) {
        assert!(((w[1] - w[0]) - step).abs() < 1e-9 * step.abs().max(1.0));
    }
    // Plausible adult measurements of every representative.
    for cl in &r.clusters {
        let m = cl.representative;
        assert!((1400.0..2100.0).contains(&m.stature_mm), "{m:?}");
        assert!((550.0..1500.0).contains(&m.waist_mm), "{m:?}");
        assert!((750.0..1500.0).contains(&m.buttock_mm), "{m:?}");
    }
}

#[test]
fn written_csv_json_and_png_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let r = report();
    let w = write_all(dir.path(), "generalization", r, &r.to_csv(), &r.chart()).unwrap();
    let back: GeneralizationReport =
        serde_json::from_str(&std::fs::read_to_string(&w.json).unwrap()).unwrap();
    // serde_json parses floats to within an ulp (no `float_roundtrip`).
    assert_eq!(
        (&back.folds, back.max_components),
        (&r.folds, r.max_components)
    );
    for (a, b) in back.curves.iter().zip(&r.curves) {
        assert_eq!(a.encoding, b.encoding);
        assert_eq!(a.errors_mm.len(), b.errors_mm.len());
        assert!(close(&a.errors_mm, &b.errors_mm), "{:?}", a.encoding);
    }
    assert_eq!(back.reach.len(), r.reach.len());
    let csv = Csv::parse(
        &std::fs::read_to_string(&w.csv).unwrap(),
        "generalization.csv",
    )
    .unwrap();
    assert_eq!(csv.rows.len(), r.max_components + 1);
    let local = csv.column_f64("local_mm").unwrap();
    assert!((local[10].unwrap() - r.error_at(EncodingKind::Local, 10).unwrap()).abs() < 1e-6);
    assert!((local[0].unwrap() - r.curve(EncodingKind::Local).unwrap().mean_only_mm).abs() < 1e-6);
    let img = image::open(&w.png.path).unwrap();
    assert_eq!((img.width(), img.height()), PLOT_SIZE);
    eprintln!("plot labelled: {}", w.png.labelled);

    let v = variance_report();
    let wv = write_all(dir.path(), "variance", v, &v.to_csv(), &v.chart()).unwrap();
    let back: VarianceReport =
        serde_json::from_str(&std::fs::read_to_string(&wv.json).unwrap()).unwrap();
    assert!(close(
        &[back.ratio, back.sets[0].total_m2],
        &[v.ratio, v.sets[0].total_m2]
    ));
    let csv = Csv::parse(&std::fs::read_to_string(&wv.csv).unwrap(), "variance.csv").unwrap();
    let totals = csv.column_f64("total_m2").unwrap();
    assert!((totals[0].unwrap() - v.sets[0].total_m2).abs() < 1e-6);

    let p = pose_report();
    let wp = write_all(dir.path(), "pose_invariance", p, &p.to_csv(), &p.chart()).unwrap();
    let back: PoseInvarianceReport =
        serde_json::from_str(&std::fs::read_to_string(&wp.json).unwrap()).unwrap();
    assert!(close(&[back.mean_mm], &[p.mean_mm]));
    assert_eq!(back.regions.len(), p.regions.len());
    assert_eq!(back.regions[0].bone, p.regions[0].bone);
    let img = image::open(&wp.png.path).unwrap();
    assert_eq!((img.width(), img.height()), PLOT_SIZE);

    let c = clustering_report();
    let wc = write_all(dir.path(), "clustering", c, &c.to_csv(), &c.chart()).unwrap();
    let csv = Csv::parse(&std::fs::read_to_string(&wc.csv).unwrap(), "clustering.csv").unwrap();
    let sizes: f64 = csv.column_f64("size").unwrap().iter().flatten().sum();
    assert_eq!(sizes as usize, PEOPLE);
    let back: ClusteringReport =
        serde_json::from_str(&std::fs::read_to_string(&wc.json).unwrap()).unwrap();
    for (a, b) in back.clusters.iter().zip(&c.clusters) {
        assert_eq!((a.size, &a.members), (b.size, &b.members));
        assert!(close(
            &[a.coefficient, a.representative.stature_mm],
            &[b.coefficient, b.representative.stature_mm]
        ));
    }
}

/// Equal to 1e-12 relative (JSON float parsing may differ by an ulp).
fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1e-300))
}

#[test]
fn a_folder_mesh_of_the_wrong_topology_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = TriMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]);
    write_mesh_ply(
        &dir.path().join("a.ply"),
        &mesh,
        PlyEncoding::BinaryLittleEndian,
    )
    .unwrap();
    // The rest-pose copies of `synth population` are skipped.
    write_mesh_ply(
        &dir.path().join("a.canonical.ply"),
        &mesh,
        PlyEncoding::Ascii,
    )
    .unwrap();
    let ok = load_dir(dir.path(), 3).unwrap();
    assert_eq!(ok.names, vec!["a".to_string()]);
    assert_eq!(ok.bodies[0], mesh.positions);
    let err = load_dir(dir.path(), 13380).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("a.ply") && msg.contains("vertex count") && msg.contains("expected 13380"),
        "{msg}"
    );
    assert!(matches!(err, EvalError::BadData { .. }));
    let empty = tempfile::tempdir().unwrap();
    let msg = load_dir(empty.path(), 3).unwrap_err().to_string();
    assert!(msg.contains("no instance mesh"), "{msg}");
}

/// Persons registered by LARAP in [`larap_registrations`].
const REGISTERED: usize = 12;

/// LARAP registrations of the first [`REGISTERED`] people of the world
/// (seed 3): each scanned as 50,000 noisy surface samples (1.5 mm, seed =
/// person index, as `examples/make_default_model.rs` did at commit 703ed9e), registered with
/// the articulated start and `registration_options()`; with each person's
/// generated mesh (the truth). Body vertices, world m.
fn larap_registrations() -> &'static Vec<(Vec<Vec3>, Vec<Vec3>)> {
    static R: OnceLock<Vec<(Vec<Vec3>, Vec<Vec3>)>> = OnceLock::new();
    R.get_or_init(|| {
        let t0 = Instant::now();
        let assets = Assets::locate().unwrap();
        let registrar = BodyRegistrar::from_assets(&assets, registration_options()).unwrap();
        let w = world();
        let out: Vec<_> = (0..REGISTERED)
            .into_par_iter()
            .map(|i| {
                let person = w.ctx.people.person(i, None).unwrap();
                let scan = sample_surface(&person.mesh, 50_000, 0.0015, i as u64);
                let mut solver = registrar.solver().unwrap();
                let reg = registrar
                    .register(
                        &mut solver,
                        &scan.cloud,
                        StartMethod::Articulated,
                        &[],
                        &format!("person {i}"),
                    )
                    .unwrap();
                (reg.larap.vertices, person.mesh.positions)
            })
            .collect();
        eprintln!(
            "{REGISTERED} LARAP registrations in {:.1} s",
            t0.elapsed().as_secs_f64()
        );
        out
    })
}

/// Why the global curve on LARAP registrations flattens at ≈ 7 mm
/// (docs/evaluation.md "On LARAP registrations"): the global encoding's own
/// round trip (encode, decode into the input's encoded frames, no PCA) is
/// lossy on a registration, because the skeleton re-embedded in the
/// un-posed registration does not match the one embedded in the posed
/// registration (head and neck carry most of it), while on the generated
/// meshes it is sub-millimetre and the local encoding round-trips exactly
/// on both. Measured on persons 0-11 of seed 20,270,101: global 3.1-8.2 mm
/// on the registrations, 0.24-0.84 mm on the generated meshes; here (seed 3,
/// persons 0-11): 3.88-7.40 mm vs 0.34-0.65 mm, registrations 6.7-11.1 mm
/// from the truth. Guards: registrations' global
/// round trip > 2 mm and > 3 × the generated meshes', generated < 1 mm,
/// local < 1e-3 mm on both, the registrations within 15 mm of the truth.
#[test]
fn on_larap_registrations_the_global_round_trip_is_lossy_and_the_local_exact() {
    let ctx = &world().ctx;
    let regs = larap_registrations();
    let round_trip = |kind: EncodingKind, mesh: &[Vec3]| {
        let own = ctx.encode(kind, mesh).unwrap();
        let back = ctx.decode_own_pose(kind, &own.features, &own).unwrap();
        mean_distance_mm(&back, mesh)
    };
    let (mut global_reg, mut global_truth) = (0.0, 0.0);
    for (i, (reg, truth)) in regs.iter().enumerate() {
        let vs_truth = mean_distance_mm(reg, truth);
        let g_reg = round_trip(EncodingKind::Global, reg);
        let g_truth = round_trip(EncodingKind::Global, truth);
        let l_reg = round_trip(EncodingKind::Local, reg);
        let l_truth = round_trip(EncodingKind::Local, truth);
        eprintln!(
            "person {i}: registration vs truth {vs_truth:.2} mm; global round trip {g_reg:.2} mm (generated {g_truth:.2}); local {l_reg:.1e} ({l_truth:.1e}) mm"
        );
        assert!(vs_truth < 15.0, "person {i}: registration {vs_truth} mm");
        assert!(
            l_reg < 1e-3 && l_truth < 1e-3,
            "person {i}: local {l_reg} / {l_truth} mm"
        );
        assert!(
            g_truth < 1.0,
            "person {i}: global on the generated mesh {g_truth} mm"
        );
        global_reg += g_reg / REGISTERED as f64;
        global_truth += g_truth / REGISTERED as f64;
    }
    assert!(
        global_reg > 2.0 && global_reg > 3.0 * global_truth,
        "guard: global round trip {global_reg:.2} mm on registrations vs {global_truth:.2} mm"
    );
}

/// The generalization curves (vertex, global, local; 3 folds of 4, so M ≤ 7)
/// on the [`REGISTERED`] LARAP registrations and on the same people's
/// generated meshes. On the registrations the skeletal encodings still beat
/// the vertex model (local < global < vertex at M = 7), but the global
/// curve sits well above its generated-mesh counterpart (its round-trip
/// floor, test above). Measured (seed 3, persons 0-11) at M = 7: vertex
/// 37.41 / 37.51 mm, global 9.35 / 4.49, local 5.36 / 2.89 (registrations /
/// generated). The 100-people figures are in docs/evaluation.md
/// ("On LARAP registrations": M = 10 local 3.31, global 7.44, vertex
/// 13.15 mm vs 1.51, 2.12, 13.92 on the generated meshes).
#[test]
fn on_larap_registrations_skeletal_encodings_still_generalize_best() {
    let w = world();
    let regs = larap_registrations();
    let options = GeneralizationOptions {
        folds: 3,
        max_components: 7,
        seed: 11,
        encodings: vec![
            EncodingKind::Vertex,
            EncodingKind::Global,
            EncodingKind::Local,
        ],
    };
    let set = |source: &str, bodies: Vec<Vec<Vec3>>| Dataset {
        source: source.into(),
        names: (0..bodies.len())
            .map(|i| format!("person_{i:04}"))
            .collect(),
        bodies,
    };
    let registered = set("LARAP", regs.iter().map(|r| r.0.clone()).collect());
    let generated = set("generated", regs.iter().map(|r| r.1.clone()).collect());
    let on_reg = generalization(&w.ctx, &registered, &options, &quiet).unwrap();
    let on_gen = generalization(&w.ctx, &generated, &options, &quiet).unwrap();
    let at = |r: &GeneralizationReport, k| r.error_at(k, 7).unwrap();
    for k in [
        EncodingKind::Vertex,
        EncodingKind::Global,
        EncodingKind::Local,
    ] {
        eprintln!(
            "{k:?} at M = 7: registrations {:.2} mm, generated {:.2} mm",
            at(&on_reg, k),
            at(&on_gen, k)
        );
    }
    let (v, g, l) = (
        at(&on_reg, EncodingKind::Vertex),
        at(&on_reg, EncodingKind::Global),
        at(&on_reg, EncodingKind::Local),
    );
    assert!(l < g && g < v, "local {l}, global {g}, vertex {v} mm");
    let g_gen = at(&on_gen, EncodingKind::Global);
    assert!(
        g > 1.5 * g_gen,
        "global {g} mm on registrations vs {g_gen} mm generated"
    );
}
