//! The rig health check (`scanbooth rig check`): is every
//! camera of the rig streaming, are its depth units right, is its pose the
//! calibrated one, do neighbouring views agree? Run every morning on the
//! empty booth. docs/rig-check.md is the operator's version of this text.
//!
//! **One code path for recordings and live cameras.** [`check_rig`] takes a
//! [`FrameSource`]: a session of the empty booth through
//! [`crate::acquire::ReplaySource`], the live cameras through
//! `acquire::live::device` (feature `live`). [`collect::collect_frames`]
//! polls every stream in its own thread for a bounded number of frames and
//! a bounded time, so the check never hangs.
//!
//! Frames: camera frames are OpenCV (x right, y down, z forward), the world
//! frame is the booth floor (+Y up, origin at the booth centre); the rig's
//! `camera_to_world` maps one into the other. Lengths are metres (reports:
//! mm), angles degrees.
//!
//! Per camera, each check gives a [`Finding`] with a [`Verdict`] and what to
//! do; the camera's verdict is the worst of its findings, the rig's the
//! worst of its cameras'.
//!
//! 1. **Streaming** ([`CheckKind::Streaming`]): no frame within
//!    [`RigCheckOptions::first_frame_timeout`] (2 s), a stream that ends or
//!    fails before its first frame, or no stream at all → *fail* ("no
//!    frames"). Frames of another size than the rig's → *fail*.
//! 2. **Frame rate** ([`CheckKind::FrameRate`]): `1 / median(Δt)` of the
//!    frame timestamps (a replay delivered as fast as possible still has its
//!    recorded timestamps) against [`RigCheckOptions::expected_fps`] (30):
//!    below 50 % → *fail* (shots cannot be assembled in sync), below 90 % or
//!    more than 10 % of frames dropped (sequence gaps) → *warning*; a single
//!    frame → *warning* (rate not measurable).
//! 3. **Floor and depth units** ([`CheckKind::FloorVisible`],
//!    [`CheckKind::DepthUnits`], [`CheckKind::Pose`]), on the last frame
//!    ([`floor`]): the pixels whose ray the rig predicts to hit the floor
//!    are back-projected with no depth limit, a first scale `s₀ = median(z /
//!    z_predicted)` undoes any unit error, and [`crate::depth::find_floor`]
//!    finds the floor plane in the world frame. The camera-to-floor
//!    distance measured along the rays over the one the extrinsics predict
//!    (`C.y − floor.height`) is the *scale ratio* `r`; a rotation about the
//!    camera centre does not change it, a unit error multiplies it.
//!    - `r` within 8 % of a common unit mix-up factor ([`units`]: ×4, ×5,
//!      ×8, ×10, ×25.4, ×39.37, ×100, ×1000 or their inverses) → *fail*,
//!      named ("depth_scale looks 10× too small … set depth_scale to
//!      10000");
//!    - `r` more than 25 % from 1 otherwise → *fail* (scale wrong, no known
//!      mix-up);
//!    - else the pose: floor tilt (angle of its normal from +Y, which is the
//!      camera's rotation error about a horizontal axis) above 1.5° →
//!      *fail* "looks rotated by X°"; the floor's height below the seen
//!      floor points more than 30 mm from `floor.height` → *fail* "looks
//!      offset"; above half of either (0.75°, 15 mm) → *warning*;
//!    - fewer than 100 measured floor pixels, or no plane within 15° and
//!      0.5 m of the predicted floor → *warning* (the camera cannot see the
//!      floor: cannot judge it), not a failure.
//! 4. **Overlap** ([`CheckKind::Overlap`], [`overlap`]): from the rig alone,
//!    the 10 cm floor cells every camera sees (centre in the image, within
//!    the depth range, incidence below 70°); pairs sharing at least 25 cells
//!    (0.25 m²) should overlap. From the data, the floor points of both
//!    cameras in the shared cells (world frame, recorded extrinsics), and
//!    the *gap* between them: the median over one camera's points of its
//!    height above the mean of its 8 nearest points of the other (the
//!    height difference, not the raw nearest-neighbour distance, which the
//!    in-plane point spacing would dominate), averaged over both
//!    directions. A gap above 30 mm is a disagreement. A camera that
//!    disagrees with every measured neighbour (at least two, or one that
//!    agrees with another camera) is the culprit → *fail*; a disagreement
//!    with a culprit or with a camera whose depth-units or pose check
//!    failed is explained by it; any other disagreement → *warning* on
//!    both cameras; a camera
//!    with almost no floor (< 10 points) where the rig says it overlaps a
//!    neighbour that sees the floor there (≥ 50 points) → *warning*.
//!    A rotation about the vertical axis slides the floor along itself and
//!    is invisible on an empty floor: `scanbooth calib refine` with a person
//!    in the booth finds it.
//!
//! 5. **Drift since the target calibration** ([`CheckKind::Drift`],
//!    [`drift`]), for a rig marked by `scanbooth calib target`: each
//!    camera's floor today against the floor it saw when calibrated (same
//!    estimator): turned above 0.1° or moved above 3 mm → *warning*
//!    (recalibrate soon), above 0.5° or 20 mm → *fail*; a pose in the rig
//!    file that is no longer the calibrated one → *warning*.
//!
//! The rig verdict decides the exit code of `scanbooth rig check`: 0 when no
//! camera fails (warnings included), 1 when one does. A bad rig file or
//! session is an error ([`HealthError`], exit 2), not a failed check.

pub mod broken;
pub mod collect;
pub mod drift;
pub mod floor;
pub mod overlap;
pub mod report;
pub mod units;

use std::collections::BTreeMap;
use std::time::Duration;

use rayon::prelude::*;
use serde::Serialize;

use crate::acquire::{AcquireError, FrameSource};
use crate::calib::{CalibError, Rig};
use crate::geom::RigidTransform;

pub use broken::{RigBreak, break_rig, parse_break, write_empty_booth_session};
pub use collect::{CameraFrames, StreamEnd, collect_frames};
pub use floor::{FloorMeasurement, FloorOutcome, measure_floor};
pub use overlap::{PairCheck, PredictedOverlap, predict_overlaps};
pub use units::{UnitMixup, diagnose_scale};

/// Below this fraction of the expected frame rate a camera fails.
pub const FPS_FAIL_FRACTION: f64 = 0.5;
/// Below this fraction of the expected frame rate a camera gets a warning.
pub const FPS_WARN_FRACTION: f64 = 0.9;
/// More than this fraction of dropped frames (sequence gaps) is a warning.
pub const DROPPED_WARN_FRACTION: f64 = 0.1;

/// How the check runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RigCheckOptions {
    /// The rate every camera should stream at (frames/s, default 30).
    pub expected_fps: f64,
    /// Frames collected per camera at most (default 30: one second at 30
    /// fps, enough for a median interval).
    pub max_frames: usize,
    /// Longest time frames are collected (default 5 s).
    pub max_duration: Duration,
    /// A camera without a first frame within this time is not streaming
    /// (default 2 s: a camera needs well under a second to start).
    pub first_frame_timeout: Duration,
    /// Seed of the floor RANSAC.
    pub seed: u64,
}

impl Default for RigCheckOptions {
    fn default() -> Self {
        RigCheckOptions {
            expected_fps: 30.0,
            max_frames: 30,
            max_duration: Duration::from_secs(5),
            first_frame_timeout: Duration::from_secs(2),
            seed: 0,
        }
    }
}

/// The outcome of one check or of a whole camera or rig; ordered from best
/// to worst.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Nothing to do.
    Ok,
    /// Usable, but look at it (or the check could not judge).
    Warning,
    /// Do not scan customers until it is fixed.
    Fail,
}

impl Verdict {
    /// `ok`, `warning`, `fail`.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Warning => "warning",
            Verdict::Fail => "fail",
        }
    }
}

/// Which check a [`Finding`] belongs to (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckKind {
    /// Present and streaming frames of the right size.
    Streaming,
    /// Frame rate and dropped frames.
    FrameRate,
    /// Whether the floor could be seen and found.
    FloorVisible,
    /// Depth units (scale ratio).
    DepthUnits,
    /// The calibrated pose (floor level and at its height).
    Pose,
    /// Agreement with the neighbouring views.
    Overlap,
    /// Movement since the last calibration by the target ([`drift`]).
    Drift,
}

/// One check's result for one camera.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    /// The check.
    pub check: CheckKind,
    /// Its verdict.
    pub verdict: Verdict,
    /// What was found (numbers in mm and degrees).
    pub message: String,
    /// What the operator should do (empty when nothing).
    pub action: String,
}

impl Finding {
    fn new(check: CheckKind, verdict: Verdict, message: String, action: &str) -> Finding {
        Finding {
            check,
            verdict,
            message,
            action: action.to_string(),
        }
    }
}

/// Everything checked about one camera.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraCheck {
    /// Camera id.
    pub camera: u16,
    /// Its serial (from the rig).
    pub serial: String,
    /// The worst verdict of its findings.
    pub verdict: Verdict,
    /// Frames received.
    pub frames: usize,
    /// Frame rate from the timestamps (frames/s); `None` below two frames.
    pub fps: Option<f64>,
    /// Frames missing between the received ones (sequence gaps).
    pub dropped_frames: u64,
    /// The floor measurement, when the floor was found.
    pub floor: Option<FloorMeasurement>,
    /// For a rig calibrated by the target: the drift since ([`drift`]).
    pub drift: Option<drift::TargetDrift>,
    /// Every check's finding, in check order.
    pub findings: Vec<Finding>,
}

impl CameraCheck {
    /// The finding of `check`, if that check ran.
    pub fn finding(&self, check: CheckKind) -> Option<&Finding> {
        self.findings.iter().find(|f| f.check == check)
    }

    /// The worst finding (the first among equals), if any.
    pub fn worst(&self) -> Option<&Finding> {
        let mut worst: Option<&Finding> = None;
        for f in &self.findings {
            if worst.is_none_or(|w| f.verdict > w.verdict) {
                worst = Some(f);
            }
        }
        worst
    }
}

/// The whole check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigCheckReport {
    /// The rig's name.
    pub rig: String,
    /// The frame source ([`FrameSource::describe`]).
    pub source: String,
    /// The expected frame rate (frames/s).
    pub expected_fps: f64,
    /// The worst camera verdict.
    pub verdict: Verdict,
    /// One entry per rig camera, ascending by id.
    pub cameras: Vec<CameraCheck>,
    /// The camera pairs the rig predicts to overlap, with what was measured.
    pub overlaps: Vec<PairCheck>,
    /// Cameras the source streamed that the rig does not have (ignored).
    pub unknown_cameras: Vec<u16>,
}

impl RigCheckReport {
    /// The check of camera `id`.
    pub fn camera(&self, id: u16) -> Option<&CameraCheck> {
        self.cameras.iter().find(|c| c.camera == id)
    }

    /// Number of cameras with `verdict`.
    pub fn count(&self, verdict: Verdict) -> usize {
        self.cameras.iter().filter(|c| c.verdict == verdict).count()
    }
}

/// Why the check could not run (as opposed to a check that ran and failed).
#[derive(Debug, thiserror::Error)]
pub enum HealthError {
    /// An option is out of range.
    #[error("rig check: {field} = {value}: expected {expected}")]
    BadOption {
        /// The option.
        field: &'static str,
        /// Its value.
        value: String,
        /// What is accepted.
        expected: &'static str,
    },
    /// The frame source could not be opened (names the session or device).
    #[error(transparent)]
    Source(#[from] AcquireError),
    /// A camera's `camera_to_world` is not rigid.
    #[error(transparent)]
    Calib(#[from] CalibError),
    /// Back-projection refused a camera's parameters.
    #[error(transparent)]
    Depth(#[from] crate::depth::DepthError),
    /// A `--break` specification is malformed or names no rig camera.
    #[error("--break {text:?}: {reason}")]
    BadBreak {
        /// The specification as given.
        text: String,
        /// What is wrong and what is expected.
        reason: String,
    },
    /// Rendering the synthetic empty booth failed.
    #[error(transparent)]
    Synth(#[from] crate::synth::raster::SynthError),
    /// Writing the synthetic session failed.
    #[error(transparent)]
    Session(#[from] crate::io::session::SessionError),
    /// Writing a ground-truth file failed.
    #[error(transparent)]
    Scan(#[from] crate::synth::scan::ScanError),
}

impl crate::error::Classify for HealthError {
    fn class(&self) -> crate::ErrorClass {
        match self {
            HealthError::BadOption { .. } | HealthError::BadBreak { .. } => {
                crate::ErrorClass::BadInput
            }
            HealthError::Source(e) => e.class(),
            HealthError::Calib(e) => e.class(),
            HealthError::Depth(e) => e.class(),
            HealthError::Synth(e) => e.class(),
            HealthError::Session(e) => e.class(),
            HealthError::Scan(e) => e.class(),
        }
    }
}

fn check_options(options: &RigCheckOptions) -> Result<(), HealthError> {
    if !(options.expected_fps.is_finite() && options.expected_fps > 0.0) {
        return Err(HealthError::BadOption {
            field: "expected_fps",
            value: options.expected_fps.to_string(),
            expected: "a positive number of frames per second",
        });
    }
    if options.max_frames == 0 {
        return Err(HealthError::BadOption {
            field: "max_frames",
            value: "0".to_string(),
            expected: "at least 1",
        });
    }
    Ok(())
}

/// Runs the whole check of `rig` on the frames of `source` (module docs).
///
/// Errors only when the check cannot run: bad options, a source that
/// cannot be opened, a non-rigid camera pose, unusable intrinsics. Every
/// camera problem is a verdict in the report.
pub fn check_rig(
    rig: &Rig,
    source: Box<dyn FrameSource>,
    options: &RigCheckOptions,
) -> Result<RigCheckReport, HealthError> {
    check_options(options)?;
    let mut cameras = rig.cameras.clone();
    cameras.sort_by_key(|c| c.id);
    let poses: Vec<RigidTransform> = cameras
        .iter()
        .map(|c| c.camera_to_world())
        .collect::<Result<_, _>>()?;
    let description = source.describe();
    let streams = source.into_streams()?;
    let mut collected: BTreeMap<u16, CameraFrames> = collect_frames(streams, options)
        .into_iter()
        .map(|c| (c.camera, c))
        .collect();
    let unknown_cameras: Vec<u16> = collected
        .keys()
        .copied()
        .filter(|id| rig.camera(*id).is_none())
        .collect();

    let per_camera: Vec<(CameraCheck, Option<Vec<glam::Vec3>>)> = cameras
        .par_iter()
        .map(|camera| check_camera(rig, camera, collected.get(&camera.id), options))
        .collect::<Result<_, HealthError>>()?;
    collected.clear();

    let floor_points: BTreeMap<u16, Vec<glam::Vec3>> = per_camera
        .iter()
        .filter_map(|(c, p)| p.as_ref().map(|p| (c.camera, p.clone())))
        .collect();
    let predicted = predict_overlaps(rig, &cameras, &poses);
    let overlaps: Vec<PairCheck> = predicted
        .par_iter()
        .map(|p| overlap::measure_pair(p, floor_points.get(&p.a), floor_points.get(&p.b)))
        .collect();
    let failed: std::collections::BTreeSet<u16> = per_camera
        .iter()
        .filter(|(c, _)| {
            c.findings.iter().any(|f| {
                f.verdict == Verdict::Fail
                    && matches!(f.check, CheckKind::DepthUnits | CheckKind::Pose)
            })
        })
        .map(|(c, _)| c.camera)
        .collect();
    let mut overlap_findings = overlap::judge(&cameras, &overlaps, &floor_points, &failed);

    let mut checks: Vec<CameraCheck> = per_camera.into_iter().map(|(c, _)| c).collect();
    for check in &mut checks {
        if let Some(f) = overlap_findings.remove(&check.camera) {
            check.findings.push(f);
        }
        check.verdict = check
            .findings
            .iter()
            .map(|f| f.verdict)
            .max()
            .unwrap_or(Verdict::Ok);
    }
    let verdict = checks
        .iter()
        .map(|c| c.verdict)
        .max()
        .unwrap_or(Verdict::Fail);
    Ok(RigCheckReport {
        rig: rig.name.clone(),
        source: description,
        expected_fps: options.expected_fps,
        verdict,
        cameras: checks,
        overlaps,
        unknown_cameras,
    })
}

/// Frame rate (frames/s) from the median interval of `timestamps_ns`
/// (ascending); `None` below two frames or with no positive interval.
pub fn median_fps(timestamps_ns: &[u64]) -> Option<f64> {
    let mut dt: Vec<u64> = timestamps_ns
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .filter(|&d| d > 0)
        .collect();
    if dt.is_empty() {
        return None;
    }
    dt.sort_unstable();
    let n = dt.len();
    let median = if n.is_multiple_of(2) {
        (dt[n / 2 - 1] as f64 + dt[n / 2] as f64) / 2.0
    } else {
        dt[n / 2] as f64
    };
    Some(1e9 / median)
}

/// Streaming, frame rate and floor checks of one camera; also returns its
/// floor points (world frame, recorded pose) for the overlap check.
fn check_camera(
    rig: &Rig,
    camera: &crate::calib::Camera,
    frames: Option<&CameraFrames>,
    options: &RigCheckOptions,
) -> Result<(CameraCheck, Option<Vec<glam::Vec3>>), HealthError> {
    let mut check = CameraCheck {
        camera: camera.id,
        serial: camera.serial.clone(),
        verdict: Verdict::Ok,
        frames: frames.map_or(0, |f| f.timestamps_ns.len()),
        fps: None,
        dropped_frames: 0,
        floor: None,
        drift: None,
        findings: Vec::new(),
    };
    let device = if camera.device.is_empty() {
        String::new()
    } else {
        format!(", device {}", camera.device)
    };
    let connect = format!(
        "check the camera's power and cable (serial {}{device}), then run the check again",
        camera.serial
    );
    let Some(frames) = frames else {
        check.findings.push(Finding::new(
            CheckKind::Streaming,
            Verdict::Fail,
            "no frames: the source has no stream for this camera".to_string(),
            &connect,
        ));
        return Ok((check, None));
    };
    let Some(last) = frames.last.as_ref() else {
        let why = match &frames.end {
            StreamEnd::Failed(reason) => format!("no frames: the stream failed: {reason}"),
            StreamEnd::NoFirstFrame => format!(
                "no frames within {:.1} s: not streaming",
                options.first_frame_timeout.as_secs_f64()
            ),
            StreamEnd::Ended | StreamEnd::Enough | StreamEnd::TimedOut => {
                "no frames: the stream ended without any".to_string()
            }
        };
        check.findings.push(Finding::new(
            CheckKind::Streaming,
            Verdict::Fail,
            why,
            &connect,
        ));
        return Ok((check, None));
    };
    if (last.depth.width, last.depth.height) != (camera.width, camera.height) {
        check.findings.push(Finding::new(
            CheckKind::Streaming,
            Verdict::Fail,
            format!(
                "frames are {}x{} px, the rig says {}x{} px",
                last.depth.width, last.depth.height, camera.width, camera.height
            ),
            "set the camera to its calibrated resolution, or use the rig file calibrated for this one",
        ));
        return Ok((check, None));
    }
    let streaming = match &frames.end {
        StreamEnd::Failed(reason) => Finding::new(
            CheckKind::Streaming,
            Verdict::Warning,
            format!("{} frames, then the stream failed: {reason}", check.frames),
            &connect,
        ),
        _ => Finding::new(
            CheckKind::Streaming,
            Verdict::Ok,
            format!("streaming: {} frames received", check.frames),
            "",
        ),
    };
    check.findings.push(streaming);

    check.fps = median_fps(&frames.timestamps_ns);
    check.dropped_frames = frames
        .sequences
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]).saturating_sub(1))
        .sum();
    check
        .findings
        .push(frame_rate_finding(&check, options.expected_fps));

    let outcome = measure_floor(&last.depth, camera, &rig.floor, options.seed)?;
    let points = match outcome {
        FloorOutcome::NotSeen { reason } => {
            check.findings.push(Finding::new(
                CheckKind::FloorVisible,
                Verdict::Warning,
                format!("cannot judge depth units and pose: {reason}"),
                "make sure the booth is empty and the floor is in view; if the camera was knocked, run `scanbooth calib refine`",
            ));
            None
        }
        FloorOutcome::Found {
            measurement,
            points_world,
        } => {
            check.findings.push(Finding::new(
                CheckKind::FloorVisible,
                Verdict::Ok,
                format!(
                    "floor found: {} of {} floor pixels on the plane",
                    measurement.inliers, measurement.floor_pixels
                ),
                "",
            ));
            check
                .findings
                .extend(floor::judge(camera, &measurement, &rig.floor));
            check.floor = Some(measurement);
            Some(points_world)
        }
    };
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    if let Some((d, finding)) = drift::judge_drift(rig, camera, &frames.recent, options.seed, now) {
        check.drift = Some(d);
        check.findings.push(finding);
    }
    Ok((check, points))
}

fn frame_rate_finding(check: &CameraCheck, expected_fps: f64) -> Finding {
    let action_rate = "check the camera's USB bandwidth (one camera per controller) and its configured frame rate";
    let Some(fps) = check.fps else {
        return Finding::new(
            CheckKind::FrameRate,
            Verdict::Warning,
            format!("frame rate not measurable from {} frame(s)", check.frames),
            "record or collect more frames (several shots) to measure it",
        );
    };
    let total = check.frames as u64 + check.dropped_frames;
    let dropped_fraction = check.dropped_frames as f64 / total.max(1) as f64;
    if fps < FPS_FAIL_FRACTION * expected_fps {
        Finding::new(
            CheckKind::FrameRate,
            Verdict::Fail,
            format!("{fps:.1} fps, expected {expected_fps:.1}"),
            action_rate,
        )
    } else if fps < FPS_WARN_FRACTION * expected_fps {
        Finding::new(
            CheckKind::FrameRate,
            Verdict::Warning,
            format!("{fps:.1} fps, expected {expected_fps:.1}"),
            action_rate,
        )
    } else if dropped_fraction > DROPPED_WARN_FRACTION {
        Finding::new(
            CheckKind::FrameRate,
            Verdict::Warning,
            format!(
                "{fps:.1} fps but {} of {total} frames dropped",
                check.dropped_frames
            ),
            action_rate,
        )
    } else {
        Finding::new(
            CheckKind::FrameRate,
            Verdict::Ok,
            format!("{fps:.1} fps (expected {expected_fps:.1})"),
            "",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_fps_uses_the_median_interval() {
        // Intervals 33, 33, 100 (one stall) and 34 ms: median 33.5 ms.
        let ts = [0, 33_000_000, 66_000_000, 166_000_000, 200_000_000];
        let fps = median_fps(&ts).unwrap();
        assert!((fps - 1e9 / 33_500_000.0).abs() < 1e-9, "{fps}");
        assert_eq!(median_fps(&[5]), None);
        assert_eq!(median_fps(&[5, 5]), None);
    }

    #[test]
    fn verdicts_order_from_ok_to_fail() {
        assert!(Verdict::Ok < Verdict::Warning && Verdict::Warning < Verdict::Fail);
        assert_eq!(
            serde_json::to_string(&Verdict::Warning).unwrap(),
            "\"warning\""
        );
    }

    #[test]
    fn bad_options_name_the_field() {
        let err = check_options(&RigCheckOptions {
            expected_fps: 0.0,
            ..RigCheckOptions::default()
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains("expected_fps = 0"), "{err}");
    }
}
