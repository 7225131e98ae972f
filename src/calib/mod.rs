//! Rig calibration: per-camera intrinsics, distortion, depth scale and range,
//! `camera_to_world` extrinsics and sensor model, plus the booth volume and
//! floor. Stored as JSON (`calib/*.json`; the format is in
//! `docs/calibration.md`).
//!
//! - [`Rig::load`] / [`Rig::from_json_str`] parse strictly (unknown fields are
//!   errors) and validate; [`Rig::validate`] lists every problem;
//!   [`Rig::save`] writes atomically.
//! - [`open3d`] imports one camera's intrinsics from Open3D's
//!   `PinholeCameraIntrinsic` JSON.
//! - [`booth`] builds the default six-camera booth, [`ring`] the second
//!   (time-of-flight) booth; [`builtin`] names them and their low-resolution
//!   variants (`--rig booth6`, `--rig ring6-320x288`) and writes the shipped
//!   rig files.
//!
//! Units: metres, pixels, degrees where a field name ends in `_deg`. Frames:
//! world = booth floor, origin at the booth centre, +Y up, right-handed;
//! camera = OpenCV (x right, y down, z forward).
//!
//! ```
//! use scanbooth::calib::{Rig, booth::booth6};
//!
//! let rig = booth6(640, 480);
//! let text = rig.to_json_pretty().unwrap();
//! assert_eq!(Rig::from_json_str(&text, "booth6.json").unwrap(), rig);
//! let centre_world = rig.camera(0).unwrap().camera_to_world().unwrap().translation;
//! assert!((centre_world.y - 0.6).abs() < 1e-12);
//! ```

pub mod booth;
pub mod builtin;
mod error;
mod file;
pub mod open3d;
pub mod ring;
pub mod target;
mod validate;

pub use error::{CalibError, CalibProblem, ProblemKind};
pub use target::record::{CalibrationTarget, TargetCalibration, TargetCameraRecord};

use crate::geom::RigidTransform;
use glam::DMat3;
use serde::{Deserialize, Serialize};

/// The rig-file format version of a rig without target fields: what the
/// built-in rigs and every rig without `target` / `target_calibration` are
/// written as (so their files are byte for byte what they were).
pub const RIG_FORMAT_VERSION: u32 = 1;
/// The newest rig-file format version this code reads and writes: version 1
/// plus the optional `target` and `target_calibration` fields. A rig that
/// has either must say version 2; a version-1 file keeps loading.
pub const RIG_FORMAT_VERSION_TARGET: u32 = 2;

/// A whole rig: the booth volume, the floor and every camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    /// Format version of the rig file (currently 1).
    pub version: u32,
    /// Human-readable rig name.
    pub name: String,
    /// The volume (world frame, m) in which the customer stands.
    pub volume: BoothVolume,
    /// The floor plane.
    pub floor: Floor,
    /// The booth's front: the horizontal direction (world, unit length) the
    /// customer is asked to face. Absent: +Z ([`Rig::front_yaw_deg`] 0°).
    /// The fit's facing trials centre on it and a customer facing away from
    /// it is told so (docs/calibration.md, "The booth's front").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub front: Option<[f64; 3]>,
    /// The cameras, each with a unique id.
    pub cameras: Vec<Camera>,
    /// The calibration target (format version 2); absent: the default
    /// 0.20 m ball ([`Rig::calibration_target`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<CalibrationTarget>,
    /// The last calibration by the target (format version 2), written by
    /// `scanbooth calib target`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_calibration: Option<TargetCalibration>,
}

/// Axis-aligned booth volume in the world frame (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoothVolume {
    /// Smallest corner `[x, y, z]` (m).
    pub min: [f64; 3],
    /// Largest corner `[x, y, z]` (m).
    pub max: [f64; 3],
}

/// The floor: the plane `y = height` in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Floor {
    /// Floor height (m), normally 0.
    pub height: f64,
    /// Points within this distance of the floor plane are floor (m).
    pub tolerance: f64,
}

/// One depth camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Unique camera id (also the `camN` folder of a session).
    pub id: u16,
    /// Device path (e.g. `/dev/v4l/by-id/...`), empty for virtual cameras.
    pub device: String,
    /// Serial number; calibration belongs to a serial.
    pub serial: String,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length x (px).
    pub fx: f64,
    /// Focal length y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// Brown-Conrady distortion; absent means none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<Distortion>,
    /// Stored depth value per metre (1000: millimetres).
    pub depth_scale: f64,
    /// Nearest valid depth (m).
    pub depth_min: f64,
    /// Farthest valid depth (m).
    pub depth_max: f64,
    /// Row-major 4×4 rigid transform from the camera frame (OpenCV) to the world frame.
    pub camera_to_world: [[f64; 4]; 4],
    /// The sensor's noise model (used by the simulator and by filters).
    #[serde(default)]
    pub sensor: SensorModel,
}

/// Brown-Conrady lens distortion coefficients (OpenCV order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Distortion {
    /// Radial k1.
    pub k1: f64,
    /// Radial k2.
    pub k2: f64,
    /// Tangential p1.
    pub p1: f64,
    /// Tangential p2.
    pub p2: f64,
    /// Radial k3.
    #[serde(default)]
    pub k3: f64,
}

/// A depth sensor's error model (DESIGN.md §4.3). All fields default to an
/// ideal sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorModel {
    /// Axial noise σ(z) = a + b·(z − z0)².
    pub axial_noise: AxialNoise,
    /// Disparity quantisation (structured light); `None` for time of flight.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub disparity: Option<Disparity>,
    /// Standard deviation of lateral jitter (px).
    pub lateral_jitter_px: f64,
    /// Pixels whose surface normal is more than this angle from the ray are
    /// dropped (degrees); 0 disables.
    pub grazing_dropout_deg: f64,
    /// Probability that a depth-edge pixel becomes a flying pixel.
    pub flying_pixel_prob: f64,
    /// Fraction of pixels randomly missing.
    pub missing_fraction: f64,
    /// Error added to the true extrinsics when simulating.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extrinsic_error: Option<ExtrinsicError>,
}

/// σ(z) = a + b·(z − z0)², metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AxialNoise {
    /// Constant term (m).
    pub a: f64,
    /// Quadratic coefficient (1/m).
    pub b: f64,
    /// Reference depth (m).
    pub z0: f64,
}

/// Structured-light disparity quantisation: depth z is stored as the
/// disparity d = f·B/z rounded to `1/subpixel` px.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disparity {
    /// Projector-camera baseline (m).
    pub baseline: f64,
    /// Sub-pixel steps per disparity pixel (Kinect v1: 8).
    pub subpixel: f64,
}

/// Simulated calibration error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtrinsicError {
    /// Rotation error standard deviation (degrees).
    pub rotation_deg: f64,
    /// Translation error standard deviation (m).
    pub translation: f64,
}

impl Rig {
    /// The booth's front as a yaw: degrees about +Y from +Z, positive towards
    /// +X (the fit's facings count the same way); 0 without `front`.
    pub fn front_yaw_deg(&self) -> f64 {
        self.front
            .filter(|f| f.iter().all(|v| v.is_finite()) && f[0].hypot(f[2]) > 0.0)
            .map_or(0.0, |f| f[0].atan2(f[2]).to_degrees())
    }

    /// The calibration target this rig names, else the default ball.
    pub fn calibration_target(&self) -> CalibrationTarget {
        self.target.unwrap_or_default()
    }

    /// The target-calibration record of camera `id` if the rig was
    /// calibrated by the target and that camera's pose is still the
    /// calibrated one ([`TargetCameraRecord::pose_unchanged`]).
    pub fn target_calibrated_camera(&self, id: u16) -> Option<&TargetCameraRecord> {
        let record = self.target_calibration.as_ref()?.camera(id)?;
        let camera = self.camera(id)?;
        record
            .pose_unchanged(&camera.camera_to_world)
            .then_some(record)
    }

    /// The camera with this id, if any.
    pub fn camera(&self, id: u16) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.id == id)
    }

    /// The ids of all cameras, in file order.
    pub fn camera_ids(&self) -> Vec<u16> {
        self.cameras.iter().map(|c| c.id).collect()
    }

    /// Checks that every id in `wanted` is a camera of this rig (a session
    /// that lists camera 3 needs a rig with camera 3). `source_name` names the
    /// file the rig came from, for the message. Returns
    /// [`CalibError::MissingCameras`] with all missing ids (each once, in the
    /// order asked) and the ids the rig has.
    pub fn require_cameras(&self, source_name: &str, wanted: &[u16]) -> Result<(), CalibError> {
        let mut missing: Vec<u16> = Vec::new();
        for &id in wanted {
            if self.camera(id).is_none() && !missing.contains(&id) {
                missing.push(id);
            }
        }
        if missing.is_empty() {
            Ok(())
        } else {
            Err(CalibError::MissingCameras {
                source_name: source_name.to_string(),
                rig: self.name.clone(),
                missing,
                available: self.camera_ids(),
            })
        }
    }
}

impl Camera {
    /// The checked rigid transform from this camera's frame (OpenCV: x right,
    /// y down, z forward) to the world frame (m). Fails with
    /// [`CalibError::NotRigid`] if the matrix is not rigid (tolerance 1e-6);
    /// a rig that passed [`Rig::validate`] never fails here.
    pub fn camera_to_world(&self) -> Result<RigidTransform, CalibError> {
        RigidTransform::from_rows(&self.camera_to_world).map_err(|source| CalibError::NotRigid {
            camera: self.id,
            source,
        })
    }

    /// The pinhole matrix K = `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]` (px),
    /// mapping a camera-frame point `p` to homogeneous pixel coordinates
    /// `K·p` (pixel centres at integer coordinates). Distortion is not
    /// included. glam matrices are column-major: `k.z_axis = (cx, cy, 1)`.
    pub fn intrinsics_matrix(&self) -> DMat3 {
        DMat3::from_cols_array(&[self.fx, 0.0, 0.0, 0.0, self.fy, 0.0, self.cx, self.cy, 1.0])
    }
}
