//! What a rig file says about the calibration target (format version 2):
//! the target itself ([`CalibrationTarget`], the `target` field) and the
//! last calibration made with it ([`TargetCalibration`], the
//! `target_calibration` field). Both are optional; a rig without them is a
//! version-1 rig and is written exactly as before.
//!
//! Units as in the rest of the rig file: metres (no suffix), degrees where
//! the name ends in `_deg`. Frames: `camera_to_world` as in [`crate::calib::Camera`].

use serde::{Deserialize, Serialize};

/// Diameter of the default calibration ball (m): 0.20.
pub const DEFAULT_BALL_DIAMETER_M: f64 = 0.20;
/// Smallest ball diameter a rig file may name (m): a smaller ball covers
/// too few pixels at booth distances to be found.
pub const MIN_BALL_DIAMETER_M: f64 = 0.05;
/// Largest ball diameter a rig file may name (m).
pub const MAX_BALL_DIAMETER_M: f64 = 1.0;

/// The calibration target: a ball of known diameter on a stick (rig field
/// `target`; absent: the default 0.20 m ball).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationTarget {
    /// Diameter of the ball (m), within
    /// [[`MIN_BALL_DIAMETER_M`], [`MAX_BALL_DIAMETER_M`]].
    pub ball_diameter: f64,
}

impl Default for CalibrationTarget {
    fn default() -> Self {
        CalibrationTarget {
            ball_diameter: DEFAULT_BALL_DIAMETER_M,
        }
    }
}

impl CalibrationTarget {
    /// The ball's radius (m).
    pub fn radius(&self) -> f64 {
        0.5 * self.ball_diameter
    }
}

/// The last calibration of the rig by the target (rig field
/// `target_calibration`), written by `scanbooth calib target`. The merge
/// trusts a camera's pose over the body's evidence only while the camera's
/// `camera_to_world` still equals the one recorded here
/// ([`TargetCalibration::camera`] and [`TargetCameraRecord::pose_unchanged`]);
/// `scanbooth rig check` reports the drift since.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetCalibration {
    /// When the calibration was solved, RFC 3339 UTC (`2026-12-20T09:30:00Z`).
    pub date: String,
    /// The id of the session the ball was recorded in.
    pub session: String,
    /// The scanbooth version that solved it.
    pub software_version: String,
    /// The ball's diameter used (m).
    pub ball_diameter: f64,
    /// `None`: the floor fixed the gauge (height and tilt), the input rig
    /// the rest; `Some(id)`: that camera was held still.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gauge_camera: Option<u16>,
    /// Ball positions used (each seen by at least two cameras).
    pub positions: usize,
    /// RMS over every detection of the distance between the detected ball
    /// centre and the solved one (m).
    pub residual: f64,
    /// Per camera, in rig order.
    pub cameras: Vec<TargetCameraRecord>,
}

/// One camera's line of a [`TargetCalibration`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetCameraRecord {
    /// Camera id (a camera of the rig).
    pub id: u16,
    /// Positions at which this camera saw the ball together with another camera.
    pub positions: usize,
    /// RMS distance of its detected centres from the solved ones (m).
    pub residual: f64,
    /// Its `camera_to_world` as calibrated (row-major): a later edit of the
    /// rig file (by hand or `calib refine`) shows as a difference.
    pub camera_to_world: [[f64; 4]; 4],
    /// Height of the floor this camera saw, under the calibrated pose, below
    /// the camera's foot point (m, world Y; the rig's floor is at
    /// `floor.height`). Absent when the camera saw no floor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor_height: Option<f64>,
    /// The unit normal of that floor in the world frame (under the
    /// calibrated pose); its angle from +Y is the floor's tilt. `scanbooth
    /// rig check` compares today's floor with it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor_normal: Option<[f64; 3]>,
}

impl TargetCalibration {
    /// The record of camera `id`, if the calibration included it.
    pub fn camera(&self, id: u16) -> Option<&TargetCameraRecord> {
        self.cameras.iter().find(|c| c.id == id)
    }
}

impl TargetCameraRecord {
    /// The tilt of the floor it saw (degrees from +Y), if it saw one.
    pub fn floor_tilt_deg(&self) -> Option<f64> {
        self.floor_normal.map(|n| {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            (n[1] / len).clamp(-1.0, 1.0).acos().to_degrees()
        })
    }

    /// Whether `camera_to_world` is still the calibrated pose (every entry
    /// within 1e-9: the rig file's own round trip is exact).
    pub fn pose_unchanged(&self, camera_to_world: &[[f64; 4]; 4]) -> bool {
        self.camera_to_world
            .iter()
            .flatten()
            .zip(camera_to_world.iter().flatten())
            .all(|(a, b)| (a - b).abs() <= 1e-9)
    }
}
