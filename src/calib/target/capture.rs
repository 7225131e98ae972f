//! `scanbooth capture --target ball`: records a ball session shot by shot,
//! telling the operator where to hold the ball next.
//!
//! For every position of the [`Plan`]: the [`Operator`] is asked to hold the
//! ball there ([`Operator::hold`]: a live booth prints the instruction and
//! waits for the operator to confirm; the simulated operator moves the ball
//! in the simulated scene). Then every camera's stream is polled, round
//! robin with short waits, until each has delivered a frame after the
//! confirmation plus [`BallCaptureOptions::settle`] (frames buffered before
//! are dropped); those frames are one shot, **persisted before anything
//! else** (the session writer: atomic, fsynced, manifest last). Only then
//! is the ball looked for in each view ([`super::detect::observe_view`],
//! the rig's poses); only the cameras whose balls agree (within
//! [`BallCaptureOptions::consensus_m`] of the largest group, placed by the
//! rig's poses) count as seeing it. A shot seen by fewer than
//! [`BallCaptureOptions::min_cameras`] cameras is re-asked, with which
//! cameras saw it, at most [`BallCaptureOptions::retries`] times; the shot
//! stays in the session either way (every shot with two or more cameras
//! helps the solve). After every shot [`Operator::shot_done`] gets the
//! outcome and the progress: positions done, per camera how many positions
//! it saw, and how many camera pairs have shared at least
//! [`super::plan::PlanOptions::min_pair_positions`] positions.
//!
//! The streams are any [`CameraStream`]s: the live V4L2 cameras (feature
//! `live`), a replay, or the simulated ball rig
//! ([`crate::acquire::ball::SimulatedBallRig`]). A camera whose stream fails
//! is left out of the following shots and named in the report.
//!
//! Written beside the frames: `SESSION/outputs/target-capture.json`, the plan
//! and every shot's outcome ([`BallCaptureReport`]).

use super::TargetError;
use super::detect::{DetectOptions, observe_view};
use super::plan::{Plan, PlannedPosition};
use super::solve::consensus;
use crate::acquire::{CameraStream, Clock, Poll};
use crate::calib::Rig;
use crate::io::depth_png::DepthImage;
use crate::io::session::{OUTPUTS_DIR, SessionStatus, SessionWriter, ShotFrame};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

/// File name of the capture report inside `SESSION/outputs/`.
pub const CAPTURE_REPORT_FILE: &str = "target-capture.json";

/// Settings of the capture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallCaptureOptions {
    /// Cameras that must see the ball for a shot to count (default 3).
    pub min_cameras: usize,
    /// Re-asks of a position at most (default 2).
    pub retries: usize,
    /// Time after the operator's confirmation before frames count (default
    /// 0.3 s: the ball stops swinging, buffered frames are dropped).
    pub settle: Duration,
    /// Longest wait for a camera's frame (default 2 s).
    pub frame_timeout: Duration,
    /// Pairs count as covered with this many shared positions (default 3).
    pub min_pair_positions: usize,
    /// Cameras whose ball lies farther than this from the largest group of
    /// the shot's detections do not count (m, default 0.35; as the solve's
    /// `consensus_m`).
    pub consensus_m: f64,
    /// The ball search.
    pub detect: DetectOptions,
}

impl Default for BallCaptureOptions {
    fn default() -> Self {
        BallCaptureOptions {
            min_cameras: 3,
            retries: 2,
            settle: Duration::from_millis(300),
            frame_timeout: Duration::from_secs(2),
            min_pair_positions: 3,
            consensus_m: 0.35,
            detect: DetectOptions::default(),
        }
    }
}

/// What the operator is asked.
#[derive(Debug, Clone, PartialEq)]
pub struct HoldRequest<'a> {
    /// The position.
    pub position: &'a PlannedPosition,
    /// Positions in the plan.
    pub of: usize,
    /// 0 for the first ask, then 1, 2… for re-asks.
    pub attempt: usize,
    /// Why it is re-asked (empty on the first ask).
    pub reason: String,
}

/// The outcome of one shot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShotOutcome {
    /// The shot's index in the session.
    pub shot: usize,
    /// The planned position it was for.
    pub position: usize,
    /// 0 for the first ask.
    pub attempt: usize,
    /// Cameras that found the ball.
    pub seen_by: Vec<u16>,
    /// Cameras the plan expected to see it.
    pub expected: Vec<u16>,
    /// Whether enough cameras saw it.
    pub accepted: bool,
    /// The ball's centre in the world by the rig's poses (mean over the
    /// cameras that saw it; m).
    pub centre: Option<DVec3>,
    /// Distance of that centre from the asked position (m).
    pub offset_m: Option<f64>,
    /// Why cameras did not see it (`camera N: …`).
    pub notes: Vec<String>,
}

/// The progress after a shot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Positions accepted or given up.
    pub done: usize,
    /// Positions in the plan.
    pub total: usize,
    /// Per camera: accepted shots that it saw.
    pub per_camera: Vec<(u16, usize)>,
    /// Camera pairs with at least the wanted shared positions.
    pub pairs_covered: usize,
    /// Camera pairs the plan covers.
    pub pairs_total: usize,
}

/// The person holding the ball (a live operator at the console, or the
/// simulated one).
pub trait Operator {
    /// Asks them to hold the ball at `request.position`; returns when they
    /// confirm it is there.
    fn hold(&mut self, request: &HoldRequest<'_>) -> Result<(), TargetError>;

    /// The outcome of the shot just taken and the progress.
    fn shot_done(&mut self, outcome: &ShotOutcome, progress: &Progress);
}

/// What [`capture_ball`] did (also `outputs/target-capture.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BallCaptureReport {
    /// The plan held.
    pub plan: Plan,
    /// Every shot, in session order.
    pub shots: Vec<ShotOutcome>,
    /// Planned positions never seen by enough cameras.
    pub given_up: Vec<usize>,
    /// Cameras whose stream failed, with the error.
    pub failed_cameras: Vec<String>,
    /// The last progress.
    pub progress: Progress,
}

/// What a ball capture records: the rig (its poses place the detections
/// for the operator's feedback), the plan, and the new session.
#[derive(Debug, Clone, Copy)]
pub struct BallSession<'a> {
    /// The rig recorded in the session.
    pub rig: &'a Rig,
    /// The positions to ask for.
    pub plan: &'a Plan,
    /// The session folder to create.
    pub dir: &'a Path,
    /// The session id.
    pub id: &'a str,
}

/// Records the ball session (module docs). `streams` are the rig's
/// cameras' streams (any order, one per camera); `clock` times the
/// settling and the waits.
pub fn capture_ball(
    streams: Vec<Box<dyn CameraStream>>,
    session: BallSession<'_>,
    operator: &mut dyn Operator,
    clock: &dyn Clock,
    options: &BallCaptureOptions,
) -> Result<BallCaptureReport, TargetError> {
    let BallSession {
        rig,
        plan,
        dir,
        id: session_id,
    } = session;
    let radius = rig.calibration_target().radius();
    let poses = rig
        .cameras
        .iter()
        .map(|c| c.camera_to_world())
        .collect::<Result<Vec<_>, _>>()?;
    let mut streams: BTreeMap<u16, Box<dyn CameraStream>> =
        streams.into_iter().map(|s| (s.camera(), s)).collect();
    let mut writer = SessionWriter::create(dir, rig, session_id)?;
    let mut shots: Vec<ShotOutcome> = Vec::new();
    let mut given_up = Vec::new();
    let mut failed_cameras = Vec::new();
    let mut seen_count: BTreeMap<u16, usize> = rig.cameras.iter().map(|c| (c.id, 0)).collect();
    let mut pairs: BTreeMap<(u16, u16), usize> = BTreeMap::new();
    let pairs_total = plan.pairs.len();
    let mut progress = Progress {
        done: 0,
        total: plan.positions.len(),
        per_camera: seen_count.iter().map(|(&k, &v)| (k, v)).collect(),
        pairs_covered: 0,
        pairs_total,
    };
    for position in &plan.positions {
        let mut reason = String::new();
        let mut accepted = false;
        for attempt in 0..=options.retries {
            operator.hold(&HoldRequest {
                position,
                of: plan.positions.len(),
                attempt,
                reason: reason.clone(),
            })?;
            let frames = grab_shot(&mut streams, clock, options, &mut failed_cameras);
            if frames.is_empty() {
                let why = failed_cameras.join("; ");
                let _ = writer.finish(SessionStatus::Failed {
                    reason: format!("no camera delivered a frame: {why}"),
                });
                return Err(TargetError::BadOption {
                    field: "cameras",
                    value: why,
                    expected: "at least one camera streaming",
                });
            }
            // Persist first.
            let shot_frames: Vec<ShotFrame<'_>> = frames
                .iter()
                .map(|(&camera, (ts, image))| ShotFrame {
                    camera,
                    depth: image,
                    color: None,
                    timestamp_ns: *ts,
                })
                .collect();
            let shot = writer.add_shot(&shot_frames)?;
            // Then look.
            let mut seen_by = Vec::new();
            let mut notes = Vec::new();
            let mut centres = Vec::new();
            for (k, camera) in rig.cameras.iter().enumerate() {
                let Some((_, image)) = frames.get(&camera.id) else {
                    notes.push(format!("camera {}: no frame", camera.id));
                    continue;
                };
                let mut o = options.detect;
                o.seed ^= shot as u64;
                let view = observe_view(image, camera, &poses[k], rig.floor.height, radius, &o)?;
                match view.ball {
                    Some(b) => {
                        seen_by.push(camera.id);
                        centres.push(poses[k].apply_point_f64(b.centre));
                    }
                    None => notes.push(format!("camera {}: {}", camera.id, view.note)),
                }
            }
            // Only the cameras that agree on where the ball is count.
            let agree = consensus(&centres, options.consensus_m);
            let mut kept = Vec::new();
            let mut agreeing = Vec::new();
            for ((&id, c), ok) in seen_by.iter().zip(&centres).zip(&agree) {
                if *ok {
                    kept.push(id);
                    agreeing.push(*c);
                } else {
                    notes.push(format!(
                        "camera {id}: found a ball-sized sphere away from where the others see the ball (the hand?)"
                    ));
                }
            }
            seen_by = kept;
            let centre = (!agreeing.is_empty())
                .then(|| agreeing.iter().fold(DVec3::ZERO, |s, c| s + *c) / agreeing.len() as f64);
            accepted = seen_by.len() >= options.min_cameras;
            if accepted {
                for &a in &seen_by {
                    *seen_count.entry(a).or_default() += 1;
                    for &b in &seen_by {
                        if a < b {
                            *pairs.entry((a, b)).or_default() += 1;
                        }
                    }
                }
            }
            let outcome = ShotOutcome {
                shot,
                position: position.index,
                attempt,
                seen_by: seen_by.clone(),
                expected: position.expected.clone(),
                accepted,
                centre,
                offset_m: centre.map(|c| (c - position.centre).length()),
                notes,
            };
            let last = accepted || attempt == options.retries;
            progress = Progress {
                done: progress.done + usize::from(last),
                total: plan.positions.len(),
                per_camera: seen_count.iter().map(|(&k, &v)| (k, v)).collect(),
                pairs_covered: plan
                    .pairs
                    .iter()
                    .filter(|p| {
                        pairs.get(&p.cameras).copied().unwrap_or(0) >= options.min_pair_positions
                    })
                    .count(),
                pairs_total,
            };
            operator.shot_done(&outcome, &progress);
            shots.push(outcome);
            if accepted {
                break;
            }
            reason = if seen_by.is_empty() {
                "no camera saw the ball".to_string()
            } else {
                format!(
                    "only camera(s) {} saw the ball (need {}): hold it again, the stick low and your body out of the cameras' view",
                    seen_by
                        .iter()
                        .map(u16::to_string)
                        .collect::<Vec<_>>()
                        .join(", "),
                    options.min_cameras
                )
            };
        }
        if !accepted {
            given_up.push(position.index);
        }
    }
    writer.finish(SessionStatus::Complete)?;
    let report = BallCaptureReport {
        plan: plan.clone(),
        shots,
        given_up,
        failed_cameras,
        progress,
    };
    write_report(dir, &report)?;
    Ok(report)
}

fn write_report(dir: &Path, report: &BallCaptureReport) -> Result<(), TargetError> {
    let out = dir.join(OUTPUTS_DIR);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| TargetError::Write { path, source }
    };
    if !out.is_dir() {
        crate::io::atomic::create_private_dir(&out).map_err(io(&out))?;
    }
    let text = serde_json::to_string_pretty(report).map_err(|e| TargetError::Write {
        path: out.join(CAPTURE_REPORT_FILE),
        source: std::io::Error::other(e),
    })?;
    let file = out.join(CAPTURE_REPORT_FILE);
    crate::io::atomic::write_atomic(&file, text.as_bytes()).map_err(io(&file))
}

/// One frame per working camera, each delivered after the confirmation plus
/// the settling time (module docs): (timestamp, image) by camera id. A
/// camera that fails is dropped from `streams` and named in `failed`; one
/// that times out is left out of this shot.
fn grab_shot(
    streams: &mut BTreeMap<u16, Box<dyn CameraStream>>,
    clock: &dyn Clock,
    options: &BallCaptureOptions,
    failed: &mut Vec<String>,
) -> BTreeMap<u16, (u64, DepthImage)> {
    let start = clock.now();
    let settled = start + options.settle;
    let deadline = settled + options.frame_timeout;
    let mut out: BTreeMap<u16, (u64, DepthImage)> = BTreeMap::new();
    let mut dead = Vec::new();
    loop {
        let mut pending = false;
        for (&id, stream) in streams.iter_mut() {
            if out.contains_key(&id) || dead.contains(&id) {
                continue;
            }
            pending = true;
            match stream.poll(Duration::from_millis(10)) {
                Ok(Poll::Frame(frame)) => {
                    if clock.now() >= settled {
                        out.insert(id, (frame.timestamp_ns, frame.depth));
                    }
                }
                Ok(Poll::Pending) => {}
                Ok(Poll::End) => {
                    dead.push(id);
                    failed.push(format!("camera {id}: its stream ended"));
                }
                Err(e) => {
                    dead.push(id);
                    failed.push(e.to_string());
                }
            }
        }
        if !pending || clock.now() >= deadline {
            break;
        }
    }
    for id in dead {
        streams.remove(&id);
    }
    out
}
