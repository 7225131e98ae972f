//! The fuzz seed corpora (fuzz/seeds/<target>, committed) go through the same
//! parsers the fuzz targets call, so the seeds stay valid inputs that reach
//! deep into each parser (a seed that no longer parses would leave the
//! fuzzer starting from the error path only). Crashes the fuzzer finds are
//! added here as regression inputs with the error they must give.

use std::path::{Path, PathBuf};

fn seeds(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/seeds")
        .join(target);
    let mut out: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let p = e.unwrap().path();
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect();
    out.sort();
    assert!(!out.is_empty(), "{}: no seeds", dir.display());
    out
}

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

#[test]
fn ply_seeds_parse_to_their_contents() {
    for (p, bytes) in seeds("ply") {
        let ply = scanbooth::io::ply::parse_ply(&bytes, &name(&p)).unwrap();
        match name(&p).as_str() {
            "tri_ascii.ply" => {
                assert_eq!(ply.cloud.positions.len(), 3);
                assert_eq!(ply.triangles, vec![[0, 1, 2]]);
            }
            "cloud_bin.ply" => {
                assert_eq!(ply.cloud.positions.len(), 2);
                assert!(ply.triangles.is_empty());
                assert_eq!(ply.cloud.positions[1], glam::Vec3::new(1.0, 0.5, 1.0));
            }
            other => panic!("unexpected seed {other}: add its expected contents here"),
        }
    }
}

#[test]
fn obj_seed_parses_with_its_groups() {
    for (p, bytes) in seeds("obj") {
        let obj = scanbooth::io::obj::parse_obj(&bytes, &name(&p)).unwrap();
        assert_eq!(obj.positions.len(), 4, "{}", p.display());
        assert_eq!(obj.triangles.len(), 3);
        let groups: Vec<&str> = obj.groups.iter().map(|g| g.name.as_str()).collect();
        assert_eq!(groups, ["body", "joint-head"]);
    }
}

#[test]
fn depth_png_seed_decodes() {
    for (p, bytes) in seeds("depth_png") {
        let img = scanbooth::io::depth_png::decode_depth_png(&bytes, &name(&p)).unwrap();
        assert_eq!((img.width, img.height), (160, 120), "{}", p.display());
        assert!(img.data.iter().any(|&d| d > 0));
    }
}

#[test]
fn rig_seeds_give_a_rig_or_an_error_naming_the_field() {
    for (p, bytes) in seeds("rig") {
        let text = String::from_utf8(bytes).unwrap();
        let r = scanbooth::calib::Rig::from_json_str(&text, &name(&p));
        match name(&p).as_str() {
            "two-cameras.json" => assert_eq!(r.unwrap().cameras.len(), 2),
            "typo-fxx.json" => {
                let e = r.unwrap_err().to_string();
                assert!(e.contains("fxx"), "{e}");
            }
            other => panic!("unexpected seed {other}: add its expected result here"),
        }
    }
}

#[test]
fn manifest_seed_parses() {
    for (p, bytes) in seeds("manifest") {
        let m = scanbooth::io::session::parse_manifest(&bytes, &name(&p)).unwrap();
        assert_eq!(m.cameras.len(), 6, "{}", p.display());
        assert_eq!(m.shots.len(), 2);
    }
}

#[test]
fn target_seed_parses() {
    for (p, bytes) in seeds("target") {
        let t = scanbooth::body::target::Target::parse(&bytes, &name(&p)).unwrap();
        assert_eq!(t.indices(), &[0, 5], "{}", p.display());
    }
}

/// The model-file seed: a 2-component PCA over 4 dimensions. Regenerate with
/// `cargo test --test fuzz_seeds write_model_file_seed -- --ignored`.
fn seed_pca() -> scanbooth::model::pca::Pca {
    // Orthonormal columns e0 = (1,0,0,0), e1 = (0,0.6,0.8,0), stored [M, D].
    let components = vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.8, 0.0];
    scanbooth::model::pca::Pca::from_parts(
        vec![0.5, 1.0, -0.25, 2.0],
        components,
        vec![4.0, 1.0],
        5.5,
        10,
    )
    .unwrap()
}

#[test]
#[ignore]
fn write_model_file_seed() {
    let mut w = scanbooth::model::file::ModelFileWriter::new("local");
    seed_pca().write_to(&mut w).unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/model_file/pca2x4.sbmodel");
    w.write(&path).unwrap();
}

#[test]
fn model_file_seed_holds_its_pca() {
    for (p, bytes) in seeds("model_file") {
        let file = scanbooth::model::file::ModelFile::parse(bytes, &p).unwrap();
        assert_eq!(file.encoding(), "local");
        let pca = scanbooth::model::pca::Pca::read_from(&file).unwrap();
        assert_eq!(pca, seed_pca(), "{}", p.display());
    }
}

#[test]
fn landmark_seed_parses() {
    for (p, bytes) in seeds("landmarks") {
        let text = String::from_utf8(bytes).unwrap();
        let lm =
            scanbooth::register::larap::batch::parse_landmarks(&text, &name(&p), 13_380).unwrap();
        assert_eq!(lm.len(), 2);
        assert_eq!(lm[1].0, 4121);
        assert_eq!(lm[1].1, glam::Vec3::new(0.02, 1.05, 0.15));
    }
}
