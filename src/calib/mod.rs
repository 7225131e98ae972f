//! Rig calibration: per-camera intrinsics, distortion, depth scale and range,
//! `camera_to_world` extrinsics and sensor model, plus the booth volume and
//! floor. Stored as JSON (`calib/*.json`, `docs/calibration.md`).
//!
//! SKELETON: types only; validation, loading, Open3D import and the shipped
//! rig files are being written.

use serde::{Deserialize, Serialize};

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
    /// The cameras, each with a unique id.
    pub cameras: Vec<Camera>,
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
