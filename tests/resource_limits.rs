//! Hostile headers are refused before any large allocation:
//! each small file claims a huge size, and `scanbooth info` runs on it
//! in a child process whose address space is limited to 128 MiB
//! (`ulimit -v`). An attempt to allocate what the header claims would abort
//! the child (allocation failure → SIGABRT); a refusal is the bad-input
//! exit code 2 with a message naming the file and the claim.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

/// Address-space limit of the child, KiB.
const LIMIT_KIB: u64 = 128 * 1024;

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_scanbooth"))
}

/// `scanbooth info FILE` with the address space limited to [`LIMIT_KIB`].
fn info_limited(file: &Path) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {LIMIT_KIB} && exec \"$0\" info \"$1\""))
        .arg(bin())
        .arg(file)
        .output()
        .unwrap()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    let mut f = std::fs::File::create(&path).unwrap();
    f.write_all(bytes).unwrap();
    path
}

/// Asserts a refusal: exit 2, and stderr names the file and every `needle`.
fn assert_refused(file: &Path, needles: &[&str]) {
    let o = info_limited(file);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}: status {:?}, stderr: {stderr}",
        file.display(),
        o.status
    );
    let name = file.file_name().unwrap().to_string_lossy();
    assert!(stderr.contains(name.as_ref()), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "expected `{n}` in: {stderr}");
    }
}

#[test]
fn the_limited_child_still_reads_a_normal_file() {
    // The limit itself must not be what makes the child fail: a valid
    // 640×480 depth PNG and a small PLY read fine under it.
    let tmp = tempfile::tempdir().unwrap();
    let ply = write(
        tmp.path(),
        "ok.ply",
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
    );
    let o = info_limited(&ply);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains('3'), "{stdout}");
    let depth = scanbooth::io::depth_png::DepthImage {
        width: 640,
        height: 480,
        data: (0..640u32 * 480).map(|i| (i % 4000) as u16).collect(),
    };
    let png = tmp.path().join("ok.png");
    scanbooth::io::depth_png::write_depth_png(&png, &depth).unwrap();
    let o = info_limited(&png);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("640"));
}

#[test]
fn a_ply_claiming_a_trillion_vertices_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    for format in ["ascii", "binary_little_endian"] {
        let text = format!(
            "ply\nformat {format} 1.0\nelement vertex 1000000000000\nproperty float x\n\
property float y\nproperty float z\nend_header\n"
        );
        let mut bytes = text.into_bytes();
        bytes.extend_from_slice(&[0u8; 24]);
        let f = write(tmp.path(), &format!("huge-{format}.ply"), &bytes);
        assert_refused(&f, &["1000000000000"]);
    }
}

#[test]
fn a_ply_face_list_claiming_more_faces_than_the_file_holds_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
property float y\nproperty float z\nelement face 4000000000\n\
property list uchar int vertex_indices\nend_header\n"
        .to_vec();
    bytes.extend_from_slice(&[0u8; 36]);
    let f = write(tmp.path(), "faces.ply", &bytes);
    assert_refused(&f, &["4000000000"]);
}

#[test]
fn a_png_declaring_100000_by_100000_pixels_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let f = write(
        tmp.path(),
        "huge.png",
        &common::png_header(0, 16, 100_000, 100_000),
    );
    assert_refused(&f, &["100000x100000"]);
}

#[test]
fn an_obj_face_of_a_million_indices_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let mut text = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\nf");
    for i in 0..1_000_000u32 {
        text.push_str(if i % 3 == 0 {
            " 1"
        } else if i % 3 == 1 {
            " 2"
        } else {
            " 3"
        });
    }
    text.push('\n');
    let f = write(tmp.path(), "million.obj", text.as_bytes());
    assert_refused(&f, &["65536 vertices"]);
}

fn model_file(header: &str) -> Vec<u8> {
    // SBMODEL preamble (magic, version, header length, file length), the
    // JSON header, no data, CRC-32 of everything before it (docs/model-format.md).
    let mut b = Vec::new();
    b.extend_from_slice(b"SBMODEL\0");
    b.extend_from_slice(&1u32.to_le_bytes());
    b.extend_from_slice(&(header.len() as u32).to_le_bytes());
    let file_len = 24 + header.len() + 4;
    b.extend_from_slice(&(file_len as u64).to_le_bytes());
    b.extend_from_slice(header.as_bytes());
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

#[test]
fn a_model_file_claiming_huge_dimensions_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let header = r#"{"encoding":"local","software":"test","metadata":{},"arrays":[{"name":"pca_components","dtype":"f32","shape":[1000000,1000000],"offset":24,"length":4000000000000}]}"#;
    let bytes = model_file(header);
    assert!(bytes.len() < 256);
    let f = write(tmp.path(), "huge.sbmodel", &bytes);
    assert_refused(&f, &["pca_components", "1000000000000 f32 elements"]);
}
