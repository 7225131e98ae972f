//! Calibration of the rig by a target: a ball of known radius on a stick,
//! moved by the operator through the booth (`scanbooth capture --target
//! ball`, `scanbooth calib target`; docs/calibration.md, "Calibrating with
//! the ball").
//!
//! - [`record`]: what the rig file says (the target's diameter, the last
//!   calibration: date, residuals, each camera's calibrated pose and floor);
//! - [`points`], [`floor`], [`sphere`], [`detect`]: the ball's centre (and
//!   the floor plane) in one camera's depth image, in its frame, with a
//!   covariance;
//! - [`solve`]: every camera's pose from the centres seen by several cameras
//!   (joint least squares over all cameras and positions), the gauge fixed
//!   by the floor or one camera;
//! - [`calibrate`]: a recorded session to a calibrated rig, with a report
//!   per camera and the refusal when the positions do not constrain a
//!   camera;
//! - [`plan`]: where the operator holds the ball (positions covering the
//!   volume and every camera pair), and [`capture`]: the shot-by-shot
//!   capture that tells them, over any [`crate::acquire::FrameSource`].
//!
//! Frames: world = booth floor, +Y up; camera = OpenCV; `camera_to_world`
//! maps the second into the first. Units: metres and degrees in the library,
//! millimetres in reports.

pub mod calibrate;
pub mod capture;
pub mod detect;
pub mod floor;
pub mod plan;
pub mod points;
pub mod record;
pub mod solve;
pub mod sphere;

pub use calibrate::{
    CalibrateOptions, TargetOutput, TargetReport, calibrate_session, write_target_rig,
};
pub use detect::{BallDetection, DetectOptions, ViewObservation, observe_view};
pub use floor::{FloorObservation, FloorSearch};
pub use plan::{Plan, PlanOptions, PlannedPosition, plan_positions};
pub use record::{CalibrationTarget, TargetCalibration, TargetCameraRecord};
pub use solve::{Gauge, Observation, Solution, SolveOptions, solve_rig};

use crate::calib::CalibError;
use crate::depth::DepthError;
use crate::error::{Classify, ErrorClass};
use crate::io::session::SessionError;

/// Errors of the target calibration. Each names the file, camera or option
/// it is about.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    /// A depth image cannot be used with its camera (size, intrinsics).
    #[error(transparent)]
    Depth(#[from] DepthError),
    /// The rig cannot be read or is invalid.
    #[error(transparent)]
    Calib(#[from] CalibError),
    /// The session cannot be read.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// An option or parameter is out of range.
    #[error("{field} = {value}: expected {expected}")]
    BadOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        expected: &'static str,
    },
    /// The session's cameras are not the rig's.
    #[error("{session}: {message}")]
    Mismatch {
        /// The session folder.
        session: String,
        /// What differs (camera and field).
        message: String,
    },
    /// The positions do not constrain every camera: nothing is written.
    #[error("calib target refused: the ball positions do not constrain {}:\n  - {}", cameras_list(.reasons), .reasons.join("\n  - "))]
    Refused {
        /// One line per refused camera, naming it and what is missing.
        reasons: Vec<String>,
    },
    /// Writing the calibrated rig failed.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

fn cameras_list(reasons: &[String]) -> String {
    if reasons.len() == 1 {
        "one camera".to_string()
    } else {
        format!("{} cameras", reasons.len())
    }
}

impl Classify for TargetError {
    fn class(&self) -> ErrorClass {
        match self {
            TargetError::Depth(_)
            | TargetError::BadOption { .. }
            | TargetError::Mismatch { .. } => ErrorClass::BadInput,
            TargetError::Calib(e) => e.class(),
            TargetError::Session(e) => e.class(),
            TargetError::Refused { .. } => ErrorClass::Runtime,
            TargetError::Write { source, .. } => crate::error::classify_io(source),
        }
    }
}
