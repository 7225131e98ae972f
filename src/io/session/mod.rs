//! The session folder (DESIGN.md §4.4, docs/session-format.md): what
//! capture writes and replay reads.
//!
//! ```text
//! SESSION/                    0700
//!   session.json              manifest, written last (0600)
//!   cam0/000000.depth.png     16-bit depth frames (0600)
//!   cam0/000000.color.png     optional 8-bit RGB frames
//!   cam1/ …
//! ```
//!
//! [`SessionWriter`] writes every file atomically (temporary name, fsync,
//! rename, fsync of the folder) and rewrites the manifest after a shot's
//! frames, so a crash at any point leaves the previous valid session or the
//! new one. [`Session::open`] validates everything and reports all problems
//! at once.
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use scanbooth::io::depth_png::DepthImage;
//! use scanbooth::io::session::{Session, SessionStatus, SessionWriter, ShotFrame};
//! # let rig: scanbooth::calib::Rig = serde_json::from_str(r#"{"version":1,"name":"t",
//! #   "volume":{"min":[-1,0,-1],"max":[1,2,1]},"floor":{"height":0,"tolerance":0.01},
//! #   "cameras":[{"id":0,"device":"","serial":"s0","width":4,"height":3,"fx":1,"fy":1,"cx":2,
//! #   "cy":1.5,"depth_scale":1000,"depth_min":0.2,"depth_max":4,
//! #   "camera_to_world":[[1,0,0,0],[0,1,0,1],[0,0,1,-2],[0,0,0,1]]}]}"#)?;
//! let tmp = tempfile::tempdir()?;
//! let dir = tmp.path().join("session-1");
//! let mut writer = SessionWriter::create(&dir, &rig, "session-1")?;
//! let depth = DepthImage::from_data(4, 3, (0..12).collect())?;
//! writer.add_shot(&[ShotFrame { camera: 0, depth: &depth, color: None, timestamp_ns: 1 }])?;
//! writer.finish(SessionStatus::Complete)?;
//!
//! let session = Session::open(&dir)?;
//! assert_eq!(session.frame(0, 0)?, depth);
//! # Ok(()) }
//! ```

mod manifest;
pub mod privacy;
mod reader;
mod time;
mod validate;
mod writer;

use std::path::PathBuf;

pub use manifest::{
    CameraEvent, CameraEventKind, ColorEntry, FORMAT, FORMAT_VERSION, FrameEntry, FrameKind,
    GROUND_TRUTH_DIR, MANIFEST_FILE, Manifest, OUTPUTS_DIR, SessionStatus, Shot, camera_dir,
    color_file, depth_file, parse_manifest,
};
pub use reader::{Session, SessionReport};
pub use time::{now_rfc3339_utc, rfc3339_utc};
pub use writer::{SessionWriter, ShotFrame};

use crate::error::{Classify, ErrorClass, classify_io};
use crate::io::depth_png::DepthPngError;

/// Errors of the session writer and reader; each names the folder or file
/// and the field.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// Reading or writing a file or folder failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The writer was asked to create a session in a folder that already
    /// holds something.
    #[error("{dir}: already exists and is not an empty folder; refusing to mix sessions")]
    AlreadyExists {
        /// The folder.
        dir: PathBuf,
    },
    /// The folder has no `session.json` (not a session, or a crash before
    /// the first manifest was written).
    #[error(
        "{dir}: no session.json: not a session folder (or recording crashed before its first manifest)"
    )]
    NoManifest {
        /// The folder.
        dir: PathBuf,
    },
    /// `session.json` is not valid JSON or does not match the manifest schema.
    #[error("{file}: {message}")]
    Manifest {
        /// The manifest file.
        file: String,
        /// serde's message (field, line, column).
        message: String,
    },
    /// `format` is not `scanbooth-session`.
    #[error("{file}: field `format` is {found}, expected \"scanbooth-session\"")]
    WrongFormat {
        /// The manifest file.
        file: String,
        /// The value found (JSON), or `missing`.
        found: String,
    },
    /// `format_version` is not one this build reads.
    #[error("{file}: field `format_version` is {found}, this build reads version {supported} only")]
    UnsupportedVersion {
        /// The manifest file.
        file: String,
        /// The value found (JSON), or `missing`.
        found: String,
        /// The version supported.
        supported: u32,
    },
    /// The session failed validation; every problem found is listed.
    #[error("{}: invalid session, {} problem(s):\n  - {}", path.display(), problems.len(), problems.join("\n  - "))]
    Invalid {
        /// The session folder.
        path: PathBuf,
        /// One line per problem, each naming the file or field.
        problems: Vec<String>,
    },
    /// The rig given to the writer cannot describe a session.
    #[error("rig: {}", problems.join("; "))]
    InvalidRig {
        /// What is wrong, each naming the field.
        problems: Vec<String>,
    },
    /// A shot given to the writer is unusable; nothing was written.
    #[error("shot {shot}: {problem}")]
    BadShot {
        /// Index the shot would have had.
        shot: usize,
        /// What is wrong, naming the camera and field.
        problem: String,
    },
    /// A frame file could not be encoded or decoded.
    #[error(transparent)]
    Frame(#[from] DepthPngError),
    /// A frame file's bytes differ from the checksum in the manifest.
    #[error("{file}: crc32 {found:08x} differs from the manifest's {expected:08x}")]
    Checksum {
        /// The frame file (relative).
        file: String,
        /// CRC-32 of the file.
        found: u32,
        /// CRC-32 listed in the manifest.
        expected: u32,
    },
    /// A depth frame's size differs from its camera's calibration.
    #[error(
        "{file}: size {width}x{height} differs from camera {camera} ({expected_width}x{expected_height})"
    )]
    FrameSize {
        /// The frame file (relative).
        file: String,
        /// Camera id.
        camera: u16,
        /// Frame width (px).
        width: u32,
        /// Frame height (px).
        height: u32,
        /// Calibrated width (px).
        expected_width: u32,
        /// Calibrated height (px).
        expected_height: u32,
    },
    /// The session has no frame for that shot and camera.
    #[error("{}: no frame of camera {camera} in shot {shot}", dir.display())]
    NoSuchFrame {
        /// The session folder.
        dir: PathBuf,
        /// Shot index.
        shot: usize,
        /// Camera id.
        camera: u16,
    },
    /// An earlier manifest write failed, so the state on disk is uncertain;
    /// the writer refuses further shots.
    #[error("{}: an earlier manifest write failed; the writer accepts no more shots", dir.display())]
    Poisoned {
        /// The session folder.
        dir: PathBuf,
    },
    /// Serialising the manifest failed.
    #[error("serialising session.json: {message}")]
    Serialize {
        /// serde's message.
        message: String,
    },
}

impl Classify for SessionError {
    fn class(&self) -> ErrorClass {
        match self {
            SessionError::Io { source, .. } => classify_io(source),
            SessionError::Frame(e) => e.class(),
            SessionError::Poisoned { .. } | SessionError::Serialize { .. } => ErrorClass::Runtime,
            SessionError::AlreadyExists { .. }
            | SessionError::NoManifest { .. }
            | SessionError::Manifest { .. }
            | SessionError::WrongFormat { .. }
            | SessionError::UnsupportedVersion { .. }
            | SessionError::Invalid { .. }
            | SessionError::InvalidRig { .. }
            | SessionError::BadShot { .. }
            | SessionError::Checksum { .. }
            | SessionError::FrameSize { .. }
            | SessionError::NoSuchFrame { .. } => ErrorClass::BadInput,
        }
    }
}
