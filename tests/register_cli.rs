//! `scanbooth register`: one scan, a batch folder with a bad file,
//! and bad inputs that name the file and the field. Needs the MakeHuman
//! cache (`fixtures/makehuman/fetch`).

use glam::Vec3;
use scanbooth::body::assets::Assets;
use scanbooth::body::population::{PopulationOptions, make_person, population_detail_modifiers};
use scanbooth::body::shape::Shaper;
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::io::ply::{PlyEncoding, read_ply, write_cloud_ply};
use scanbooth::register::larap::eval::{sample_surface, vertex_errors};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .args(args)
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

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("scanbooth-register-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Person `index` of the population (seed 2026) in the template's rest
/// pose, and a 30k-point noisy sample of its skin with normals.
fn person_scan(index: usize) -> (TriMesh, PointCloud) {
    let assets = Assets::locate()
        .unwrap_or_else(|e| panic!("MakeHuman assets missing ({e}): run fixtures/makehuman/fetch"));
    let shaper = Shaper::new(&assets).unwrap();
    let options = PopulationOptions {
        seed: 2026,
        ..Default::default()
    };
    let details = population_detail_modifiers(shaper.detail_names());
    let person = make_person(&shaper, &options, index, &details).unwrap();
    let mut full = shaper.shape(&person.shape).unwrap();
    shaper.template().ground(&mut full).unwrap();
    let truth = shaper.template().body_mesh(&full).unwrap();
    let sample = sample_surface(&truth, 30_000, 0.0015, 40 + index as u64);
    (truth, sample.cloud)
}

fn write_scan(path: &Path, cloud: &PointCloud) {
    write_cloud_ply(path, cloud, PlyEncoding::BinaryLittleEndian).unwrap();
}

#[test]
fn one_scan_is_registered_with_the_template_topology() {
    let dir = temp_dir("single");
    let (truth, cloud) = person_scan(0);
    let scan = dir.join("scan.ply");
    write_scan(&scan, &cloud);
    let out = dir.join("registered.ply");
    let o = run(&[
        "register",
        "--target",
        scan.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["start"], "articulated");
    assert_eq!(report["target_points"], 30_000);
    let iterations = report["iterations"].as_array().unwrap();
    assert!(!iterations.is_empty());
    assert!(iterations.iter().all(|it| it["e_reg"].is_f64()
        && it["kept"].as_u64().unwrap() > 6000
        && it["nn_ms"].is_f64()));
    let mesh = read_ply(&out).unwrap().into_mesh();
    assert_eq!(mesh.positions.len(), 13_380);
    assert_eq!(mesh.triangles, truth.triangles);
    let e = vertex_errors(&mesh.positions, &truth.positions);
    eprintln!(
        "CLI register, person 0 from 30k points: mean {:.2} mm, p95 {:.2} mm",
        e.mean * 1e3,
        e.p95 * 1e3
    );
    // Guard: measured 9.0 mm mean at 30k points (8.6 mm at 100k, tests/larap.rs).
    assert!(e.mean < 0.011, "mean vertex error {} m", e.mean);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_batch_registers_every_scan_and_reports_the_bad_one() {
    let dir = temp_dir("batch");
    let scans = dir.join("scans");
    std::fs::create_dir_all(&scans).unwrap();
    let (truth, cloud) = person_scan(1);
    write_scan(&scans.join("a.ply"), &cloud);
    // A cloud without normals cannot be registered.
    write_scan(
        &scans.join("b_no_normals.ply"),
        &PointCloud::from_positions(cloud.positions.clone()),
    );
    let out = dir.join("out");
    let o = run(&[
        "register",
        "--batch",
        scans.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--init",
        "rigid",
    ]);
    let all = text(&o);
    assert_eq!(o.status.code(), Some(1), "{all}");
    assert!(all.contains("registered 1 of 2 scans"), "{all}");
    assert!(
        all.contains("b_no_normals.ply") && all.contains("FAILED"),
        "{all}"
    );
    assert!(all.contains("nx ny nz"), "{all}");
    let mesh = read_ply(&out.join("a.ply")).unwrap().into_mesh();
    assert_eq!(mesh.positions.len(), 13_380);
    let e = vertex_errors(&mesh.positions, &truth.positions);
    eprintln!(
        "CLI batch, rigid start, person 1: mean {:.2} mm",
        e.mean * 1e3
    );
    // Guard: a rigid + uniform-scale start, then LARAP: measured 20.8 mm
    // (the articulated start halves it).
    assert!(e.mean < 0.024, "mean vertex error {} m", e.mean);
    assert!(!out.join("b_no_normals.ply").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_inputs_name_the_file_and_the_field() {
    let dir = temp_dir("bad");
    let scan = dir.join("scan.ply");
    let cloud = sample_surface(
        &TriMesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        ),
        500,
        0.0,
        1,
    )
    .cloud;
    write_scan(&scan, &cloud);
    let lm = dir.join("landmarks.json");
    std::fs::write(&lm, r#"[{"vertex": 12, "point": [0.1, 0.2]}]"#).unwrap();
    let out = dir.join("reg.ply");
    let o = run(&[
        "register",
        "--target",
        scan.to_str().unwrap(),
        "--landmarks",
        lm.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let all = text(&o);
    assert_eq!(o.status.code(), Some(2), "{all}");
    assert!(
        all.contains("landmarks.json") && all.contains("[0].point"),
        "{all}"
    );
    std::fs::write(&lm, r#"[{"vertex": 99999, "point": [0.1, 0.2, 0.3]}]"#).unwrap();
    let o = run(&[
        "register",
        "--target",
        scan.to_str().unwrap(),
        "--landmarks",
        lm.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let all = text(&o);
    assert_eq!(o.status.code(), Some(2), "{all}");
    assert!(all.contains("[0].vertex") && all.contains("13380"), "{all}");
    let missing = dir.join("nope.ply");
    let o = run(&[
        "register",
        "--target",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let all = text(&o);
    assert_eq!(o.status.code(), Some(2), "{all}");
    assert!(all.contains("nope.ply"), "{all}");
    assert!(!out.exists());
    std::fs::remove_dir_all(dir).unwrap();
}
