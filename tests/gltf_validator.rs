//! The skinned GLB: read back with the `gltf` crate (bind-pose positions
//! exact, weights sum to 1, joints and inverse bind matrices consistent with
//! the node hierarchy), and — ignored in a plain `cargo test`, run by
//! .ci/test — the Khronos glTF validator (npm `gltf-validator`, through
//! `tools/gltf-validate`) reports no error on the GLB of the real MakeHuman
//! body with the `cmu_mb` rig and its weights.

use glam::{DMat4, DVec3, Mat4, Vec3};
use scanbooth::body::assets::Assets;
use scanbooth::body::pose::Poser;
use scanbooth::body::template::Template;
use scanbooth::geom::{RigidTransform, TriMesh};
use scanbooth::io::gltf::{
    GltfBone, SkinnedMesh, encode_skinned_glb, generator, write_skinned_glb,
};
use std::collections::HashMap;
use std::path::Path;

/// The MakeHuman template body in its rest pose, skinned to `cmu_mb`.
fn body() -> SkinnedMesh {
    let assets = Assets::locate().expect("MakeHuman assets missing: run fixtures/makehuman/fetch");
    let template = Template::load(&assets).unwrap();
    let poser = Poser::load(&assets, &template, "cmu_mb").unwrap();
    let skeleton = poser
        .skeleton(&template, template.full_positions())
        .unwrap();
    let mesh = template.base_body_mesh();
    SkinnedMesh::new(&mesh, GltfBone::from_skeleton(&skeleton), poser.weights()).unwrap()
}

/// Two joints along +Y (hip at the origin, knee 0.5 m up, rotated 30° about
/// Z in the bind pose), a strip of 6 vertices weighted between them.
fn two_joints() -> SkinnedMesh {
    let knee =
        RigidTransform::from_axis_angle(DVec3::Z, 30f64.to_radians(), DVec3::new(0.0, 0.5, 0.0));
    let positions: Vec<Vec3> = (0..6)
        .map(|i| Vec3::new((i % 2) as f32 * 0.1, (i / 2) as f32 * 0.5, 0.0))
        .collect();
    let mesh = TriMesh::new(positions, vec![[0, 1, 3], [0, 3, 2], [2, 3, 5], [2, 5, 4]]);
    let weights = (0..6)
        .map(|i| match i / 2 {
            0 => vec![(0, 1.0)],
            1 => vec![(0, 0.5), (1, 0.5)],
            _ => vec![(1, 0.7), (0, 0.2), (1, 0.1)], // bone 1 twice: merged
        })
        .collect();
    SkinnedMesh {
        normals: vec![Vec3::Z; 6],
        positions: mesh.positions,
        triangles: mesh.triangles,
        bones: vec![
            GltfBone {
                name: "hip".into(),
                parent: None,
                bone_to_world: RigidTransform::default(),
            },
            GltfBone {
                name: "knee".into(),
                parent: Some(0),
                bone_to_world: knee,
            },
        ],
        weights,
    }
}

/// What the `gltf` crate reads back from a GLB.
struct ReadBack {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    indices: Vec<u32>,
    joints: Vec<[u16; 4]>,
    weights: Vec<[f32; 4]>,
    joint_names: Vec<String>,
    /// World matrix of each joint from the node hierarchy (f64 product).
    joint_world: Vec<DMat4>,
    inverse_bind: Vec<DMat4>,
    generator: Option<String>,
}

fn read_back(bytes: &[u8]) -> ReadBack {
    let gltf = gltf::Gltf::from_slice(bytes).unwrap();
    let blob = gltf.blob.as_deref();
    let get = |b: gltf::Buffer<'_>| match b.source() {
        gltf::buffer::Source::Bin => blob,
        gltf::buffer::Source::Uri(_) => None,
    };
    assert_eq!(gltf.meshes().count(), 1);
    assert_eq!(gltf.skins().count(), 1);
    let prim = gltf.meshes().next().unwrap().primitives().next().unwrap();
    assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
    let r = prim.reader(get);
    let skin = gltf.skins().next().unwrap();
    // Node world matrices by walking down from the scene's roots.
    let mut world: HashMap<usize, DMat4> = HashMap::new();
    let scene = gltf.default_scene().unwrap();
    let mut stack: Vec<(gltf::Node<'_>, DMat4)> =
        scene.nodes().map(|n| (n, DMat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let local = Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4();
        let w = parent * local;
        world.insert(node.index(), w);
        stack.extend(node.children().map(|c| (c, w)));
    }
    ReadBack {
        positions: r.read_positions().unwrap().collect(),
        normals: r.read_normals().unwrap().collect(),
        indices: r.read_indices().unwrap().into_u32().collect(),
        joints: r.read_joints(0).unwrap().into_u16().collect(),
        weights: r.read_weights(0).unwrap().into_f32().collect(),
        joint_names: skin
            .joints()
            .map(|j| j.name().unwrap_or("").to_string())
            .collect(),
        joint_world: skin.joints().map(|j| world[&j.index()]).collect(),
        inverse_bind: skin
            .reader(get)
            .read_inverse_bind_matrices()
            .unwrap()
            .map(|m| Mat4::from_cols_array_2d(&m).as_dmat4())
            .collect(),
        generator: gltf.document.as_json().asset.generator.clone(),
    }
}

/// Asserts the read-back file is the mesh: positions bit-exact, indices,
/// weights summing to 1 ± 1e-6, joints named and in range, and every
/// joint's world matrix times its inverse bind matrix the identity (so the
/// bind pose is the rest pose); returns the largest LBS displacement (m) of
/// a vertex skinned with the file's own data at the bind pose.
fn check_read_back(mesh: &SkinnedMesh, back: &ReadBack) -> f64 {
    let expect: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
    assert_eq!(back.positions, expect, "bind pose positions are not exact");
    let tris: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    assert_eq!(back.indices, tris);
    assert_eq!(back.normals.len(), mesh.positions.len());
    for n in &back.normals {
        assert!((Vec3::from_array(*n).length() - 1.0).abs() < 1e-6);
    }
    let names: Vec<&str> = mesh.bones.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(back.joint_names, names);
    for (v, w) in back.weights.iter().enumerate() {
        let sum: f64 = w.iter().map(|&x| f64::from(x)).sum();
        assert!(
            (sum - 1.0).abs() <= 1e-6,
            "vertex {v}: weights sum to {sum}"
        );
        assert!(w.iter().all(|&x| x >= 0.0));
    }
    for (j, (world, ibm)) in back.joint_world.iter().zip(&back.inverse_bind).enumerate() {
        let err = (*world * *ibm - DMat4::IDENTITY)
            .to_cols_array()
            .iter()
            .fold(0f64, |m, v| m.max(v.abs()));
        assert!(
            err < 1e-5,
            "joint {j}: world · inverse bind differs from I by {err}"
        );
        let frame = mesh.bones[j].bone_to_world.to_mat4();
        let ferr = (*world - frame)
            .to_cols_array()
            .iter()
            .fold(0f64, |m, v| m.max(v.abs()));
        assert!(
            ferr < 1e-5,
            "joint {j}: node hierarchy gives a frame off by {ferr}"
        );
    }
    // LBS at the bind pose with the file's data moves nothing.
    let mut max_move = 0f64;
    for (v, p) in back.positions.iter().enumerate() {
        let p = Vec3::from_array(*p).as_dvec3();
        let mut skinned = DVec3::ZERO;
        for (k, &j) in back.joints[v].iter().enumerate() {
            let j = j as usize;
            assert!(j < mesh.bones.len(), "vertex {v}: joint {j} out of range");
            let m = back.joint_world[j] * back.inverse_bind[j];
            skinned += f64::from(back.weights[v][k]) * m.transform_point3(p);
        }
        max_move = max_move.max((skinned - p).length());
    }
    max_move
}

#[test]
fn two_joint_glb_reads_back_exactly() {
    let mesh = two_joints();
    let (bytes, report) = encode_skinned_glb(&mesh).unwrap();
    assert_eq!(&bytes[0..4], b"glTF");
    assert_eq!(report.bytes, bytes.len());
    assert_eq!(bytes.len() % 4, 0);
    let back = read_back(&bytes);
    let moved = check_read_back(&mesh, &back);
    assert!(moved < 1e-6, "bind-pose LBS moved a vertex by {moved} m");
    assert_eq!(back.generator.as_deref(), Some(generator().as_str()));
    assert!(generator().starts_with("scanbooth "));
    // Vertex 4: bone 1 (0.7 + 0.1 merged) and bone 0 (0.2).
    assert_eq!(back.joints[4][..2], [1, 0]);
    assert!((back.weights[4][0] - 0.8).abs() < 1e-6 && (back.weights[4][1] - 0.2).abs() < 1e-6);
    assert_eq!(report.max_dropped_weight, 0.0);
    assert!(report.joints_u8);
}

#[test]
fn the_body_glb_reads_back_with_its_skeleton_and_weights() {
    let mesh = body();
    assert_eq!(mesh.bones.len(), 31);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("body.glb");
    let report = write_skinned_glb(&path, &mesh).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), report.bytes);
    let back = read_back(&bytes);
    let moved = check_read_back(&mesh, &back);
    assert!(moved < 1e-5, "bind-pose LBS moved a vertex by {moved} m");
    // The truncation to four influences (docs/outputs.md states the figure).
    println!(
        "body.glb: {} bytes, {} vertices truncated to 4 influences, max dropped weight {:.4}",
        report.bytes, report.truncated_vertices, report.max_dropped_weight
    );
    assert!(
        report.max_dropped_weight < 0.125 && report.truncated_vertices == 883,
        "four influences drop up to {} of a vertex's weight on {} vertices (docs/outputs.md: 0.1238, 883)",
        report.max_dropped_weight,
        report.truncated_vertices
    );
    assert_eq!(report.normals_replaced, 0);
}

#[test]
fn an_inconsistent_mesh_is_refused_with_the_field_named() {
    let mut mesh = two_joints();
    mesh.weights[3] = vec![(5, 1.0)];
    let err = encode_skinned_glb(&mesh).unwrap_err().to_string();
    assert!(
        err.contains("weights[3]") && err.contains("bone index 5"),
        "{err}"
    );
    let mut mesh = two_joints();
    mesh.weights[2] = vec![(0, 0.0)];
    let err = encode_skinned_glb(&mesh).unwrap_err().to_string();
    assert!(
        err.contains("weights[2]") && err.contains("positive"),
        "{err}"
    );
    let mut mesh = two_joints();
    mesh.normals.pop();
    let err = encode_skinned_glb(&mesh).unwrap_err().to_string();
    assert!(
        err.contains("normals") && err.contains("expected 6"),
        "{err}"
    );
    let mut mesh = two_joints();
    mesh.bones[1].bone_to_world.rotation.x_axis *= 2.0;
    let err = encode_skinned_glb(&mesh).unwrap_err().to_string();
    assert!(err.contains("bones[1].bone_to_world"), "{err}");
}

/// Runs `tools/gltf-validate` on `path`; returns (success, stdout).
fn validate(path: &Path) -> (bool, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/gltf-validate");
    let out = std::process::Command::new("bash")
        .arg(&script)
        .arg(path)
        .output()
        .expect("running tools/gltf-validate (needs node and npm)");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    (out.status.success(), stdout)
}

#[test]
#[ignore = "needs node + npm (gltf-validator); run by .ci/test"]
fn khronos_validator_reports_no_errors_on_the_body_glb() {
    let dir = tempfile::tempdir().unwrap();
    for (name, mesh) in [("body.glb", body()), ("two_joints.glb", two_joints())] {
        let path = dir.path().join(name);
        write_skinned_glb(&path, &mesh).unwrap();
        let (ok, stdout) = validate(&path);
        assert!(ok, "validator failed on {name}:\n{stdout}");
        assert!(
            stdout.contains(": 0 errors, 0 warnings"),
            "{name}:\n{stdout}"
        );
    }
}
