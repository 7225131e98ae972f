//! Recorded synthetic sessions: a mesh rendered by every camera of a rig,
//! through the rig's sensor models, written with the session writer, with
//! the ground truth beside it.
//!
//! Who uses which calibration: the depth images are rendered with the *true*
//! rig; the session records a rig whose extrinsics carry the simulated
//! calibration error of each camera's `sensor.extrinsic_error`
//! ([`perturb_rig`]; identical to the true rig when no camera has one), as a
//! real booth's calibration is never perfect. The true rig is kept in
//! `ground_truth/rig.json`.
//!
//! ```text
//! SESSION/
//!   session.json, cam0/…, …        the recorded session (docs/session-format.md)
//!   ground_truth/body.ply           the true surface (binary PLY, m, booth world)
//!   ground_truth/body.json          who and how posed (optional, for synthetic people)
//!   ground_truth/rig.json           the true calibration
//! ```
//!
//! The session reader ignores `ground_truth/`.

use super::raster::{SynthError, render_depth};
use super::sensor::{apply_sensor, perturb_rig};
use crate::calib::{CalibError, Rig};
use crate::geom::TriMesh;
use crate::io::atomic::{create_private_dir, write_atomic};
use crate::io::depth_png::DepthImage;
use crate::io::ply::{PlyEncoding, PlyError, encode_mesh_ply};
use crate::io::session::{
    GROUND_TRUTH_DIR, Manifest, SessionError, SessionStatus, SessionWriter, ShotFrame,
};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// How to record a synthetic session.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanOptions {
    /// Seed of the sensor noise and the calibration error.
    pub seed: u64,
    /// Number of shots (each with fresh noise).
    pub shots: usize,
    /// Time between shots (ns).
    pub shot_interval_ns: u64,
    /// Apply the rig's sensor models (false: exact depth, rounded to the
    /// camera's depth units).
    pub sensor: bool,
    /// Render the booth floor (the plane y = 0 out to this half-size, m)
    /// beside the body, as a real camera sees it; 0 renders no floor.
    pub floor_half_size: f32,
}

impl Default for ScanOptions {
    fn default() -> Self {
        ScanOptions {
            seed: 0,
            shots: 1,
            shot_interval_ns: 33_333_333,
            sensor: true,
            floor_half_size: 2.0,
        }
    }
}

/// Why a synthetic session could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    /// Rendering or the sensor model failed.
    #[error(transparent)]
    Synth(#[from] SynthError),
    /// The session writer failed.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The ground-truth mesh could not be encoded.
    #[error(transparent)]
    Ply(#[from] PlyError),
    /// A camera pose is not a rigid transform (analytic rendering).
    #[error("cannot render: {0}")]
    Geom(#[from] crate::geom::GeomError),
    /// The true rig could not be written.
    #[error(transparent)]
    Calib(#[from] CalibError),
    /// Writing a ground-truth file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

impl crate::error::Classify for ScanError {
    fn class(&self) -> crate::ErrorClass {
        match self {
            ScanError::Synth(e) => e.class(),
            ScanError::Session(e) => e.class(),
            ScanError::Ply(e) => e.class(),
            ScanError::Calib(e) => e.class(),
            ScanError::Geom(e) => e.class(),
            ScanError::Io { source, .. } => crate::error::classify_io(source),
        }
    }
}

/// The depth images of one shot: every camera of `rig` looking at `mesh`,
/// with the sensor model when `sensor` (seeded by `seed` and the camera id).
pub fn render_shot(
    mesh: &TriMesh,
    rig: &Rig,
    seed: u64,
    sensor: bool,
) -> Result<Vec<DepthImage>, SynthError> {
    rig.cameras
        .par_iter()
        .map(|camera| {
            let view = render_depth(mesh, camera)?;
            if sensor {
                apply_sensor(&view, mesh, camera, seed)
            } else {
                Ok(view.to_depth_image(camera))
            }
        })
        .collect()
}

/// Records `mesh` seen by `true_rig` into a new session folder `dir` (module
/// docs); `truth_json` (if any) is written as `ground_truth/body.json`.
/// Returns the final manifest.
pub fn write_synthetic_session(
    dir: &Path,
    id: &str,
    true_rig: &Rig,
    mesh: &TriMesh,
    truth_json: Option<&serde_json::Value>,
    options: &ScanOptions,
) -> Result<Manifest, ScanError> {
    let shots = vec![mesh; options.shots];
    write_synthetic_shots(dir, id, true_rig, mesh, &shots, truth_json, options)
}

/// [`write_synthetic_session`] with its own scene per shot: shot `i`
/// renders `shot_meshes[i]` (plus the floor), e.g. a customer who moved, or
/// an object in front of a camera; `options.shots` is ignored (one shot per
/// mesh). `mesh` is the ground truth written to `ground_truth/body.ply`.
pub fn write_synthetic_shots(
    dir: &Path,
    id: &str,
    true_rig: &Rig,
    mesh: &TriMesh,
    shot_meshes: &[&TriMesh],
    truth_json: Option<&serde_json::Value>,
    options: &ScanOptions,
) -> Result<Manifest, ScanError> {
    let recorded_rig = perturb_rig(true_rig, options.seed)?;
    write_recorded_shots(
        dir,
        id,
        true_rig,
        &recorded_rig,
        mesh,
        shot_meshes,
        truth_json,
        options,
    )
}

/// [`write_synthetic_shots`] with the rig the booth believes given:
/// `true_rig` renders the views (and is `ground_truth/rig.json`),
/// `recorded_rig` (same cameras, other poses: e.g. a rig calibrated by the
/// ball) is the manifest's rig, the one a replay merges from. The rigs'
/// `extrinsic_error` is not applied.
#[allow(clippy::too_many_arguments)]
pub fn write_recorded_shots(
    dir: &Path,
    id: &str,
    true_rig: &Rig,
    recorded_rig: &Rig,
    mesh: &TriMesh,
    shot_meshes: &[&TriMesh],
    truth_json: Option<&serde_json::Value>,
    options: &ScanOptions,
) -> Result<Manifest, ScanError> {
    let mut writer = SessionWriter::create(dir, recorded_rig, id)?;
    for (shot, shot_mesh) in shot_meshes.iter().enumerate() {
        let scene = with_floor(shot_mesh, options.floor_half_size);
        let seed = options.seed.wrapping_add(0x1000 * shot as u64);
        let images = render_shot(&scene, true_rig, seed, options.sensor)?;
        let t0 = 1_000_000_000 + shot as u64 * options.shot_interval_ns;
        let frames: Vec<ShotFrame<'_>> = true_rig
            .cameras
            .iter()
            .zip(&images)
            .enumerate()
            .map(|(k, (camera, depth))| ShotFrame {
                camera: camera.id,
                depth,
                color: None,
                // Cameras are triggered 0.1 ms apart, as a real rig's are.
                timestamp_ns: t0 + k as u64 * 100_000,
            })
            .collect();
        writer.add_shot(&frames)?;
    }
    let truth = dir.join(GROUND_TRUTH_DIR);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ScanError::Io { path, source }
    };
    create_private_dir(&truth).map_err(io(&truth))?;
    let body = truth.join("body.ply");
    write_atomic(
        &body,
        &encode_mesh_ply(mesh, PlyEncoding::BinaryLittleEndian)?,
    )
    .map_err(io(&body))?;
    let rig_file = truth.join("rig.json");
    write_atomic(&rig_file, true_rig.to_json_pretty()?.as_bytes()).map_err(io(&rig_file))?;
    if let Some(json) = truth_json {
        let file = truth.join("body.json");
        let text = serde_json::to_string_pretty(json).map_err(|e| ScanError::Io {
            path: file.clone(),
            source: std::io::Error::other(e),
        })?;
        write_atomic(&file, text.as_bytes()).map_err(io(&file))?;
    }
    Ok(writer.finish(SessionStatus::Complete)?)
}

/// `mesh` plus the floor square `|x|, |z| ≤ half_size` at y = 0 (two
/// triangles facing +Y); `mesh` itself when `half_size ≤ 0`.
pub fn with_floor(mesh: &TriMesh, half_size: f32) -> TriMesh {
    let mut scene = TriMesh::new(mesh.positions.clone(), mesh.triangles.clone());
    if half_size > 0.0 {
        let n = scene.positions.len() as u32;
        let h = half_size;
        scene.positions.extend([
            glam::Vec3::new(-h, 0.0, -h),
            glam::Vec3::new(h, 0.0, -h),
            glam::Vec3::new(h, 0.0, h),
            glam::Vec3::new(-h, 0.0, h),
        ]);
        // Counter-clockwise seen from above (+Y).
        scene
            .triangles
            .extend([[n, n + 2, n + 1], [n, n + 3, n + 2]]);
    }
    scene
}
