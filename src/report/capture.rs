//! What a session's manifest says about its capture, for the report: when,
//! which cameras, how long, how well synchronised, what went wrong.

use crate::io::session::{CameraEventKind, Manifest, SessionStatus};

/// The capture as the report shows it (times in ms from the manifest's
/// frame timestamps, the capturing host's monotonic clock).
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureSummary {
    /// The session id (the customer's reference).
    pub session_id: String,
    /// When the session was created, RFC 3339 UTC.
    pub created_utc: String,
    /// `complete`, `recording`, `interrupted: why`, `failed: why`.
    pub status: String,
    /// Version of the software that captured it.
    pub software_version: String,
    /// Cameras of the rig.
    pub rig_cameras: usize,
    /// Cameras recorded in the session.
    pub cameras: usize,
    /// The shot processed (0-based).
    pub shot: usize,
    /// Shots in the session.
    pub shots: usize,
    /// Frames of the processed shot.
    pub frames_in_shot: usize,
    /// Session cameras without a frame in the processed shot.
    pub missing_cameras: Vec<u16>,
    /// Spread of the processed shot's frame timestamps, latest − earliest
    /// (ms): how far apart the cameras fired. `None` without frames.
    pub frame_spread_ms: Option<f64>,
    /// From the first frame of the session to its last (ms). `None`
    /// without frames.
    pub recording_ms: Option<f64>,
    /// Camera events (disconnects, stalls, drops), one line each.
    pub camera_events: Vec<String>,
}

impl CaptureSummary {
    /// The summary of `manifest` for shot `shot` (a shot past the end gives
    /// no frames, no spread).
    pub fn from_manifest(manifest: &Manifest, shot: usize) -> CaptureSummary {
        let status = match &manifest.status {
            SessionStatus::Recording => "recording".to_string(),
            SessionStatus::Complete => "complete".to_string(),
            SessionStatus::Interrupted { reason } => format!("interrupted: {reason}"),
            SessionStatus::Failed { reason } => format!("failed: {reason}"),
        };
        let this = manifest.shots.get(shot);
        let stamps: Vec<u64> = this
            .map(|s| s.frames.iter().map(|f| f.timestamp_ns).collect())
            .unwrap_or_default();
        let spread = |v: &[u64]| -> Option<f64> {
            let lo = v.iter().min()?;
            let hi = v.iter().max()?;
            Some((hi - lo) as f64 * 1e-6)
        };
        let all: Vec<u64> = manifest
            .shots
            .iter()
            .flat_map(|s| s.frames.iter().map(|f| f.timestamp_ns))
            .collect();
        let camera_events = manifest
            .camera_events
            .iter()
            .map(|e| {
                let what = match e.kind {
                    CameraEventKind::Disconnected => "disconnected",
                    CameraEventKind::Reconnected => "reconnected",
                    CameraEventKind::Stalled => "stalled",
                    CameraEventKind::DroppedFrames => "dropped frames",
                };
                format!("camera {} {what} before shot {}", e.camera, e.at_shot)
            })
            .collect();
        CaptureSummary {
            session_id: manifest.id.clone(),
            created_utc: manifest.created.clone(),
            status,
            software_version: manifest.software_version.clone(),
            rig_cameras: manifest.rig.cameras.len(),
            cameras: manifest.cameras.len(),
            shot,
            shots: manifest.shots.len(),
            frames_in_shot: this.map_or(0, |s| s.frames.len()),
            missing_cameras: this.map(|s| s.missing.clone()).unwrap_or_default(),
            frame_spread_ms: spread(&stamps),
            recording_ms: spread(&all),
            camera_events,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::session::CameraEvent;

    fn tiny() -> Manifest {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/fixtures/sessions/tiny/session.json"
        );
        serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
    }

    #[test]
    fn the_tiny_session_summary_has_its_timestamps_spread() {
        // tiny: 6 cameras 0.1 ms apart; shot 1 starts 33.333333 ms after shot 0.
        let s = CaptureSummary::from_manifest(&tiny(), 1);
        assert_eq!(s.session_id, "tiny");
        assert_eq!(s.created_utc, "2026-12-13T16:38:18Z");
        assert_eq!(s.status, "complete");
        assert_eq!((s.rig_cameras, s.cameras, s.shot, s.shots), (6, 6, 1, 2));
        assert_eq!(s.frames_in_shot, 6);
        assert!(s.missing_cameras.is_empty());
        assert!((s.frame_spread_ms.unwrap() - 0.5).abs() < 1e-9);
        assert!((s.recording_ms.unwrap() - 33.833333).abs() < 1e-9);
        assert!(s.camera_events.is_empty());
    }

    #[test]
    fn status_reasons_and_camera_events_are_spelled_out() {
        let mut m = tiny();
        m.status = SessionStatus::Interrupted {
            reason: "operator stop".into(),
        };
        m.camera_events.push(CameraEvent {
            camera: 4,
            kind: CameraEventKind::Disconnected,
            at_shot: 1,
            at_ns: 1_020_000_000,
        });
        let s = CaptureSummary::from_manifest(&m, 7);
        assert_eq!(s.status, "interrupted: operator stop");
        assert_eq!(s.camera_events, ["camera 4 disconnected before shot 1"]);
        // A shot past the end: no frames, no spread.
        assert_eq!(s.frames_in_shot, 0);
        assert_eq!(s.frame_spread_ms, None);
    }
}
