//! Helpers shared by the integration tests (each test file that needs them
//! says `mod common;`).
#![allow(dead_code)]

use scanbooth::calib::{BoothVolume, Camera, Floor, Rig, SensorModel};
use std::path::{Path, PathBuf};

/// SplitMix64: the tiny seeded generator of the tests (the same seed gives
/// the same stream everywhere).
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// Uniform in [-1, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
}

/// A path relative to the repository root.
pub fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A file of the shared real data folder (`../shared/realdata` beside the
/// repository, as CI lays it out). Fails loudly when it is missing: these
/// conformance tests must not pass by skipping.
pub fn realdata(rel: &str) -> PathBuf {
    let path = repo("../shared/realdata").join(rel);
    assert!(
        path.is_file(),
        "shared real data file {} is missing: ../shared/realdata must sit beside the repository",
        path.display()
    );
    path
}

/// A small valid rig for session tests: `n` identical ideal cameras of
/// `width`×`height` px with focal length `focal_px`, each 1.5 m in front of
/// the booth centre at 1 m height, looking at it along +Z.
pub fn small_rig(n: u16, width: u32, height: u32, focal_px: f64) -> Rig {
    let camera = |id: u16| Camera {
        id,
        device: String::new(),
        serial: format!("SN{id}"),
        width,
        height,
        fx: focal_px,
        fy: focal_px,
        cx: f64::from(width) / 2.0,
        cy: f64::from(height) / 2.0,
        distortion: None,
        depth_scale: 1000.0,
        depth_min: 0.3,
        depth_max: 4.0,
        camera_to_world: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 1.0],
            [0.0, 0.0, 1.0, -1.5],
            [0.0, 0.0, 0.0, 1.0],
        ],
        sensor: SensorModel::default(),
    };
    Rig {
        version: 1,
        name: "test rig".to_string(),
        volume: BoothVolume {
            min: [-1.0, 0.0, -1.0],
            max: [1.0, 2.2, 1.0],
        },
        floor: Floor {
            height: 0.0,
            tolerance: 0.01,
        },
        cameras: (0..n).map(camera).collect(),
        target: None,
        target_calibration: None,
        front: None,
    }
}
pub mod mock;

/// A PNG of only its IHDR and IEND chunks (valid CRCs, no image data):
/// what a hostile or mislabelled file's header claims, `w × h` pixels of
/// `color_type` (0 gray, 2 RGB) at `bit_depth` bits.
pub fn png_header(color_type: u8, bit_depth: u8, w: u32, h: u32) -> Vec<u8> {
    fn chunk(kind: &[u8], data: &[u8]) -> Vec<u8> {
        let mut c = (data.len() as u32).to_be_bytes().to_vec();
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        c.extend_from_slice(&body);
        c.extend_from_slice(&crc32fast::hash(&body).to_be_bytes());
        c
    }
    let mut ihdr = w.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[bit_depth, color_type, 0, 0, 0]);
    let mut out = vec![0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];
    out.extend(chunk(b"IHDR", &ihdr));
    out.extend(chunk(b"IEND", &[]));
    out
}

/// Copies the folder `from` into `to` (created), recursively.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// Mean distance (mm) between corresponding vertices of two PLY meshes of
/// the same topology.
pub fn per_vertex_mean_mm(a: &Path, b: &Path) -> f64 {
    use scanbooth::io::ply::read_ply;
    let a = read_ply(a).unwrap().cloud.positions;
    let b = read_ply(b).unwrap().cloud.positions;
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(&b)
        .map(|(p, q)| 1e3 * f64::from(p.distance(*q)))
        .sum::<f64>()
        / a.len() as f64
}
