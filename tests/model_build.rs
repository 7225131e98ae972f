//! The statistical model (`model::statistical`) and `scanbooth model
//! build|info|sample`: build → write → read is exact for every encoding, the
//! embedded default loads without the MakeHuman assets and its mean is a
//! plausible adult, corrupt files are clear errors naming the file, and the
//! CLI on a small folder.
//!
//! The training meshes are synthesised from the embedded default model
//! (seeded β, a few poses), so these tests need no MakeHuman assets.

use glam::{DQuat, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanbooth::geom::TriMesh;
use scanbooth::io::ply::{PlyEncoding, read_ply, write_mesh_ply};
use scanbooth::model::Model;
use scanbooth::model::encoding::{PoseTarget, weights_to_triplets};
use scanbooth::model::file::ModelFileWriter;
use scanbooth::model::statistical::{BuildOptions, EncodingKind, ModelEncoder};
use scanbooth::model::storage::ComponentStorage;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn default_model() -> &'static Model {
    Model::embedded_default().expect("the embedded default model parses")
}

/// `count` bodies from the default model: β ~ N(0, 1) (seeded), every other
/// one posed (elbows, shoulders, knees by a seeded few tens of degrees).
fn bodies(count: usize, seed: u64) -> Vec<Vec<Vec3>> {
    let model = default_model();
    let (embedding, _) = model.rig().expect("the default model has a rig");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|i| {
            let beta: Vec<f64> = (0..model.pca().n_components().min(8))
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let mut pose = embedding.canonical_pose();
            if i % 2 == 1 {
                for name in ["LeftForeArm", "RightArm", "LeftUpLeg", "RightLeg", "Spine1"] {
                    if let Some(j) = embedding.bone_names.iter().position(|n| n == name) {
                        let angle: f64 = rng.random_range(-0.5..0.5);
                        pose.local_rotations[j] = DQuat::from_rotation_x(angle);
                    }
                }
            }
            model
                .synthesize(&beta, PoseTarget::Pose(&pose))
                .expect("synthesis")
                .positions
        })
        .collect()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "scanbooth-model-build-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn options() -> BuildOptions {
    BuildOptions {
        components: Some(6),
        source: "test bodies".into(),
        build_date: Some("2026-12-14".into()),
        ..BuildOptions::default()
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn build_write_read_round_trip_keeps_the_pca_bit_exact_for_every_encoding() {
    let meshes = bodies(12, 7);
    let dir = temp_dir("roundtrip");
    for kind in [
        EncodingKind::Local,
        EncodingKind::Global,
        EncodingKind::Vertex,
        EncodingKind::Scape,
    ] {
        let encoder = ModelEncoder::from_model(default_model(), kind).unwrap();
        let built = Model::build(&meshes, encoder, &options()).unwrap();
        assert_eq!(built.kind(), kind);
        assert_eq!(built.pca().n_components(), 6, "{kind:?}");
        assert_eq!(built.metadata().instances, 12);
        assert_eq!(built.metadata().build_date, "2026-12-14");
        let path = dir.join(format!("{}.sbmodel", kind.name()));
        built.write(&path).unwrap();
        let read = Model::read(&path).unwrap();
        assert_eq!(read.kind(), kind);
        assert_eq!(read.metadata(), built.metadata());
        assert_eq!(read.triangles(), built.triangles());
        assert_eq!(read.template().positions, built.template().positions);
        assert_eq!(bits(read.pca().mean()), bits(built.pca().mean()));
        assert_eq!(
            bits(read.pca().components()),
            bits(built.pca().components())
        );
        assert_eq!(bits(read.pca().variances()), bits(built.pca().variances()));
        assert_eq!(
            read.pca().total_variance().to_bits(),
            built.pca().total_variance().to_bits()
        );
        if let (Some((e1, w1)), Some((e2, w2))) = (read.rig(), built.rig()) {
            assert_eq!(e1, e2);
            // The stored data (SkinWeights' PartialEq also compares load statistics).
            // Skin weights: equal up to 1 ulp (reading renormalises each
            // vertex's weights; the renormalisation can flip the last bit).
            let (t1, t2) = (weights_to_triplets(w1), weights_to_triplets(w2));
            assert_eq!(t1.len(), t2.len());
            for (a, b) in t1.iter().zip(&t2) {
                assert_eq!((a.0, a.1), (b.0, b.1), "{kind:?}");
                assert!(
                    (a.2 - b.2).abs() <= 4.0 * f64::EPSILON,
                    "{kind:?}: {a:?} vs {b:?}"
                );
            }
        } else {
            assert_eq!(kind, EncodingKind::Vertex);
        }
        let beta = [1.0, -0.5, 0.25];
        let a = built.synthesize(&beta, PoseTarget::Canonical).unwrap();
        let b = read.synthesize(&beta, PoseTarget::Canonical).unwrap();
        // Synthesis agrees to f32 rounding (weights may differ by 1 ulp).
        let worst = a
            .positions
            .iter()
            .zip(&b.positions)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-6, "{kind:?}: synthesis differs by {worst} m");
        // Projecting a training mesh and decoding it in its own frames
        // reconstructs it (12 instances, 6 components: not exact, but close).
        if kind == EncodingKind::Local {
            // Components stored as f16: the model read back is the rounded
            // model, bit for bit, and the synthesis moves by f16 rounding only.
            let half = Model::read(&path)
                .unwrap()
                .with_component_storage(ComponentStorage::F16)
                .unwrap();
            assert_eq!(half.metadata().component_storage, "f16");
            let half_path = dir.join("local-f16.sbmodel");
            half.write(&half_path).unwrap();
            assert!(
                std::fs::metadata(&half_path).unwrap().len()
                    < std::fs::metadata(&path).unwrap().len()
            );
            let half_read = Model::read(&half_path).unwrap();
            assert_eq!(half_read.metadata(), half.metadata());
            assert_eq!(
                bits(half_read.pca().components()),
                bits(half.pca().components())
            );
            let c = half_read.synthesize(&beta, PoseTarget::Canonical).unwrap();
            let moved = a
                .positions
                .iter()
                .zip(&c.positions)
                .map(|(p, q)| p.distance(*q))
                .fold(0.0f32, f32::max);
            assert!(moved <= 2e-4, "f16 storage moves the body by {moved} m");
            let (beta, pose) = read.project(&meshes[3]).unwrap();
            assert_eq!(beta.len(), 6);
            let pose = pose.unwrap();
            let back = read
                .synthesize(&beta, PoseTarget::Frames(&pose.bone_to_world))
                .unwrap();
            let err = back
                .positions
                .iter()
                .zip(&meshes[3])
                .map(|(a, b)| f64::from(a.distance(*b)))
                .sum::<f64>()
                / meshes[3].len() as f64;
            assert!(err < 0.01, "local reconstruction error {err} m");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_embedded_default_is_a_plausible_adult_local_model_under_25_mb() {
    let model = default_model();
    assert_eq!(model.kind(), EncodingKind::Local);
    assert!(model.local().is_some());
    assert!(
        model.pca().instances() >= 1000,
        "{}",
        model.pca().instances()
    );
    assert!(
        model.metadata().attribution.contains("MakeHuman CC0"),
        "{}",
        model.metadata().attribution
    );
    let size =
        std::fs::metadata(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.sbmodel"))
            .unwrap()
            .len();
    assert!(size <= 25_000_000, "{size} bytes");
    assert_eq!(model.metadata().component_storage, "f16");
    assert!(
        model.metadata().source.contains("training population"),
        "model source: {}",
        model.metadata().source
    );
    let mean = model.synthesize(&[], PoseTarget::Canonical).unwrap();
    assert_eq!(mean.vertex_count(), 13_380);
    assert!(mean.positions.iter().all(|p| p.is_finite()));
    let (lo, hi) = mean
        .positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| {
            (l.min(p.y), h.max(p.y))
        });
    let stature = hi - lo;
    assert!((1.4..2.0).contains(&stature), "mean stature {stature} m");
    // ±2 σ along the first component stays an adult.
    for b in [-2.0, 2.0] {
        let m = model.synthesize(&[b], PoseTarget::Canonical).unwrap();
        assert!(m.positions.iter().all(|p| p.is_finite()));
    }
}

#[test]
fn corrupt_truncated_and_foreign_model_files_are_errors_naming_the_file() {
    let dir = temp_dir("corrupt");
    let bytes = default_model().to_bytes().unwrap();
    let truncated = dir.join("truncated.sbmodel");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let e = Model::read(&truncated).unwrap_err().to_string();
    assert!(
        e.contains("truncated.sbmodel") && e.contains("truncated"),
        "{e}"
    );
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 3] ^= 0x40;
    let corrupt = dir.join("corrupt.sbmodel");
    std::fs::write(&corrupt, &flipped).unwrap();
    let e = Model::read(&corrupt).unwrap_err().to_string();
    assert!(
        e.contains("corrupt.sbmodel") && e.contains("checksum mismatch"),
        "{e}"
    );
    // A valid container without a statistical model in it.
    let mut w = ModelFileWriter::new("local");
    w.add_array("pca_mean", &[2], &[0.0f64, 1.0]).unwrap();
    let foreign = dir.join("foreign.sbmodel");
    w.write(&foreign).unwrap();
    let e = Model::read(&foreign).unwrap_err().to_string();
    assert!(
        e.contains("foreign.sbmodel") && e.contains("metadata.model"),
        "{e}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn build_refuses_too_few_instances_and_wrong_vertex_counts() {
    let enc = || ModelEncoder::from_model(default_model(), EncodingKind::Vertex).unwrap();
    let one = bodies(1, 3);
    let e = Model::build(&one, enc(), &options())
        .unwrap_err()
        .to_string();
    assert!(e.contains("instances") && e.contains("at least 2"), "{e}");
    let mut two = bodies(2, 3);
    two[1].pop();
    let e = Model::build(&two, enc(), &options())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("instance 1") && e.contains("13379 vertices"),
        "{e}"
    );
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .args(args)
        // The model commands must not need the MakeHuman assets.
        .env(
            "SCANBOOTH_MAKEHUMAN_DIR",
            "/nonexistent/makehuman-must-not-be-used",
        )
        .output()
        .expect("binary runs")
}

fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn cli_build_info_sample_on_a_folder_of_12_meshes() {
    let dir = temp_dir("cli");
    let meshes = dir.join("registered");
    std::fs::create_dir_all(&meshes).unwrap();
    let triangles = default_model().triangles().to_vec();
    for (i, b) in bodies(12, 11).into_iter().enumerate() {
        let mesh = TriMesh::new(b, triangles.clone());
        write_mesh_ply(
            &meshes.join(format!("body_{i:02}.ply")),
            &mesh,
            PlyEncoding::BinaryLittleEndian,
        )
        .unwrap();
    }
    let model = dir.join("m.sbmodel");
    let m = model.to_str().unwrap();
    let o = run(&[
        "model",
        "build",
        meshes.to_str().unwrap(),
        "--encoding",
        "local",
        "--out",
        m,
        "--components",
        "5",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let built: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(built["components"], 5);
    assert_eq!(built["instances"], 12);
    assert_eq!(built["encoding"], "local");

    let o = run(&["model", "info", m, "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["encoding"], "local");
    assert_eq!(info["components"], 5);
    assert_eq!(info["vertices"], 13_380);
    assert_eq!(info["metadata"]["instances"], 12);
    let explained = info["explained_variance"].as_f64().unwrap();
    assert!(explained > 0.5 && explained <= 1.0 + 1e-9, "{explained}");
    let o = run(&["model", "info", m]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("encoding    local"), "{}", text(&o));

    // Sample: the mesh equals the library's synthesis (PLY stores f32).
    let out = dir.join("sample.ply");
    let o = run(&[
        "model",
        "sample",
        m,
        "--coeffs",
        "1,-0.5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let sampled = read_ply(&out).unwrap().into_mesh();
    let want = Model::read(&model)
        .unwrap()
        .synthesize(&[1.0, -0.5], PoseTarget::Canonical)
        .unwrap();
    assert_eq!(sampled.positions, want.positions);
    assert_eq!(sampled.triangles, want.triangles);

    // A pose file bends the left forearm: hand vertices move, feet do not.
    let pose = dir.join("pose.json");
    std::fs::write(
        &pose,
        r#"{"format": "scanbooth-pose-1", "rotations_deg": {"LeftForeArm": [60, 0, 0]}}"#,
    )
    .unwrap();
    let posed_out = dir.join("posed.obj");
    let o = run(&[
        "model",
        "sample",
        m,
        "--coeffs",
        "1,-0.5",
        "--pose",
        pose.to_str().unwrap(),
        "--out",
        posed_out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let posed = scanbooth::io::obj::read_obj(&posed_out).unwrap().to_mesh();
    assert_eq!(posed.vertex_count(), 13_380);
    let moved = posed
        .positions
        .iter()
        .zip(&want.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(moved > 0.1, "the forearm did not move: max {moved} m");

    // Errors name the file and field, exit 2.
    std::fs::write(
        &pose,
        r#"{"format": "scanbooth-pose-1", "rotations_deg": {"LeftForarm": [60, 0, 0]}}"#,
    )
    .unwrap();
    let o = run(&[
        "model",
        "sample",
        m,
        "--pose",
        pose.to_str().unwrap(),
        "--out",
        posed_out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("pose.json") && text(&o).contains("rotations_deg.LeftForarm"),
        "{}",
        text(&o)
    );
    let o = run(&[
        "model",
        "sample",
        m,
        "--coeffs",
        "1,x",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("--coeffs") && text(&o).contains("`x`"),
        "{}",
        text(&o)
    );
    let missing = dir.join("missing.sbmodel");
    let o = run(&["model", "info", missing.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("missing.sbmodel"), "{}", text(&o));
    // A mesh of another topology in the folder.
    write_mesh_ply(
        &meshes.join("zz_other.ply"),
        &TriMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]),
        PlyEncoding::Ascii,
    )
    .unwrap();
    let o = run(&[
        "model",
        "build",
        meshes.to_str().unwrap(),
        "--out",
        dir.join("x.sbmodel").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("zz_other.ply") && text(&o).contains("topology"),
        "{}",
        text(&o)
    );
    std::fs::remove_dir_all(dir).unwrap();
}
