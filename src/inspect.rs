//! What a file or folder holds: the library side of `scanbooth info`.
//!
//! [`inspect`] recognises a session folder (a directory with `session.json`),
//! a PLY, an OBJ, a 16-bit depth PNG, a rig file (`.json`) or a model file
//! (recognised by its magic bytes whatever its extension, or by `.sbmodel`) and returns an
//! [`Inspection`]: counts, bounds, cameras and every validation problem. A
//! file that cannot be parsed at all is an error; a file that parses but is
//! inconsistent (a rig that is not rigid, a session with a missing frame) is
//! an `Inspection` whose `problems` list says what is wrong.

use crate::calib::Rig;
use crate::error::{Classify, ErrorClass};
use crate::geom::Aabb;
use crate::io::{depth_png, obj, ply, session};
use crate::model::file::{self as model_file, ModelFile, ModelFileError};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The report on one input.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Inspection {
    /// A PLY point cloud or mesh.
    Ply {
        /// The file.
        path: PathBuf,
        /// `ascii`, `binary_little_endian` or `binary_big_endian`.
        encoding: String,
        /// Vertex count.
        vertices: usize,
        /// Triangle count (after fan-triangulating polygons).
        triangles: usize,
        /// Polygons with more than three corners that were triangulated.
        polygons_triangulated: usize,
        /// Which per-vertex attributes are present.
        attributes: Vec<&'static str>,
        /// Bounds of the vertices (m).
        bounds: Option<Aabb>,
        /// For a point cloud (no triangles): what `scanbooth fit` would say
        /// of it as a booth scan (units, frame, normals; each with its fix,
        /// [`crate::intake`]). Empty for a mesh or a sound scan.
        as_booth_scan: Vec<String>,
    },
    /// A Wavefront OBJ mesh.
    Obj {
        /// The file.
        path: PathBuf,
        /// Vertex count.
        vertices: usize,
        /// Triangle count (after triangulation).
        triangles: usize,
        /// Groups (`g`) with their triangle counts.
        groups: Vec<GroupSummary>,
        /// Bounds of the vertices (file units).
        bounds: Option<Aabb>,
    },
    /// A 16-bit depth PNG.
    DepthPng {
        /// The file.
        path: PathBuf,
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// Pixels with a measurement (non-zero).
        valid_pixels: usize,
        /// Smallest and largest non-zero raw value.
        raw_range: Option<(u16, u16)>,
    },
    /// A rig calibration file.
    Rig {
        /// The file.
        path: PathBuf,
        /// Rig name.
        name: String,
        /// Per-camera summary.
        cameras: Vec<CameraSummary>,
        /// Every validation problem (empty when valid).
        problems: Vec<String>,
    },
    /// A recorded session folder.
    Session {
        /// The folder.
        path: PathBuf,
        /// Session id.
        id: String,
        /// Creation time (RFC 3339).
        created: String,
        /// Status as recorded (`complete`, `interrupted: …`).
        status: String,
        /// Camera ids in the session.
        cameras: Vec<u16>,
        /// Shots recorded.
        shots: usize,
        /// Shots with a frame from every camera.
        complete_shots: usize,
        /// Depth frames listed.
        frames: usize,
        /// Files in the folder that the manifest does not list (an
        /// unacknowledged frame from an interrupted capture).
        unlisted_files: usize,
        /// Every validation problem (empty when valid).
        problems: Vec<String>,
    },
    /// A statistical model file (docs/model-format.md), verified.
    Model {
        /// The file.
        path: PathBuf,
        /// Format version.
        version: u32,
        /// Encoding of the arrays.
        encoding: String,
        /// Writer name and version.
        software: String,
        /// File size (bytes).
        bytes: usize,
        /// The arrays with their dtypes and shapes.
        arrays: Vec<ArraySummary>,
        /// Top-level metadata keys, sorted.
        metadata_keys: Vec<String>,
    },
}

/// One array of a model file.
#[derive(Debug, Clone, Serialize)]
pub struct ArraySummary {
    /// Array name.
    pub name: String,
    /// `f32`, `f64`, `u32`, `i32` or `u8`.
    pub dtype: &'static str,
    /// Dimensions, row-major.
    pub shape: Vec<u64>,
}

/// One OBJ group.
#[derive(Debug, Clone, Serialize)]
pub struct GroupSummary {
    /// Group name.
    pub name: String,
    /// Triangles in the group.
    pub triangles: usize,
}

/// One camera of a rig.
#[derive(Debug, Clone, Serialize)]
pub struct CameraSummary {
    /// Camera id.
    pub id: u16,
    /// Serial number.
    pub serial: String,
    /// Image size (px).
    pub resolution: (u32, u32),
    /// Focal lengths (px).
    pub focal: (f64, f64),
    /// Depth units per metre.
    pub depth_scale: f64,
    /// Camera centre in the world frame (m), when the extrinsics are rigid.
    pub position: Option<[f64; 3]>,
    /// Viewing direction (camera +z) in the world frame, when rigid.
    pub view_direction: Option<[f64; 3]>,
}

impl Inspection {
    /// Validation problems found (always empty for meshes and images, which
    /// fail to parse instead).
    pub fn problems(&self) -> &[String] {
        match self {
            Inspection::Rig { problems, .. } | Inspection::Session { problems, .. } => problems,
            _ => &[],
        }
    }
}

/// Why an input could not be inspected at all.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// The path does not exist or is of a kind we do not read.
    #[error("{path}: {reason}")]
    Unrecognised {
        /// The input.
        path: PathBuf,
        /// What was found vs expected.
        reason: String,
    },
    /// PLY parse failure.
    #[error(transparent)]
    Ply(#[from] ply::PlyError),
    /// OBJ parse failure.
    #[error(transparent)]
    Obj(#[from] obj::ObjError),
    /// Depth PNG failure.
    #[error(transparent)]
    DepthPng(#[from] depth_png::DepthPngError),
    /// Rig file failure (unreadable or not JSON of the rig format).
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    /// Session failure other than validation problems.
    #[error(transparent)]
    Session(#[from] session::SessionError),
    /// Model file failure (corrupt, truncated, unsupported version).
    #[error(transparent)]
    Model(#[from] ModelFileError),
}

impl Classify for InspectError {
    fn class(&self) -> ErrorClass {
        match self {
            InspectError::Unrecognised { .. } => ErrorClass::BadInput,
            InspectError::Ply(e) => e.class(),
            InspectError::Obj(e) => e.class(),
            InspectError::DepthPng(e) => e.class(),
            InspectError::Calib(e) => e.class(),
            InspectError::Session(e) => e.class(),
            InspectError::Model(e) => e.class(),
        }
    }
}

/// Inspects `path` (see the module docs for what is recognised).
pub fn inspect(path: &Path) -> Result<Inspection, InspectError> {
    let unrecognised = |reason: String| InspectError::Unrecognised {
        path: path.to_path_buf(),
        reason,
    };
    if path.is_dir() {
        if path.join(session::MANIFEST_FILE).is_file() {
            return inspect_session(path);
        }
        return Err(unrecognised(format!(
            "a folder without {} is not a session",
            session::MANIFEST_FILE
        )));
    }
    if !path.exists() {
        return Err(unrecognised("no such file or folder".into()));
    }
    if starts_with_model_magic(path) {
        return inspect_model(path);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    match ext.as_str() {
        "ply" => inspect_ply(path),
        "obj" => inspect_obj(path),
        "png" => inspect_depth_png(path),
        "json"
            if path
                .file_name()
                .is_some_and(|n| n == session::MANIFEST_FILE) =>
        {
            inspect_session(path.parent().unwrap_or(Path::new(".")))
        }
        "json" => inspect_rig(path),
        // Named as a model file but without the magic: the model reader
        // says what is wrong with it.
        "sbmodel" => inspect_model(path),
        _ => Err(unrecognised(format!(
            "unknown kind `.{ext}`: expected a session folder, .ply, .obj, .png, a rig .json or a model file"
        ))),
    }
}

fn inspect_ply(path: &Path) -> Result<Inspection, InspectError> {
    let data = ply::read_ply(path)?;
    let mut attributes = vec!["position"];
    if data.cloud.normals.is_some() {
        attributes.push("normal");
    }
    if data.cloud.colors.is_some() {
        attributes.push("color");
    }
    if data.cloud.camera_ids.is_some() {
        attributes.push("camera_id");
    }
    Ok(Inspection::Ply {
        path: path.to_path_buf(),
        encoding: data.encoding.name().to_string(),
        vertices: data.cloud.len(),
        triangles: data.triangles.len(),
        polygons_triangulated: data.polygons_triangulated,
        attributes,
        bounds: data.cloud.bounds(),
        as_booth_scan: if data.triangles.is_empty() {
            crate::intake::check_cloud(&data.cloud)
                .iter()
                .map(crate::intake::CloudProblem::message)
                .collect()
        } else {
            Vec::new()
        },
    })
}

fn inspect_obj(path: &Path) -> Result<Inspection, InspectError> {
    let data = obj::read_obj(path)?;
    Ok(Inspection::Obj {
        path: path.to_path_buf(),
        vertices: data.positions.len(),
        triangles: data.triangles.len(),
        groups: data
            .groups
            .iter()
            .map(|g| GroupSummary {
                name: g.name.clone(),
                triangles: g.triangle_count(),
            })
            .collect(),
        bounds: Aabb::from_points(&data.positions),
    })
}

fn inspect_depth_png(path: &Path) -> Result<Inspection, InspectError> {
    let img = depth_png::read_depth_png(path)?;
    let mut range: Option<(u16, u16)> = None;
    for &d in img.data.iter().filter(|&&d| d != 0) {
        range = Some(range.map_or((d, d), |(lo, hi)| (lo.min(d), hi.max(d))));
    }
    Ok(Inspection::DepthPng {
        path: path.to_path_buf(),
        width: img.width,
        height: img.height,
        valid_pixels: img.valid_count(),
        raw_range: range,
    })
}

/// One [`CameraSummary`] per camera of `rig`, in rig order.
pub fn camera_summaries(rig: &Rig) -> Vec<CameraSummary> {
    rig.cameras
        .iter()
        .map(|c| {
            let pose = c.camera_to_world().ok();
            CameraSummary {
                id: c.id,
                serial: c.serial.clone(),
                resolution: (c.width, c.height),
                focal: (c.fx, c.fy),
                depth_scale: c.depth_scale,
                position: pose.map(|t| t.translation.to_array()),
                view_direction: pose.map(|t| t.rotation.z_axis.to_array()),
            }
        })
        .collect()
}

/// Inspects a rig file: parses it (an unreadable or malformed file is an
/// error) and lists every validation problem.
pub fn inspect_rig(path: &Path) -> Result<Inspection, InspectError> {
    let rig = Rig::load_unvalidated(path)?;
    let problems = rig.validate().iter().map(ToString::to_string).collect();
    Ok(Inspection::Rig {
        path: path.to_path_buf(),
        name: rig.name.clone(),
        cameras: camera_summaries(&rig),
        problems,
    })
}

fn inspect_session(dir: &Path) -> Result<Inspection, InspectError> {
    let report = session::Session::inspect(dir)?;
    let m = &report.manifest;
    Ok(Inspection::Session {
        path: dir.to_path_buf(),
        id: m.id.clone(),
        created: m.created.clone(),
        status: m.status.to_string(),
        cameras: m.cameras.clone(),
        shots: m.shots.len(),
        complete_shots: m.shots.iter().filter(|s| s.complete).count(),
        frames: m.shots.iter().map(|s| s.frames.len()).sum(),
        unlisted_files: report.unlisted_files,
        problems: report.problems.clone(),
    })
}

/// Whether the file's first bytes are the model file magic (read errors
/// leave the decision to the extension-based readers).
fn starts_with_model_magic(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; model_file::MAGIC.len()];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| ModelFile::has_magic(&head))
}

/// Inspects a model file: verifies it (checksum, version, array table) and
/// summarises its header.
pub fn inspect_model(path: &Path) -> Result<Inspection, InspectError> {
    let file = ModelFile::read(path)?;
    let mut metadata_keys: Vec<String> = file.metadata().keys().cloned().collect();
    metadata_keys.sort();
    Ok(Inspection::Model {
        path: path.to_path_buf(),
        version: file.version(),
        encoding: file.encoding().to_string(),
        software: file.header().software.clone(),
        bytes: file.len_bytes(),
        arrays: file
            .arrays()
            .iter()
            .map(|a| ArraySummary {
                name: a.name.clone(),
                dtype: a.dtype.name(),
                shape: a.shape.clone(),
            })
            .collect(),
        metadata_keys,
    })
}
