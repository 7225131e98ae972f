//! The model file (src/model/file.rs, docs/model-format.md): exact round
//! trips, every refusal (each naming the file and the field) before any
//! allocation sized by the header, the numpy-only Python reader, and
//! `scanbooth info` on a model file.

use scanbooth::inspect::{Inspection, inspect};
use scanbooth::model::file::{ModelFile, ModelFileError, ModelFileWriter, PREAMBLE_LEN};
use scanbooth::model::pca::{LowRankSource, Pca};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::Command;

fn temp_dir() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// A writer with one array of every dtype, a scalar, an empty array and
/// nested metadata.
fn sample_writer() -> ModelFileWriter {
    let mut w = ModelFileWriter::new("local");
    let f32s: Vec<f32> = (0..24)
        .map(|i| (i as f32 * 0.37).sin() * 1e3)
        .chain([f32::NAN, -0.0, f32::MIN_POSITIVE, f32::INFINITY])
        .collect();
    let f64s: Vec<f64> = (0..7).map(|i| (i as f64).exp() * 1e-9).collect();
    w.add_array("positions", &[7, 4], &f32s).unwrap();
    w.add_array("mean", &[7], &f64s).unwrap();
    w.add_array(
        "template_faces",
        &[3, 3],
        &[0u32, 1, 2, 2, 3, 0, u32::MAX, 5, 6],
    )
    .unwrap();
    w.add_array("parents", &[5], &[-1i32, 0, 1, 1, i32::MIN])
        .unwrap();
    w.add_array("flags", &[3], &[0u8, 255, 7]).unwrap();
    w.add_array("halfs", &[5], &half_values()).unwrap();
    w.add_array("scale", &[], &[2.5f64]).unwrap();
    w.add_array("empty", &[0, 3], &[] as &[f32]).unwrap();
    w.set_metadata("components", json!(7));
    w.set_metadata(
        "skeleton",
        json!({"bones": ["root", "spine", "neck"], "parents": [-1, 0, 1]}),
    );
    w.set_metadata("weights", json!([[0, 0, 1.0], [1, 1, 0.25]]));
    w
}

/// f16 values: normal, subnormal, negative zero, the largest, NaN.
fn half_values() -> Vec<half::f16> {
    [0.1234, 3.0e-7, -0.0, 65504.0, f64::NAN]
        .iter()
        .map(|&x| half::f16::from_f64(x))
        .collect()
}

fn flip(bytes: &[u8], at: usize) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[at] ^= 0x10;
    b
}

/// Hand-built file: preamble, `header` JSON (or a declared header length
/// `header_len`), zero data up to `data_len` bytes after the header, CRC.
fn raw_file(version: u32, header: &str, header_len: Option<u32>, data_len: usize) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"SBMODEL\0");
    b.extend_from_slice(&version.to_le_bytes());
    b.extend_from_slice(&header_len.unwrap_or(header.len() as u32).to_le_bytes());
    let file_len = PREAMBLE_LEN + header.len() + data_len + 4;
    b.extend_from_slice(&(file_len as u64).to_le_bytes());
    b.extend_from_slice(header.as_bytes());
    b.resize(PREAMBLE_LEN + header.len() + data_len, 0);
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

fn header_with(array: &str) -> String {
    format!(r#"{{"encoding":"local","software":"test","metadata":{{}},"arrays":[{array}]}}"#)
}

fn parse_err(bytes: Vec<u8>) -> ModelFileError {
    ModelFile::parse(bytes, Path::new("/models/body.sbm")).unwrap_err()
}

#[test]
fn round_trip_is_bit_exact_with_equal_metadata() {
    let dir = temp_dir();
    let path = dir.path().join("model.sbm");
    let w = sample_writer();
    w.write(&path).unwrap();
    let f = ModelFile::read(&path).unwrap();
    assert_eq!(f.version(), 1);
    assert_eq!(f.encoding(), "local");
    assert_eq!(
        f.len_bytes(),
        std::fs::metadata(&path).unwrap().len() as usize
    );
    let pos = f.array_f32("positions").unwrap();
    assert_eq!(pos.shape, vec![7, 4]);
    let want: Vec<u32> = (0..24)
        .map(|i| ((i as f32 * 0.37).sin() * 1e3).to_bits())
        .chain([
            f32::NAN.to_bits(),
            (-0.0f32).to_bits(),
            f32::MIN_POSITIVE.to_bits(),
            f32::INFINITY.to_bits(),
        ])
        .collect();
    assert_eq!(
        pos.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        want
    );
    let mean = f.array_f64("mean").unwrap();
    let want: Vec<u64> = (0..7)
        .map(|i| ((i as f64).exp() * 1e-9).to_bits())
        .collect();
    assert_eq!(
        mean.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        want
    );
    assert_eq!(
        f.array_u32("template_faces").unwrap().data,
        [0, 1, 2, 2, 3, 0, u32::MAX, 5, 6]
    );
    assert_eq!(
        f.array_i32("parents").unwrap().data,
        [-1, 0, 1, 1, i32::MIN]
    );
    assert_eq!(f.array_u8("flags").unwrap().data, [0, 255, 7]);
    let halfs = f.array_f16("halfs").unwrap();
    assert_eq!(
        halfs.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        half_values()
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    );
    let scale = f.array_f64("scale").unwrap();
    assert_eq!((scale.shape, scale.data), (vec![], vec![2.5]));
    let empty = f.array_f32("empty").unwrap();
    assert_eq!((empty.shape, empty.data.len()), (vec![0, 3], 0));
    assert_eq!(f.metadata()["components"], json!(7));
    assert_eq!(
        f.metadata()["skeleton"]["bones"],
        json!(["root", "spine", "neck"])
    );
    assert_eq!(f.metadata()["weights"], json!([[0, 0, 1.0], [1, 1, 0.25]]));
    // Every array is 64-byte aligned; writing again gives the same bytes.
    assert!(f.arrays().iter().all(|a| a.offset % 64 == 0));
    assert_eq!(std::fs::read(&path).unwrap(), w.to_bytes().unwrap());
    // Asking with the wrong type or a missing name names the array.
    let err = f.array_f64("positions").unwrap_err();
    assert!(
        err.to_string()
            .contains("array `positions` field `dtype` is f32, expected f64"),
        "{err}"
    );
    let err = f.array_f32("nope").unwrap_err();
    assert!(err.to_string().contains("no array `nope`"), "{err}");
}

#[test]
fn a_pca_round_trips_through_a_model_file() {
    let mut src = LowRankSource::new(30, 200, &[1.0, 0.5, 0.25], 1e-3, 3).unwrap();
    let pca = Pca::fit(&mut src, 3).unwrap();
    let mut w = ModelFileWriter::new("vertex");
    pca.write_to(&mut w).unwrap();
    let f = ModelFile::parse(w.to_bytes().unwrap(), Path::new("pca.sbm")).unwrap();
    assert_eq!(f.metadata()["pca"]["components"], json!(3));
    assert_eq!(f.array_f64("pca_components").unwrap().shape, vec![3, 200]);
    let back = Pca::read_from(&f).unwrap();
    assert!(back == pca, "the PCA read back differs");
}

#[test]
fn a_tiny_file_claiming_a_trillion_elements_is_refused() {
    // 10^12 f32 elements in a file of a couple of hundred bytes: refused from
    // the table alone, with no allocation of 4 TB.
    let header = header_with(
        r#"{"name":"components","dtype":"f32","shape":[1000000,1000000],"offset":192,"length":4000000000000}"#,
    );
    let bytes = raw_file(1, &header, None, 0);
    assert!(bytes.len() < 256, "{} bytes", bytes.len());
    let err = parse_err(bytes);
    assert!(matches!(err, ModelFileError::BadShape { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("/models/body.sbm"), "{msg}");
    assert!(msg.contains("array `components` field `shape`"), "{msg}");
    assert!(msg.contains("1000000000000 f32 elements"), "{msg}");
    // A product that overflows u64.
    let header = header_with(
        r#"{"name":"x","dtype":"f64","shape":[4294967296,4294967296,2],"offset":192,"length":8}"#,
    );
    let msg = parse_err(raw_file(1, &header, None, 0)).to_string();
    assert!(
        msg.contains("array `x` field `shape`") && msg.contains("overflows"),
        "{msg}"
    );
}

#[test]
fn shape_times_dtype_must_equal_the_length() {
    let header = header_with(r#"{"name":"m","dtype":"f64","shape":[3],"offset":128,"length":12}"#);
    let msg = parse_err(raw_file(1, &header, None, 64)).to_string();
    assert!(
        msg.contains("/models/body.sbm: array `m` field `shape`"),
        "{msg}"
    );
    assert!(
        msg.contains("24 bytes, but `arrays[0].length` is 12"),
        "{msg}"
    );
}

#[test]
fn an_array_outside_the_file_or_misaligned_is_refused() {
    let header = header_with(r#"{"name":"m","dtype":"u8","shape":[64],"offset":256,"length":64}"#);
    let err = parse_err(raw_file(1, &header, None, 40));
    assert!(matches!(err, ModelFileError::OutOfBounds { .. }), "{err:?}");
    assert!(
        err.to_string()
            .contains("/models/body.sbm: array `m`: bytes 256..320"),
        "{err}"
    );
    // Inside the header region.
    let header = header_with(r#"{"name":"m","dtype":"u8","shape":[8],"offset":0,"length":8}"#);
    let err = parse_err(raw_file(1, &header, None, 40));
    assert!(matches!(err, ModelFileError::OutOfBounds { .. }), "{err:?}");
    let header = header_with(r#"{"name":"m","dtype":"u8","shape":[8],"offset":130,"length":8}"#);
    let msg = parse_err(raw_file(1, &header, None, 64)).to_string();
    assert!(
        msg.contains("field `arrays[0].offset`: 130 is not a multiple of 64"),
        "{msg}"
    );
}

#[test]
fn a_flipped_byte_anywhere_is_a_checksum_error() {
    let bytes = sample_writer().to_bytes().unwrap();
    for at in 8..bytes.len() {
        let err = parse_err(flip(&bytes, at));
        match err {
            ModelFileError::ChecksumMismatch { .. } => {}
            // A flip that enlarges the declared file length reads as truncation.
            ModelFileError::Truncated {
                field: "file_length",
                ..
            } if (16..24).contains(&at) => {}
            other => panic!("byte {at}: {other:?}"),
        }
    }
    let msg = parse_err(flip(&bytes, bytes.len() / 2)).to_string();
    assert!(
        msg.starts_with("/models/body.sbm: checksum mismatch"),
        "{msg}"
    );
    // A flip in the magic: not a model file at all.
    let err = parse_err(flip(&bytes, 3));
    assert!(matches!(err, ModelFileError::WrongMagic { .. }), "{err:?}");
}

#[test]
fn a_truncated_file_says_so() {
    let bytes = sample_writer().to_bytes().unwrap();
    let err = parse_err(bytes[..bytes.len() - 100].to_vec());
    let msg = err.to_string();
    assert!(matches!(err, ModelFileError::Truncated { .. }), "{err:?}");
    assert!(
        msg.contains("/models/body.sbm: truncated") && msg.contains("(file_length)"),
        "{msg}"
    );
    let msg = parse_err(bytes[..10].to_vec()).to_string();
    assert!(
        msg.contains("truncated: 10 bytes, expected 28 (preamble and checksum)"),
        "{msg}"
    );
}

#[test]
fn wrong_magic_and_unsupported_version_are_named() {
    let msg = parse_err(b"ply\nformat binary_little_endian 1.0\nend_header\n".to_vec()).to_string();
    assert!(
        msg.contains("/models/body.sbm: magic bytes") && msg.contains("not a scanbooth model file"),
        "{msg}"
    );
    let msg = parse_err(raw_file(2, &header_with(""), None, 0)).to_string();
    assert_eq!(
        msg,
        "/models/body.sbm: format version 2 is not supported (this build reads versions [1])"
    );
}

#[test]
fn a_huge_or_malformed_header_is_refused() {
    let err = parse_err(raw_file(1, &header_with(""), Some(1 << 30), 0));
    assert!(
        matches!(err, ModelFileError::HeaderTooLarge { .. }),
        "{err:?}"
    );
    assert!(
        err.to_string()
            .contains("header_length 1073741824 bytes exceeds"),
        "{err}"
    );
    // Within the limit but past the end of the file.
    let msg = parse_err(raw_file(1, &header_with(""), Some(5000), 0)).to_string();
    assert!(msg.contains("header field `header_length`"), "{msg}");
    // Bad field inside the JSON: its path is named.
    let header = header_with(r#"{"name":"m","dtype":"f8","shape":[1],"offset":128,"length":1}"#);
    let msg = parse_err(raw_file(1, &header, None, 64)).to_string();
    assert!(msg.contains("header field `arrays[0].dtype`"), "{msg}");
    // Duplicate names.
    let a = r#"{"name":"m","dtype":"u8","shape":[1],"offset":384,"length":1}"#;
    let msg = parse_err(raw_file(1, &header_with(&format!("{a},{a}")), None, 256)).to_string();
    assert!(msg.contains("`arrays[1].name`: `m` appears twice"), "{msg}");
}

#[test]
fn the_writer_refuses_inconsistent_arrays() {
    let mut w = ModelFileWriter::new("vertex");
    let err = w.add_array("a", &[2, 3], &[0f32; 5]).unwrap_err();
    assert!(
        err.to_string()
            .contains("array `a`: shape [2, 3] holds 6 elements, data has 5"),
        "{err}"
    );
    w.add_array("a", &[1], &[0f32]).unwrap();
    let err = w.add_array("a", &[1], &[0f32]).unwrap_err();
    assert!(err.to_string().contains("added twice"), "{err}");
}

/// python3 with numpy, or a failure saying what to install.
fn python_with_numpy() -> &'static str {
    let ok = Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "tests/model_file.rs needs python3 with numpy: install them (`pip install numpy`; .ci/test does)"
    );
    "python3"
}

#[test]
fn the_numpy_reader_reads_what_rust_writes() {
    let dir = temp_dir();
    let path = dir.path().join("model.sbm");
    let mut w = sample_writer();
    // Replace the non-finite values so that sums compare.
    let big: Vec<f32> = (0..3000).map(|i| (i as f32 * 0.01).cos()).collect();
    w.add_array("big", &[1000, 3], &big).unwrap();
    w.write(&path).unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/python/read_model.py");
    let out = Command::new(python_with_numpy())
        .arg(&script)
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = ModelFile::read(&path).unwrap();
    assert_eq!(py["encoding"], "local");
    assert_eq!(
        py["metadata_keys"],
        json!(["components", "skeleton", "weights"])
    );
    assert_eq!(py["arrays"].as_object().unwrap().len(), f.arrays().len());
    let close = |name: &str, want: f64| {
        let got = py["arrays"][name]["sum"].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-12 * want.abs().max(1.0),
            "{name}: python {got}, rust {want}"
        );
    };
    close(
        "big",
        f.array_f32("big")
            .unwrap()
            .data
            .iter()
            .map(|&v| f64::from(v))
            .sum(),
    );
    close("mean", f.array_f64("mean").unwrap().data.iter().sum());
    // NaN among the f16 values: numpy reads them as float16, no sum.
    assert_eq!(py["arrays"]["halfs"]["dtype"], "float16");
    assert_eq!(py["arrays"]["halfs"]["shape"], json!([5]));
    close(
        "template_faces",
        f.array_u32("template_faces")
            .unwrap()
            .data
            .iter()
            .map(|&v| f64::from(v))
            .sum(),
    );
    close(
        "parents",
        f.array_i32("parents")
            .unwrap()
            .data
            .iter()
            .map(|&v| f64::from(v))
            .sum(),
    );
    close("flags", 262.0);
    assert_eq!(py["arrays"]["big"]["shape"], json!([1000, 3]));
    assert_eq!(py["arrays"]["big"]["dtype"], "float32");
    assert_eq!(py["arrays"]["template_faces"]["dtype"], "uint32");
    assert_eq!(py["arrays"]["scale"]["shape"], json!([]));
    assert_eq!(py["arrays"]["empty"]["shape"], json!([0, 3]));
    // The Python reader refuses a corrupt file too.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, flip(&bytes, 200)).unwrap();
    let out = Command::new("python3")
        .arg(&script)
        .arg(&path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("corrupt"));
}

#[test]
fn info_summarises_a_model_file_whatever_its_extension() {
    let dir = temp_dir();
    let path = dir.path().join("body.model");
    sample_writer().write(&path).unwrap();
    match inspect(&path).unwrap() {
        Inspection::Model {
            version,
            encoding,
            arrays,
            metadata_keys,
            ..
        } => {
            assert_eq!((version, encoding.as_str()), (1, "local"));
            assert_eq!(arrays.len(), 8);
            assert_eq!(
                (arrays[0].name.as_str(), arrays[0].dtype),
                ("positions", "f32")
            );
            assert_eq!(arrays[0].shape, vec![7, 4]);
            assert_eq!(metadata_keys, ["components", "skeleton", "weights"]);
        }
        other => panic!("{other:?}"),
    }
    let out = Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .args(["info", path.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(text.contains("model file (format version 1)"), "{text}");
    assert!(text.contains("  - template_faces u32 [3, 3]"), "{text}");
    // A corrupt model file is bad input (exit 2) and the message says why.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, flip(&bytes, 300)).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .args(["info", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("checksum mismatch"));
}
