//! `session.json`: the manifest of a session folder (docs/session-format.md).

use serde::{Deserialize, Serialize};

use super::SessionError;
use crate::calib::Rig;

/// Value of [`Manifest::format`].
pub const FORMAT: &str = "scanbooth-session";
/// The manifest format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Synthetic sessions keep their ground truth (true surface, true rig) in
/// this sub-folder; the reader ignores it.
pub const GROUND_TRUTH_DIR: &str = "ground_truth";
/// `scanbooth capture` writes the fitted body, measurements and report of
/// the session's last shot into this sub-folder (docs/outputs.md); the
/// reader ignores it, a purge removes it with the session, an anonymised
/// copy leaves it out.
pub const OUTPUTS_DIR: &str = "outputs";
/// File name of the manifest inside the session folder.
pub const MANIFEST_FILE: &str = "session.json";

/// The manifest: everything a reader needs to trust and use the frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`FORMAT`] (`scanbooth-session`).
    pub format: String,
    /// Format version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Session id given by the capturing program.
    pub id: String,
    /// When the session was created, RFC 3339 UTC (`2024-02-29T13:05:09Z`).
    pub created: String,
    /// Version of the scanbooth software that wrote the session.
    pub software_version: String,
    /// Whether recording is still going on, finished, or stopped early.
    pub status: SessionStatus,
    /// A full copy of the rig calibration used for the capture.
    pub rig: Rig,
    /// Ids of the cameras recorded in this session (each in `rig.cameras`).
    pub cameras: Vec<u16>,
    /// The acknowledged shots, `shots[i].index == i`.
    pub shots: Vec<Shot>,
    /// Camera disconnects, stalls and the like, in the order they happened.
    #[serde(default)]
    pub camera_events: Vec<CameraEvent>,
}

/// One shot: at most one frame per camera, taken at (nearly) the same time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shot {
    /// Position of the shot in [`Manifest::shots`] (0-based).
    pub index: usize,
    /// The frames, sorted by camera id.
    pub frames: Vec<FrameEntry>,
    /// True when every session camera has a frame (`missing` is empty).
    pub complete: bool,
    /// Session cameras without a frame in this shot, ascending.
    pub missing: Vec<u16>,
}

/// What kind of file a frame is. Only depth PNGs exist in format version 1;
/// a per-camera PLY cloud will be another variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameKind {
    /// A 16-bit grayscale depth PNG (`camN/IIIIII.depth.png`).
    DepthPng,
}

/// One camera's frame of a shot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameEntry {
    /// Camera id (in [`Manifest::cameras`]).
    pub camera: u16,
    /// The file's kind.
    pub kind: FrameKind,
    /// Path of the frame file relative to the session folder, `/`-separated.
    pub file: String,
    /// CRC-32 (IEEE) of the frame file's bytes.
    pub crc32: u32,
    /// The optional registered 8-bit RGB colour frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color: Option<ColorEntry>,
    /// Capture time (ns, the capturing host's monotonic clock); strictly
    /// increasing per camera across shots.
    pub timestamp_ns: u64,
}

/// The optional colour frame of a [`FrameEntry`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColorEntry {
    /// Path relative to the session folder (`camN/IIIIII.color.png`).
    pub file: String,
    /// CRC-32 (IEEE) of the file's bytes.
    pub crc32: u32,
}

/// State of the session as a whole. JSON: `{"state": "recording"}`,
/// `{"state": "complete"}`, `{"state": "interrupted", "reason": "…"}`,
/// `{"state": "failed", "reason": "…"}`; any other field is an error.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "StatusRepr", into = "StatusRepr")]
pub enum SessionStatus {
    /// The writer is (or was, if it crashed) still adding shots. Every
    /// listed shot is nevertheless complete on disk.
    Recording,
    /// The writer finished normally.
    Complete,
    /// Recording was stopped early (operator, customer left); shots are usable.
    Interrupted {
        /// Why.
        reason: String,
    },
    /// Recording failed (a camera, the disk); listed shots are still valid.
    Failed {
        /// Why.
        reason: String,
    },
}

/// The JSON form of [`SessionStatus`] (serde ignores `deny_unknown_fields`
/// on unit variants of internally tagged enums, hence this strict struct).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StatusRepr {
    state: StatusState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
}

#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum StatusState {
    Recording,
    Complete,
    Interrupted,
    Failed,
}

impl TryFrom<StatusRepr> for SessionStatus {
    type Error = String;
    fn try_from(r: StatusRepr) -> Result<SessionStatus, String> {
        match (r.state, r.reason) {
            (StatusState::Recording, None) => Ok(SessionStatus::Recording),
            (StatusState::Complete, None) => Ok(SessionStatus::Complete),
            (StatusState::Interrupted, Some(reason)) => Ok(SessionStatus::Interrupted { reason }),
            (StatusState::Failed, Some(reason)) => Ok(SessionStatus::Failed { reason }),
            (StatusState::Recording | StatusState::Complete, Some(_)) => {
                Err("status.reason: only `interrupted` and `failed` have a reason".to_string())
            }
            (StatusState::Interrupted | StatusState::Failed, None) => {
                Err("status.reason: missing (required for `interrupted` and `failed`)".to_string())
            }
        }
    }
}

impl From<SessionStatus> for StatusRepr {
    fn from(s: SessionStatus) -> StatusRepr {
        let (state, reason) = match s {
            SessionStatus::Recording => (StatusState::Recording, None),
            SessionStatus::Complete => (StatusState::Complete, None),
            SessionStatus::Interrupted { reason } => (StatusState::Interrupted, Some(reason)),
            SessionStatus::Failed { reason } => (StatusState::Failed, Some(reason)),
        };
        StatusRepr { state, reason }
    }
}

/// Something that happened to a camera during recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraEvent {
    /// Camera id.
    pub camera: u16,
    /// What happened.
    pub kind: CameraEventKind,
    /// Number of shots acknowledged when it happened (the next shot's index).
    pub at_shot: usize,
    /// When (ns, same clock as [`FrameEntry::timestamp_ns`]).
    pub at_ns: u64,
}

/// Kinds of [`CameraEvent`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraEventKind {
    /// The device vanished.
    Disconnected,
    /// The device came back.
    Reconnected,
    /// The device stopped delivering frames for longer than the timeout.
    Stalled,
    /// Frames were dropped (the consumer could not keep up).
    DroppedFrames,
}

/// Relative path of a shot's depth frame: `camN/IIIIII.depth.png`.
pub fn depth_file(camera: u16, shot: usize) -> String {
    format!("cam{camera}/{shot:06}.depth.png")
}

/// Relative path of a shot's colour frame: `camN/IIIIII.color.png`.
pub fn color_file(camera: u16, shot: usize) -> String {
    format!("cam{camera}/{shot:06}.color.png")
}

/// Folder of a camera's frames: `camN`.
pub fn camera_dir(camera: u16) -> String {
    format!("cam{camera}")
}

/// Only the two fields that decide whether the rest can be parsed at all.
#[derive(Deserialize)]
struct FormatProbe {
    format: Option<serde_json::Value>,
    format_version: Option<serde_json::Value>,
}

/// Parses manifest bytes. The format name and version are checked first,
/// so a manifest of another version is reported as such rather than as an
/// unknown field. `file` names the manifest in errors.
pub fn parse_manifest(bytes: &[u8], file: &str) -> Result<Manifest, SessionError> {
    let bad = |e: serde_json::Error| SessionError::Manifest {
        file: file.to_string(),
        message: e.to_string(),
    };
    let probe: FormatProbe = serde_json::from_slice(bytes).map_err(bad)?;
    let shown =
        |v: &Option<serde_json::Value>| v.as_ref().map_or("missing".to_string(), |v| v.to_string());
    if probe.format.as_ref().and_then(|v| v.as_str()) != Some(FORMAT) {
        return Err(SessionError::WrongFormat {
            file: file.to_string(),
            found: shown(&probe.format),
        });
    }
    if probe.format_version.as_ref().and_then(|v| v.as_u64()) != Some(u64::from(FORMAT_VERSION)) {
        return Err(SessionError::UnsupportedVersion {
            file: file.to_string(),
            found: shown(&probe.format_version),
            supported: FORMAT_VERSION,
        });
    }
    serde_json::from_slice(bytes).map_err(bad)
}

impl std::fmt::Display for SessionStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SessionStatus::Recording => {
                f.write_str("recording (not finished: the capture may have been killed)")
            }
            SessionStatus::Complete => f.write_str("complete"),
            SessionStatus::Interrupted { reason } => write!(f, "interrupted: {reason}"),
            SessionStatus::Failed { reason } => write!(f, "failed: {reason}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_json_shape() {
        let s = SessionStatus::Failed {
            reason: "disk full".into(),
        };
        assert_eq!(
            serde_json::to_string(&s).unwrap(),
            r#"{"state":"failed","reason":"disk full"}"#
        );
        assert_eq!(
            serde_json::from_str::<SessionStatus>(r#"{"state":"recording"}"#).unwrap(),
            SessionStatus::Recording
        );
        assert!(
            serde_json::from_str::<SessionStatus>(r#"{"state":"complete","extra":1}"#).is_err()
        );
        assert!(serde_json::from_str::<SessionStatus>(r#"{"state":"paused"}"#).is_err());
        assert!(serde_json::from_str::<SessionStatus>(r#"{"state":"failed"}"#).is_err());
        assert!(
            serde_json::from_str::<SessionStatus>(r#"{"state":"complete","reason":"x"}"#).is_err()
        );
    }

    #[test]
    fn version_is_checked_before_the_schema() {
        let err = parse_manifest(
            br#"{"format":"scanbooth-session","format_version":3,"new":true}"#,
            "m.json",
        );
        assert!(
            matches!(&err, Err(SessionError::UnsupportedVersion { found, supported: 1, .. }) if found == "3"),
            "{err:?}"
        );
        let err = parse_manifest(br#"{"format_version":1}"#, "m.json");
        assert!(
            matches!(&err, Err(SessionError::WrongFormat { found, .. }) if found == "missing"),
            "{err:?}"
        );
        let err = parse_manifest(b"{", "m.json");
        assert!(
            matches!(&err, Err(SessionError::Manifest { file, .. }) if file == "m.json"),
            "{err:?}"
        );
    }
}
