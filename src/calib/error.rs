//! The calibration module's error type and the validation problem it carries.

use crate::error::{Classify, ErrorClass, classify_io};
use crate::geom::GeomError;
use std::fmt;
use std::path::PathBuf;

/// Which validation rule a [`CalibProblem`] breaks (docs/calibration.md,
/// "Validation rules").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProblemKind {
    /// `version` is not a format version this code reads (1 or 2), or a
    /// version-2 field is in a version-1 rig.
    Version,
    /// The rig has no camera at all.
    NoCameras,
    /// Two cameras share one id.
    DuplicateId,
    /// `width` or `height` is zero.
    ImageSize,
    /// `fx` or `fy` is not positive and finite.
    FocalLength,
    /// `cx` is outside `[0, width)` or `cy` outside `[0, height)`.
    PrincipalPoint,
    /// A distortion coefficient is not finite.
    Distortion,
    /// `depth_scale` is not positive and finite.
    DepthScale,
    /// Not `0 < depth_min < depth_max`, both finite.
    DepthRange,
    /// `camera_to_world` is not a rigid transform (orthonormal, det +1,
    /// last row `0 0 0 1`, tolerance 1e-6).
    NotRigid,
    /// The booth volume centre lies behind the camera (z ≤ 0 in its frame).
    FacesAwayFromVolume,
    /// A sensor-model parameter is negative, non-finite or out of its range.
    SensorModel,
    /// The booth volume is empty or not finite on some axis.
    Volume,
    /// The floor height is not finite or its tolerance is not positive.
    Floor,
    /// An Open3D intrinsic matrix is not a pinhole matrix (skew, last row).
    NotPinhole,
    /// The calibration target (`target`) or the target-calibration record
    /// (`target_calibration`) holds an impossible value.
    Target,
    /// `front` is not a finite horizontal unit vector.
    Front,
}

/// One problem found by validation: which camera, which field, and what was
/// expected.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibProblem {
    /// The rule broken.
    pub kind: ProblemKind,
    /// The camera id, when the problem belongs to one camera.
    pub camera: Option<u16>,
    /// JSON path of the field, e.g. `cameras[2].fx`, `volume.min[1]`.
    pub field: String,
    /// What is wrong and what was expected, with the value found.
    pub message: String,
}

impl fmt::Display for CalibProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.camera {
            Some(id) => write!(f, "camera {id}: {}: {}", self.field, self.message),
            None => write!(f, "{}: {}", self.field, self.message),
        }
    }
}

/// Errors of loading, validating, importing and saving rig calibrations.
/// Every variant names the file (or source) it is about.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// Reading or writing a file failed.
    #[error("rig calibration file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The text is not JSON of the expected shape: syntax error, unknown or
    /// missing field, wrong type. `path` is the JSON path where it happened
    /// (e.g. `cameras[2].fxx`; `.` for the top level).
    #[error("{source_name}:{line}:{column}: {}{message}", path_prefix(path))]
    Parse {
        /// The file (or other source) being read.
        source_name: String,
        /// 1-based line of the error (0 if unknown).
        line: usize,
        /// 1-based column of the error (0 if unknown).
        column: usize,
        /// JSON path of the offending value.
        path: String,
        /// serde's message, e.g. "unknown field `fxx`, expected one of `id`, …".
        message: String,
    },
    /// The file parsed but breaks validation rules; every problem is listed.
    #[error("{source_name}: invalid rig calibration, {} problem(s):{}", problems.len(), problem_lines(problems))]
    Invalid {
        /// The file (or other source) being read.
        source_name: String,
        /// All problems found (never empty).
        problems: Vec<CalibProblem>,
    },
    /// Something refers to camera ids that the rig does not define.
    #[error(
        "{source_name}: rig '{rig}' has no camera {}; it defines cameras [{}] and every camera referred to must be in the rig file (field `cameras`)",
        join_ids(missing),
        join_ids(available)
    )]
    MissingCameras {
        /// The rig file (or other source) the rig came from.
        source_name: String,
        /// The rig's `name`.
        rig: String,
        /// Ids asked for but absent.
        missing: Vec<u16>,
        /// Ids the rig has.
        available: Vec<u16>,
    },
    /// One camera's `camera_to_world` is not a rigid transform.
    #[error("camera {camera}: camera_to_world: {source}")]
    NotRigid {
        /// Camera id.
        camera: u16,
        /// What is wrong with the matrix.
        source: GeomError,
    },
    /// The rig could not be serialised to JSON (not expected for any value).
    #[error("rig '{rig}' could not be serialised to JSON: {message}")]
    Serialize {
        /// The rig's `name`.
        rig: String,
        /// serde_json's message.
        message: String,
    },
}

fn path_prefix(path: &str) -> String {
    if path.is_empty() || path == "." {
        String::new()
    } else {
        format!("{path}: ")
    }
}

fn problem_lines(problems: &[CalibProblem]) -> String {
    problems.iter().map(|p| format!("\n  - {p}")).collect()
}

fn join_ids(ids: &[u16]) -> String {
    ids.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl CalibError {
    /// The validation problems, if this is [`CalibError::Invalid`]; empty otherwise.
    pub fn problems(&self) -> &[CalibProblem] {
        match self {
            CalibError::Invalid { problems, .. } => problems,
            _ => &[],
        }
    }
}

impl Classify for CalibError {
    fn class(&self) -> ErrorClass {
        match self {
            CalibError::Io { source, .. } => classify_io(source),
            CalibError::Serialize { .. } => ErrorClass::Runtime,
            CalibError::Parse { .. }
            | CalibError::Invalid { .. }
            | CalibError::MissingCameras { .. }
            | CalibError::NotRigid { .. } => ErrorClass::BadInput,
        }
    }
}
