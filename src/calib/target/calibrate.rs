//! `scanbooth calib target SESSION --rig IN --out OUT`: a recorded ball
//! session to a calibrated rig.
//!
//! Every frame of every shot is searched for the ball and the floor
//! ([`super::detect::observe_view`], in parallel) with IN's intrinsics and
//! poses (the session's recorded cameras must be IN's: same ids in the same
//! order, image size, intrinsics, distortion and depth scale, or the run
//! stops naming the field). Each shot is one ball position. The detections
//! go into the joint solve ([`super::solve::solve_rig`]); each camera's
//! floor is the mean of the planes it found over the shots (normal and
//! offset averaged: the floor does not move, the noise does).
//!
//! The output rig is IN with every camera's `camera_to_world` replaced by the
//! solved one, format version 2, and the `target_calibration` record: date,
//! session id, ball diameter, gauge, positions, the overall residual and per
//! camera its positions, residual, calibrated pose and floor (height below
//! the camera, tilt). [`write_target_rig`] writes it only when no camera is
//! refused: a half-calibrated rig would mix trusted and untrusted poses.
//!
//! **Verdicts** per camera: `calibrated`; `gauge` (held still with
//! `--fixed`); `refused` with the reason. Warnings (the rig is written):
//! a residual above [`CalibrateOptions::warn_residual_m`] (the ball moved
//! during shots, or the depth scale is off), a floor more than
//! [`CalibrateOptions::warn_floor_m`] from the rig's floor or tilted more
//! than [`CalibrateOptions::warn_floor_tilt_deg`] under the solved pose
//! (its depth units or the floor itself).

use super::TargetError;
use super::detect::{DetectOptions, ViewObservation, observe_view};
use super::floor::FloorObservation;
use super::record::{TargetCalibration, TargetCameraRecord};
use super::solve::{Gauge, Observation, Solution, SolveOptions, solve_rig};
use crate::calib::{RIG_FORMAT_VERSION_TARGET, Rig};
use crate::io::session::{Session, now_rfc3339_utc};
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Settings of [`calibrate_session`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrateOptions {
    /// The ball search.
    pub detect: DetectOptions,
    /// The joint solve (and its gauge).
    pub solve: SolveOptions,
    /// A camera residual above this is a warning (m, default 0.0015).
    pub warn_residual_m: f64,
    /// A floor farther than this from the rig's floor is a warning (m,
    /// default 0.01).
    pub warn_floor_m: f64,
    /// A floor tilted more than this is a warning (degrees, default 0.5).
    pub warn_floor_tilt_deg: f64,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        CalibrateOptions {
            detect: DetectOptions::default(),
            solve: SolveOptions::default(),
            warn_residual_m: 0.0015,
            warn_floor_m: 0.01,
            warn_floor_tilt_deg: 0.5,
        }
    }
}

/// One camera's line of the report (mm and degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetCameraReport {
    /// Camera id.
    pub camera: u16,
    /// `calibrated`, `gauge` or `refused`.
    pub verdict: String,
    /// Why it was refused (empty otherwise).
    pub reason: String,
    /// Shots in which it found the ball.
    pub detections: usize,
    /// Positions it saw with another camera, used by the solve.
    pub positions: usize,
    /// Its detections dropped as outliers by the solve.
    pub rejected: usize,
    /// RMS distance of its detected centres from the solved ones (mm).
    pub residual_mm: f64,
    /// Rotation of the correction from IN's pose (degrees).
    pub correction_deg: f64,
    /// Shift of the camera centre from IN's pose (mm).
    pub correction_mm: f64,
    /// Formal 1σ of the rotation, worst direction (degrees).
    pub sigma_deg: f64,
    /// Formal 1σ of the centre, worst direction (mm).
    pub sigma_mm: f64,
    /// Height of its floor below it under the solved pose (mm, world y).
    pub floor_height_mm: Option<f64>,
    /// Tilt of its floor (degrees).
    pub floor_tilt_deg: Option<f64>,
    /// What to look at (the rig is still written).
    pub warnings: Vec<String>,
}

/// Which cameras saw the ball in one shot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShotSummary {
    /// Shot index.
    pub shot: usize,
    /// Cameras that found the ball.
    pub seen_by: Vec<u16>,
    /// Per camera that did not: why (`camera N: …`).
    pub notes: Vec<String>,
}

/// The report of `calib target` (what `--json` prints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetReport {
    /// The session folder.
    pub session: String,
    /// The input rig's name.
    pub rig: String,
    /// The ball's diameter (mm).
    pub ball_diameter_mm: f64,
    /// `floor` or `camera N`.
    pub gauge: String,
    /// Cameras whose floor set the floor gauge.
    pub floors_used: usize,
    /// Shots read.
    pub shots: usize,
    /// Positions used by the solve (seen by two or more solved cameras).
    pub positions: usize,
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// RMS over every detection used of its distance to the solved centre (mm).
    pub residual_mm: f64,
    /// Whether the rig may be written (no camera refused).
    pub accepted: bool,
    /// One line per refused camera.
    pub refusals: Vec<String>,
    /// Per camera, in rig order.
    pub cameras: Vec<TargetCameraReport>,
    /// Per shot, who saw the ball.
    pub shot_summary: Vec<ShotSummary>,
}

/// The outcome of [`calibrate_session`]: the report, the calibrated rig
/// (IN's poses where refused) and every view's observation.
#[derive(Debug, Clone)]
pub struct TargetOutput {
    /// The report.
    pub report: TargetReport,
    /// The calibrated rig, marked (format version 2, `target_calibration`).
    pub rig: Rig,
    /// The solve itself.
    pub solution: Solution,
    /// Per shot, per rig camera (rig order), what its view showed (`None`:
    /// no frame).
    pub views: Vec<Vec<Option<ViewObservation>>>,
}

/// Checks that the session's recorded cameras are IN's (module docs).
fn check_cameras(session_rig: &Rig, rig: &Rig, file: &str) -> Result<(), TargetError> {
    let mismatch = |message: String| TargetError::Mismatch {
        session: file.to_string(),
        message,
    };
    if session_rig.cameras.len() != rig.cameras.len() {
        return Err(mismatch(format!(
            "rig.cameras: the session has {} camera(s), the rig {}",
            session_rig.cameras.len(),
            rig.cameras.len()
        )));
    }
    for (k, (s, r)) in session_rig.cameras.iter().zip(&rig.cameras).enumerate() {
        let fields: [(&str, f64, f64); 8] = [
            ("id", f64::from(s.id), f64::from(r.id)),
            ("width", f64::from(s.width), f64::from(r.width)),
            ("height", f64::from(s.height), f64::from(r.height)),
            ("fx", s.fx, r.fx),
            ("fy", s.fy, r.fy),
            ("cx", s.cx, r.cx),
            ("cy", s.cy, r.cy),
            ("depth_scale", s.depth_scale, r.depth_scale),
        ];
        for (name, found, expected) in fields {
            if found != expected {
                return Err(mismatch(format!(
                    "rig.cameras[{k}].{name} is {found}, the rig file says {expected}: record with this rig's cameras, or pass the rig they belong to"
                )));
            }
        }
        if s.distortion != r.distortion {
            return Err(mismatch(format!(
                "rig.cameras[{k}].distortion is {:?}, the rig file says {:?}",
                s.distortion, r.distortion
            )));
        }
    }
    Ok(())
}

/// Observes every view of every shot of `session` with `rig`'s cameras.
pub fn observe_session(
    session: &Session,
    rig: &Rig,
    options: &DetectOptions,
) -> Result<Vec<Vec<Option<ViewObservation>>>, TargetError> {
    let radius = rig.calibration_target().radius();
    let poses = rig
        .cameras
        .iter()
        .map(|c| c.camera_to_world())
        .collect::<Result<Vec<_>, _>>()?;
    let jobs: Vec<(usize, usize)> = (0..session.shot_count())
        .flat_map(|s| (0..rig.cameras.len()).map(move |k| (s, k)))
        .collect();
    let results = jobs
        .par_iter()
        .map(|&(shot, k)| {
            let camera = &rig.cameras[k];
            if session.frame_entry(shot, camera.id).is_none() {
                return Ok(None);
            }
            let image = session.frame(shot, camera.id)?;
            let mut o = *options;
            o.seed = options.seed ^ (shot as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            o.floor.seed = o.seed;
            observe_view(&image, camera, &poses[k], rig.floor.height, radius, &o).map(Some)
        })
        .collect::<Result<Vec<_>, TargetError>>()?;
    let n = rig.cameras.len();
    Ok(results.chunks(n.max(1)).map(<[_]>::to_vec).collect())
}

/// Calibrates `rig` from the ball session in `dir` (module docs).
/// `rig_name` names IN in messages.
pub fn calibrate_session(
    dir: &Path,
    rig: &Rig,
    options: &CalibrateOptions,
) -> Result<TargetOutput, TargetError> {
    let session = Session::open(dir)?;
    check_cameras(
        &session.manifest().rig,
        rig,
        &dir.join("session.json").display().to_string(),
    )?;
    let views = observe_session(&session, rig, &options.detect)?;
    calibrate_observations(
        &dir.display().to_string(),
        &session.manifest().id,
        rig,
        views,
        options,
    )
}

/// Mean floor plane per camera over the shots.
fn mean_floors(
    rig: &Rig,
    views: &[Vec<Option<ViewObservation>>],
) -> BTreeMap<u16, FloorObservation> {
    let mut out = BTreeMap::new();
    for (k, camera) in rig.cameras.iter().enumerate() {
        let found: Vec<FloorObservation> = views
            .iter()
            .filter_map(|shot| shot.get(k).cloned().flatten().and_then(|v| v.floor))
            .collect();
        if found.is_empty() {
            continue;
        }
        let n = found.len() as f64;
        let normal = found
            .iter()
            .fold(DVec3::ZERO, |s, f| s + f.normal)
            .normalize_or(found[0].normal);
        let offset = found.iter().map(|f| f.offset).sum::<f64>() / n;
        out.insert(
            camera.id,
            FloorObservation {
                normal,
                offset,
                inliers: found.iter().map(|f| f.inliers).sum(),
                rms_m: (found.iter().map(|f| f.rms_m * f.rms_m).sum::<f64>() / n).sqrt(),
                median_depth_m: found.iter().map(|f| f.median_depth_m).sum::<f64>() / n,
            },
        );
    }
    out
}

/// The solve and the report from observations already made (`views[shot][k]`
/// for rig camera k). `source` and `session_id` name the session.
pub fn calibrate_observations(
    source: &str,
    session_id: &str,
    rig: &Rig,
    views: Vec<Vec<Option<ViewObservation>>>,
    options: &CalibrateOptions,
) -> Result<TargetOutput, TargetError> {
    let mut observations = Vec::new();
    let mut detections = vec![0usize; rig.cameras.len()];
    let mut shot_summary = Vec::with_capacity(views.len());
    for (shot, row) in views.iter().enumerate() {
        let mut seen_by = Vec::new();
        let mut notes = Vec::new();
        for (k, view) in row.iter().enumerate() {
            let id = rig.cameras[k].id;
            match view {
                Some(ViewObservation { ball: Some(b), .. }) => {
                    detections[k] += 1;
                    seen_by.push(id);
                    observations.push(Observation {
                        camera: id,
                        position: shot,
                        centre: b.centre,
                        covariance: b.covariance_matrix(),
                    });
                }
                Some(v) => notes.push(format!("camera {id}: {}", v.note)),
                None => notes.push(format!("camera {id}: no frame")),
            }
        }
        shot_summary.push(ShotSummary {
            shot,
            seen_by,
            notes,
        });
    }
    let floors = mean_floors(rig, &views);
    let solution = solve_rig(rig, &observations, &floors, &options.solve)?;
    let inputs = rig
        .cameras
        .iter()
        .map(|c| c.camera_to_world())
        .collect::<Result<Vec<_>, _>>()?;
    let mut cameras = Vec::with_capacity(rig.cameras.len());
    for (k, c) in solution.cameras.iter().enumerate() {
        let (angle, dist) = inputs[k].difference(&c.camera_to_world);
        let mut warnings = Vec::new();
        if c.refusal.is_none() {
            if c.residual_m > options.warn_residual_m {
                warnings.push(format!(
                    "camera {}: residual {:.2} mm (above {:.1} mm): the ball may have moved during shots, or the depth scale is off",
                    c.camera,
                    c.residual_m * 1e3,
                    options.warn_residual_m * 1e3
                ));
            }
            if let Some(f) = c.floor {
                let (h, tilt) = (f.height, f.tilt_deg);
                if (h - rig.floor.height).abs() > options.warn_floor_m
                    || tilt > options.warn_floor_tilt_deg
                {
                    warnings.push(format!(
                        "camera {}: its floor is {:+.1} mm from the rig's floor and tilted {:.2}° under the calibrated pose: check its depth_scale and that the floor is level there",
                        c.camera,
                        (h - rig.floor.height) * 1e3,
                        tilt
                    ));
                }
            }
        }
        cameras.push(TargetCameraReport {
            camera: c.camera,
            verdict: if c.refusal.is_some() {
                "refused"
            } else if c.gauge {
                "gauge"
            } else {
                "calibrated"
            }
            .to_string(),
            reason: c.refusal.clone().unwrap_or_default(),
            detections: detections[k],
            positions: c.positions,
            rejected: c.rejected,
            residual_mm: c.residual_m * 1e3,
            correction_deg: angle.to_degrees(),
            correction_mm: dist * 1e3,
            sigma_deg: c.sigma_deg,
            sigma_mm: c.sigma_m * 1e3,
            floor_height_mm: c.floor.map(|f| f.height * 1e3),
            floor_tilt_deg: c.floor.map(|f| f.tilt_deg),
            warnings,
        });
    }
    let refusals = solution.refusals();
    let accepted = refusals.is_empty();
    let radius = rig.calibration_target().radius();
    let mut out_rig = rig.clone();
    for (camera, c) in out_rig.cameras.iter_mut().zip(&solution.cameras) {
        camera.camera_to_world = c.camera_to_world.to_rows();
    }
    out_rig.version = RIG_FORMAT_VERSION_TARGET;
    out_rig.target_calibration = Some(TargetCalibration {
        date: now_rfc3339_utc(),
        session: session_id.to_string(),
        software_version: env!("CARGO_PKG_VERSION").to_string(),
        ball_diameter: 2.0 * radius,
        gauge_camera: match options.solve.gauge {
            Gauge::Camera(g) => Some(g),
            Gauge::Floor => None,
        },
        positions: solution.centres.len(),
        residual: solution.residual_m,
        cameras: solution
            .cameras
            .iter()
            .zip(&out_rig.cameras)
            .map(|(c, cam)| TargetCameraRecord {
                id: c.camera,
                positions: c.positions,
                residual: c.residual_m,
                camera_to_world: cam.camera_to_world,
                floor_height: c.floor.map(|f| f.height),
                floor_normal: c.floor.map(|f| f.normal.to_array()),
            })
            .collect(),
    });
    let report = TargetReport {
        session: source.to_string(),
        rig: rig.name.clone(),
        ball_diameter_mm: 2e3 * radius,
        gauge: match options.solve.gauge {
            Gauge::Floor => "floor".to_string(),
            Gauge::Camera(g) => format!("camera {g}"),
        },
        floors_used: solution.floors_used,
        shots: views.len(),
        positions: solution.centres.len(),
        iterations: solution.iterations,
        residual_mm: solution.residual_m * 1e3,
        accepted,
        refusals,
        cameras,
        shot_summary,
    };
    Ok(TargetOutput {
        report,
        rig: out_rig,
        solution,
        views,
    })
}

/// Writes the calibrated rig to `out` (validated, atomically) when no camera
/// was refused; otherwise [`TargetError::Refused`] naming each refused camera
/// and what is missing, and nothing is written.
pub fn write_target_rig(output: &TargetOutput, out: &Path) -> Result<(), TargetError> {
    if !output.report.accepted {
        return Err(TargetError::Refused {
            reasons: output.report.refusals.clone(),
        });
    }
    output.rig.save(out)?;
    Ok(())
}
