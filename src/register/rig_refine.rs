//! `scanbooth calib refine`: a rig's extrinsics refined from recorded
//! sessions (docs/calibration.md, "Refining the
//! calibration from sessions").
//!
//! Every session's selected shot(s) are processed with the IN rig's
//! intrinsics and *IN's* extrinsics (the sessions' recorded rigs must
//! describe the same cameras — ids, order, image size, intrinsics,
//! distortion, depth scale — or the run stops with an error naming the file
//! and field; their recorded extrinsics are not used). The views of all
//! shots go into one joint multi-view ICP ([`refine_rig`]): the cameras do
//! not move between sessions, the person does, so each camera has one
//! correction and every shot's view pairs add their normal equations to one
//! system. More sessions add evidence instead of being averaged afterwards.
//!
//! **Gauge.** One camera is held still (`fixed`, default the rig's first):
//! the refined rig is the IN rig's frame as seen by that camera. It is not
//! re-anchored to the floor: the floor is removed before registration (it
//! would dominate the overlap and let cameras slide along it), and the
//! fixed camera's own calibration against the floor is what defines y = 0.
//! Instead, the report gives for every camera that found the floor its
//! height and tilt under the *refined* pose (`floor_height_mm`,
//! `floor_tilt_deg`), so a gauge camera that is itself off shows as every
//! camera's floor off by the same amount (then refine with another
//! `--fixed`, or recalibrate that camera).
//!
//! **Evidence thresholds** ([`RefineOptions`]; a camera failing one is
//! refused with the reason, and then nothing is written):
//! - a camera with no frame in any selected shot: refused (no evidence);
//! - fewer than `min_points` (2000) points after processing over all its
//!   views: it sees almost nothing inside the booth volume (an empty booth,
//!   a blocked lens), and ICP on a few hundred points fits noise;
//! - fewer than `min_inliers` (1000) inlier correspondences with the other
//!   cameras, or less than `min_overlap_fraction` (5 %) of its points with
//!   an inlier in another view (final poses, 1 cm): too little overlap,
//!   the correction would rest on a sliver;
//! - conditioning below `min_conditioning` (2·10⁻⁴): the smallest eigenvalue
//!   of the camera's 6×6 information block (its pairs' Σ w JᵀJ about its
//!   own centre, rotations scaled by a `lever_arm_m` of 1 m so that 1 mrad
//!   counts as 1 mm), divided by its inlier count. It is the mean squared
//!   residual change per unit motion in the weakest direction: ≈ 0 for a
//!   plane sliding in itself or a sphere turning about its centre, which
//!   cannot fix the pose whatever the point count (measured values in
//!   docs/calibration.md);
//! - a correction above `max_correction_deg` (10°) or `max_correction_mm`
//!   (150 mm): not a drift but a moved camera or a rig file of another
//!   booth; calibrate that camera afresh;
//! - the joint solve ending `Degenerate` or `TooFewCorrespondences`: every
//!   camera refused.
//!
//! The uncertainty (1σ, mm at the camera centre and degrees, worst
//! direction) is the marginal covariance of each camera's pose from the
//! joint normal equations, scaled by the residual variance; it is formal
//! (neighbouring points' errors are correlated, so it is optimistic) but
//! shrinks as sessions are added. Reported, not a threshold.

use super::gicp::DepthNoise;
use super::multiview::{AlignmentStats, MultiviewOptions, RigCameraEvidence, View, refine_rig};
use super::{Kernel, RegisterError, Stage, Termination};
use crate::calib::{CalibError, Camera, Rig};
use crate::depth::{ProcessOptions, process_view};
use crate::error::{Classify, ErrorClass};
use crate::geom::RigidTransform;
use crate::io::session::{Session, SessionError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Settings of [`refine_from_sessions`]: the registration, the processing
/// and the evidence thresholds (module docs give the reasons).
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOptions {
    /// The joint ICP (default: the merge's schedule with a 25 cm stage in
    /// front, so that a camera off by 5° — 13 cm at 1.5 m — converges).
    pub multiview: MultiviewOptions,
    /// Depth processing of every view.
    pub process: ProcessOptions,
    /// Shots used per session, evenly spaced (≥ 1; default 1, the first).
    pub shots_per_session: usize,
    /// Fewest points a camera needs over all its views.
    pub min_points: usize,
    /// Fewest inlier correspondences with the other cameras.
    pub min_inliers: usize,
    /// Smallest fraction of its points overlapping another view.
    pub min_overlap_fraction: f64,
    /// Smallest conditioning (module docs), mean squared residual change per
    /// unit motion (m or rad·lever arm) in the weakest direction.
    pub min_conditioning: f64,
    /// Lever arm turning rotations into lengths for the conditioning (m).
    pub lever_arm_m: f64,
    /// Largest plausible rotation correction (degrees).
    pub max_correction_deg: f64,
    /// Largest plausible move of a camera centre (mm).
    pub max_correction_mm: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        let mut multiview = MultiviewOptions::default();
        multiview.stages.insert(
            0,
            Stage {
                max_correspondence_distance: 0.25,
                max_iterations: 10,
                kernel: Kernel::Huber { k: 0.06 },
            },
        );
        // The widest stage samples as few points as the next coarse one.
        let coarse = multiview.stage_points.first().copied().unwrap_or(0);
        multiview.stage_points.insert(0, coarse);
        RefineOptions {
            multiview,
            process: ProcessOptions::default(),
            shots_per_session: 1,
            min_points: 2000,
            min_inliers: 1000,
            min_overlap_fraction: 0.05,
            min_conditioning: 2e-4,
            lever_arm_m: 1.0,
            max_correction_deg: 10.0,
            max_correction_mm: 150.0,
        }
    }
}

/// A camera's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Refined, the evidence is sufficient.
    Refined,
    /// The fixed (gauge) camera, kept as it is; its evidence is sufficient.
    Fixed,
    /// The evidence is too weak (see the camera's `reasons`).
    Refused,
}

/// One camera's line of the report (mm and degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraRefinement {
    /// Camera id.
    pub camera: u16,
    /// Refined, fixed or refused.
    pub verdict: Verdict,
    /// Why it was refused (empty otherwise); each names the camera.
    pub reasons: Vec<String>,
    /// Shots (over all sessions) with a usable view of this camera.
    pub shots: usize,
    /// Points of its views after processing.
    pub points: usize,
    /// How far the correction moves the camera centre (mm).
    pub correction_mm: f64,
    /// Rotation angle of the correction (degrees).
    pub correction_deg: f64,
    /// Fraction of its points with an inlier in another view (final poses).
    pub overlap_fraction: f64,
    /// Inlier correspondences with the other cameras, recorded poses.
    pub inliers_before: usize,
    /// The same, refined poses.
    pub inliers_after: usize,
    /// RMS distance of those inliers, recorded poses (mm).
    pub residual_before_mm: f64,
    /// The same, refined poses (mm).
    pub residual_after_mm: f64,
    /// Conditioning of its pose (module docs; dimensionless).
    pub conditioning: f64,
    /// The weakest direction, e.g. `translation along (0.00, 1.00, 0.00)`.
    pub weakest_direction: String,
    /// 1σ of the camera centre, worst direction (mm); `None` for the fixed
    /// camera or a singular system.
    pub sigma_mm: Option<f64>,
    /// 1σ of the rotation, worst axis (degrees).
    pub sigma_deg: Option<f64>,
    /// Height of the floor this camera saw, under the refined pose (mm;
    /// `None`: no floor found in its views).
    pub floor_height_mm: Option<f64>,
    /// Tilt of that floor from horizontal (degrees).
    pub floor_tilt_deg: Option<f64>,
    /// The refined `camera_to_world` (row-major, m).
    pub camera_to_world: [[f64; 4]; 4],
}

/// The report of a refinement (what `calib refine --json` prints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefineReport {
    /// The IN rig file.
    pub rig_file: String,
    /// The session folders, in the order given.
    pub sessions: Vec<String>,
    /// Shots used in all.
    pub shots: usize,
    /// The fixed (gauge) camera.
    pub fixed_camera: u16,
    /// Whether every camera passed: only then is OUT written.
    pub accepted: bool,
    /// Every reason for refusing, one line each (empty when accepted).
    pub refusals: Vec<String>,
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// Why the refinement stopped.
    pub termination: Termination,
    /// Agreement of the recorded poses over all shots (mm at the last
    /// stage's distance).
    pub before: AlignmentStats,
    /// Agreement of the refined poses.
    pub after: AlignmentStats,
    /// Residual scale of the 1σ figures (mm).
    pub residual_sigma_mm: f64,
    /// Per camera, in rig order.
    pub cameras: Vec<CameraRefinement>,
}

/// A refinement: the report and the refined rig (IN with every refined
/// camera's `camera_to_world` replaced).
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOutput {
    /// The report.
    pub report: RefineReport,
    /// The refined rig.
    pub rig: Rig,
}

/// Errors of `calib refine`. Bad sessions and rigs are `BadInput` (exit
/// 2); a refusal for weak evidence is `Runtime` (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum RigRefineError {
    /// No session was given.
    #[error("calib refine: no session given; expected at least one session folder")]
    NoSessions,
    /// A session's recorded rig does not describe IN's cameras.
    #[error(
        "{file}: field `{field}` is {found}; expected {expected} as in the rig file {rig_file} (a session must be recorded with the same cameras)"
    )]
    RigMismatch {
        /// The session's manifest.
        file: String,
        /// JSON path of the field (`rig.cameras`, `rig.cameras[2].fx`).
        field: String,
        /// What the session has.
        found: String,
        /// What IN has.
        expected: String,
        /// The IN rig file.
        rig_file: String,
    },
    /// The fixed camera is not in the rig.
    #[error("--fixed {camera}: the rig has no camera {camera}; it has cameras {available:?}")]
    UnknownFixed {
        /// The camera asked for.
        camera: u16,
        /// The rig's cameras.
        available: Vec<u16>,
    },
    /// `shots_per_session` is 0.
    #[error("calib refine option shots_per_session is 0, expected at least 1")]
    NoShots,
    /// The evidence is too weak: nothing written.
    #[error(
        "calib refine: refused, the evidence is too weak ({} reason(s)); the refined rig was not written:\n  {}",
        .reasons.len(),
        .reasons.join("\n  ")
    )]
    Refused {
        /// Every reason, naming its camera.
        reasons: Vec<String>,
    },
    /// Reading a session failed.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// Registration failed.
    #[error(transparent)]
    Register(#[from] RegisterError),
    /// The refined rig could not be written (or is not valid).
    #[error(transparent)]
    Calib(#[from] CalibError),
}

impl Classify for RigRefineError {
    fn class(&self) -> ErrorClass {
        match self {
            RigRefineError::Session(e) => e.class(),
            RigRefineError::Register(e) => e.class(),
            RigRefineError::Calib(e) => e.class(),
            RigRefineError::Refused { .. } => ErrorClass::Runtime,
            _ => ErrorClass::BadInput,
        }
    }
}

/// Compares a session's recorded rig with IN: same cameras in the same
/// order with the same image size, intrinsics, distortion and depth scale.
fn check_same_cameras(
    session_rig: &Rig,
    rig: &Rig,
    file: &str,
    rig_file: &str,
) -> Result<(), RigRefineError> {
    let mismatch = |field: String, found: String, expected: String| RigRefineError::RigMismatch {
        file: file.to_string(),
        field,
        found,
        expected,
        rig_file: rig_file.to_string(),
    };
    if session_rig.cameras.len() != rig.cameras.len() {
        return Err(mismatch(
            "rig.cameras".into(),
            format!("{} camera(s)", session_rig.cameras.len()),
            format!("{} camera(s)", rig.cameras.len()),
        ));
    }
    for (k, (s, r)) in session_rig.cameras.iter().zip(&rig.cameras).enumerate() {
        let fields: [(&str, f64, f64); 7] = [
            ("width", f64::from(s.width), f64::from(r.width)),
            ("height", f64::from(s.height), f64::from(r.height)),
            ("fx", s.fx, r.fx),
            ("fy", s.fy, r.fy),
            ("cx", s.cx, r.cx),
            ("cy", s.cy, r.cy),
            ("depth_scale", s.depth_scale, r.depth_scale),
        ];
        if s.id != r.id {
            return Err(mismatch(
                format!("rig.cameras[{k}].id"),
                s.id.to_string(),
                r.id.to_string(),
            ));
        }
        for (name, found, expected) in fields {
            if found != expected {
                return Err(mismatch(
                    format!("rig.cameras[{k}].{name}"),
                    found.to_string(),
                    expected.to_string(),
                ));
            }
        }
        if s.distortion != r.distortion {
            return Err(mismatch(
                format!("rig.cameras[{k}].distortion"),
                format!("{:?}", s.distortion),
                format!("{:?}", r.distortion),
            ));
        }
    }
    Ok(())
}

/// `count` shot indices evenly spaced over `total` shots (all if fewer).
fn pick_shots(total: usize, count: usize) -> Vec<usize> {
    if total <= count {
        return (0..total).collect();
    }
    (0..count).map(|i| i * total / count).collect()
}

/// What processing found for one camera over all shots.
#[derive(Debug, Clone, Default)]
struct Gathered {
    frames: usize,
    points: usize,
    views: usize,
    /// Σ over views of the floor found: (height at origin, tilt) with IN's
    /// pose, and the number found.
    floors: Vec<crate::depth::floor::Plane>,
}

/// Refines `rig` (read from `rig_file`, named in messages) from the given
/// session folders (module docs), camera `fixed` (default the rig's first)
/// held still. Returns the report and the refined rig whether or not the
/// evidence sufficed (`report.accepted`); [`write_refined`] writes only an
/// accepted one. Errors: no session, an unreadable session, a session whose
/// rig describes other cameras, an unknown fixed camera.
pub fn refine_from_sessions(
    sessions: &[PathBuf],
    rig: &Rig,
    rig_file: &str,
    fixed: Option<u16>,
    options: &RefineOptions,
) -> Result<RefineOutput, RigRefineError> {
    if sessions.is_empty() {
        return Err(RigRefineError::NoSessions);
    }
    if options.shots_per_session == 0 {
        return Err(RigRefineError::NoShots);
    }
    let fixed = match fixed {
        Some(f) => f,
        None => rig.cameras.first().map_or(0, |c| c.id),
    };
    if rig.camera(fixed).is_none() {
        return Err(RigRefineError::UnknownFixed {
            camera: fixed,
            available: rig.camera_ids(),
        });
    }
    let poses = rig
        .cameras
        .iter()
        .map(Camera::camera_to_world)
        .collect::<Result<Vec<RigidTransform>, CalibError>>()?;
    let opened = sessions
        .iter()
        .map(|dir| {
            let session = Session::open(dir)?;
            let file = dir.join("session.json").display().to_string();
            check_same_cameras(&session.manifest().rig, rig, &file, rig_file)?;
            Ok(session)
        })
        .collect::<Result<Vec<Session>, RigRefineError>>()?;

    let mut gathered = vec![Gathered::default(); rig.cameras.len()];
    let mut views_per_shot: Vec<Vec<View>> = Vec::new();
    for session in &opened {
        for shot in pick_shots(session.shot_count(), options.shots_per_session) {
            let processed = rig
                .cameras
                .par_iter()
                .zip(&poses)
                .map(|(camera, pose)| {
                    if session.frame_entry(shot, camera.id).is_none() {
                        return Ok(None);
                    }
                    let image = session.frame(shot, camera.id)?;
                    let view =
                        process_view(&image, camera, &rig.volume, &rig.floor, &options.process)
                            .map_err(RegisterError::from)?;
                    Ok(Some((
                        View {
                            camera: camera.id,
                            camera_to_world: *pose,
                            points_world: view.points_world,
                            noise: Some(DepthNoise::of_camera(camera)),
                        },
                        view.floor,
                    )))
                })
                .collect::<Result<Vec<_>, RigRefineError>>()?;
            let mut views = Vec::new();
            for (k, p) in processed.into_iter().enumerate() {
                let Some((view, floor)) = p else { continue };
                let g = &mut gathered[k];
                g.frames += 1;
                g.points += view.points_world.len();
                if let Some(f) = floor {
                    g.floors.push(f.plane);
                }
                // A view needs a few points to be a kd-tree target at all.
                if view.points_world.len() >= options.multiview.min_correspondences {
                    g.views += 1;
                    views.push(view);
                }
            }
            if views.len() >= 2 {
                views_per_shot.push(views);
            }
        }
    }
    let shots_used = views_per_shot.len();

    let mut refusals: Vec<String> = Vec::new();
    let joint = if views_per_shot
        .iter()
        .any(|v| v.iter().any(|w| w.camera == fixed))
    {
        Some(refine_rig(&views_per_shot, fixed, &options.multiview)?)
    } else {
        refusals.push(format!(
            "camera {fixed} (fixed): no usable view in any session; choose another --fixed or record a person in the booth"
        ));
        None
    };
    if let Some(j) = &joint
        && matches!(
            j.termination,
            Termination::Degenerate | Termination::TooFewCorrespondences
        )
    {
        refusals.push(format!(
            "the joint refinement ended {:?}: the views do not constrain the poses",
            j.termination
        ));
    }

    let mut refined = rig.clone();
    let mut cameras = Vec::with_capacity(rig.cameras.len());
    for (k, camera) in rig.cameras.iter().enumerate() {
        let g = &gathered[k];
        let evidence = joint
            .as_ref()
            .and_then(|j| j.cameras.iter().find(|c| c.camera == camera.id));
        let line = camera_line(camera.id, camera.id == fixed, g, evidence, options);
        refusals.extend(line.reasons.iter().cloned());
        if let Some(e) = evidence {
            refined.cameras[k].camera_to_world = e.camera_to_world.to_rows();
        }
        cameras.push(line);
    }
    let accepted = refusals.is_empty();
    let (iterations, termination, before, after, sigma) = match &joint {
        Some(j) => (
            j.iterations,
            j.termination,
            j.before,
            j.after,
            j.residual_sigma_m * 1000.0,
        ),
        None => {
            let empty = AlignmentStats {
                max_distance_mm: 0.0,
                fitness: 0.0,
                inlier_rmse_mm: 0.0,
                correspondences: 0,
            };
            (0, Termination::TooFewCorrespondences, empty, empty, 0.0)
        }
    };
    Ok(RefineOutput {
        report: RefineReport {
            rig_file: rig_file.to_string(),
            sessions: sessions.iter().map(|s| s.display().to_string()).collect(),
            shots: shots_used,
            fixed_camera: fixed,
            accepted,
            refusals,
            iterations,
            termination,
            before,
            after,
            residual_sigma_mm: sigma,
            cameras,
        },
        rig: refined,
    })
}

/// The weakest direction of a 6×6 information block about the camera
/// centre, rotations scaled by `lever` (m): (eigenvalue / inliers, text).
fn conditioning(info: &[[f64; 6]; 6], inliers: usize, lever: f64) -> (f64, String) {
    let mut m = nalgebra::Matrix6::<f64>::zeros();
    for i in 0..6 {
        for j in 0..6 {
            let si = if i < 3 { 1.0 / lever } else { 1.0 };
            let sj = if j < 3 { 1.0 / lever } else { 1.0 };
            m[(i, j)] = info[i][j] * si * sj;
        }
    }
    if inliers == 0 || m.iter().any(|v| !v.is_finite()) {
        return (0.0, "no correspondences".into());
    }
    let eig = nalgebra::SymmetricEigen::new(m);
    let mut k = 0;
    for i in 1..6 {
        if eig.eigenvalues[i] < eig.eigenvalues[k] {
            k = i;
        }
    }
    let v = eig.eigenvectors.column(k);
    let rot = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let (kind, a, b, c) = if rot >= 0.5_f64.sqrt() {
        ("rotation about", v[0], v[1], v[2])
    } else {
        ("translation along", v[3], v[4], v[5])
    };
    let len = (a * a + b * b + c * c).sqrt().max(1e-300);
    (
        eig.eigenvalues[k].max(0.0) / inliers as f64,
        format!("{kind} ({:.2}, {:.2}, {:.2})", a / len, b / len, c / len),
    )
}

/// Largest eigenvalue's square root of a symmetric 3×3 block of `cov`
/// starting at `at` (0: rotation, 3: translation).
fn worst_sigma(cov: &[[f64; 6]; 6], at: usize) -> f64 {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = cov[at + i][at + j];
        }
    }
    nalgebra::SymmetricEigen::new(m)
        .eigenvalues
        .max()
        .max(0.0)
        .sqrt()
}

/// One camera's report line and its verdict against the thresholds.
fn camera_line(
    id: u16,
    fixed: bool,
    g: &Gathered,
    e: Option<&RigCameraEvidence>,
    options: &RefineOptions,
) -> CameraRefinement {
    let mut reasons = Vec::new();
    let who = if fixed {
        format!("camera {id} (fixed)")
    } else {
        format!("camera {id}")
    };
    if g.frames == 0 {
        reasons.push(format!(
            "{who}: no frame in any session: check that it is connected and streaming"
        ));
    } else if g.points < options.min_points {
        reasons.push(format!(
            "{who}: only {} points after processing (need {}): it sees almost nothing inside the booth volume (empty booth, blocked lens?); record a person standing in the booth",
            g.points, options.min_points
        ));
    }
    let (cond, weakest) = e.map_or((0.0, "no correspondences".to_string()), |e| {
        conditioning(&e.information_centre, e.inliers_after, options.lever_arm_m)
    });
    let (correction_mm, correction_deg) = e.map_or((0.0, 0.0), |e| {
        let centre = e.camera_to_world.translation;
        let before = e.correction.inverse().apply_point_f64(centre);
        (
            (centre - before).length() * 1000.0,
            e.correction.rotation_angle().to_degrees(),
        )
    });
    if let Some(e) = e
        && g.points >= options.min_points
    {
        if e.inliers_after < options.min_inliers
            || e.overlap_fraction < options.min_overlap_fraction
        {
            reasons.push(format!(
                "{who}: too little overlap with the other cameras: {} inlier correspondences (need {}), {:.1} % of its points (need {:.1} %)",
                e.inliers_after,
                options.min_inliers,
                100.0 * e.overlap_fraction,
                100.0 * options.min_overlap_fraction
            ));
        } else if cond < options.min_conditioning {
            reasons.push(format!(
                "{who}: what it sees does not fix its pose: conditioning {cond:.4} (need {}) in the weakest direction, {weakest} (a plane or a small object); record a person standing in the booth",
                options.min_conditioning
            ));
        }
        if !fixed
            && (correction_deg > options.max_correction_deg
                || correction_mm > options.max_correction_mm)
        {
            reasons.push(format!(
                "{who}: correction {correction_deg:.2}° / {correction_mm:.1} mm is implausibly large (limits {}°, {} mm): the camera was moved or the rig file belongs to another booth; calibrate it afresh",
                options.max_correction_deg, options.max_correction_mm
            ));
        }
    }
    let sigma = e.and_then(|e| e.covariance_centre.as_ref());
    let (floor_height_mm, floor_tilt_deg) = match (e, g.floors.is_empty()) {
        (Some(e), false) => {
            let (mut h, mut t) = (0.0, 0.0);
            for p in &g.floors {
                let (height, tilt) = moved_plane(p, &e.correction);
                h += height;
                t += tilt;
            }
            let n = g.floors.len() as f64;
            (Some(h / n * 1000.0), Some(t / n))
        }
        _ => (None, None),
    };
    CameraRefinement {
        camera: id,
        verdict: if !reasons.is_empty() {
            Verdict::Refused
        } else if fixed {
            Verdict::Fixed
        } else {
            Verdict::Refined
        },
        reasons,
        shots: g.views,
        points: g.points,
        correction_mm,
        correction_deg,
        overlap_fraction: e.map_or(0.0, |e| e.overlap_fraction),
        inliers_before: e.map_or(0, |e| e.inliers_before),
        inliers_after: e.map_or(0, |e| e.inliers_after),
        residual_before_mm: e.map_or(0.0, |e| e.rmse_before_m * 1000.0),
        residual_after_mm: e.map_or(0.0, |e| e.rmse_after_m * 1000.0),
        conditioning: cond,
        weakest_direction: weakest,
        sigma_mm: sigma.map(|c| worst_sigma(c, 3) * 1000.0),
        sigma_deg: sigma.map(|c| worst_sigma(c, 0).to_degrees()),
        floor_height_mm,
        floor_tilt_deg,
        camera_to_world: e.map_or([[0.0; 4]; 4], |e| e.camera_to_world.to_rows()),
    }
}

/// A world plane (found under the recorded pose) moved by the correction
/// `delta` (applied on the left in world): (height at the origin m, tilt deg).
fn moved_plane(p: &crate::depth::floor::Plane, delta: &RigidTransform) -> (f64, f64) {
    let normal = delta.rotation * p.normal;
    let offset = p.offset + normal.dot(delta.translation);
    let plane = crate::depth::floor::Plane { normal, offset };
    (plane.height_at_origin(), plane.tilt_deg())
}

/// Writes the refined rig of an accepted refinement to `out` atomically
/// (validated first, [`Rig::to_json_pretty`] + `io::atomic::write_atomic`).
/// A refused one is [`RigRefineError::Refused`] with every reason, and
/// nothing is written.
pub fn write_refined(output: &RefineOutput, out: &Path) -> Result<(), RigRefineError> {
    if !output.report.accepted {
        return Err(RigRefineError::Refused {
            reasons: output.report.refusals.clone(),
        });
    }
    let problems = output.rig.validate();
    if !problems.is_empty() {
        return Err(CalibError::Invalid {
            source_name: out.display().to_string(),
            problems,
        }
        .into());
    }
    let text = output.rig.to_json_pretty()?;
    crate::io::atomic::write_atomic(out, text.as_bytes()).map_err(|source| {
        RigRefineError::Calib(CalibError::Io {
            path: out.to_path_buf(),
            source,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shots_are_evenly_spaced() {
        assert_eq!(pick_shots(10, 3), vec![0, 3, 6]);
        assert_eq!(pick_shots(2, 5), vec![0, 1]);
        assert_eq!(pick_shots(7, 1), vec![0]);
    }

    /// A plane's information (normal along y: only y translation and tilts
    /// about x, z constrained) has a zero weakest direction along the plane.
    #[test]
    fn a_plane_is_badly_conditioned_and_named() {
        let mut info = [[0.0; 6]; 6];
        // Points of the plane y = 0 around the centre, normal +y: J = [x × n, n].
        let mut n_pts = 0;
        for i in -5..=5 {
            for j in -5..=5 {
                let x = [f64::from(i) * 0.05, 0.0, f64::from(j) * 0.05];
                let n = [0.0, 1.0, 0.0];
                let c = [
                    x[1] * n[2] - x[2] * n[1],
                    x[2] * n[0] - x[0] * n[2],
                    x[0] * n[1] - x[1] * n[0],
                ];
                let jac = [c[0], c[1], c[2], n[0], n[1], n[2]];
                for a in 0..6 {
                    for b in 0..6 {
                        info[a][b] += jac[a] * jac[b];
                    }
                }
                n_pts += 1;
            }
        }
        let (cond, text) = conditioning(&info, n_pts, 1.0);
        assert!(cond < 1e-12, "{cond}");
        assert!(
            text.starts_with("translation along") || text.starts_with("rotation about (0.00, 1.00"),
            "{text}"
        );
        // Six orthogonal unit directions each seen once per point: well conditioned.
        let mut full = [[0.0; 6]; 6];
        for (k, row) in full.iter_mut().enumerate() {
            row[k] = 10.0;
        }
        assert!((conditioning(&full, 10, 1.0).0 - 1.0).abs() < 1e-12);
    }

    /// A plane y = 0.01 moved up by 5 mm is at 15 mm; tilted by 2° about z
    /// it tilts by 2°.
    #[test]
    fn moved_plane_height_and_tilt() {
        let p = crate::depth::floor::Plane {
            normal: glam::DVec3::Y,
            offset: 0.01,
        };
        let (h, t) = moved_plane(
            &p,
            &RigidTransform::new(glam::DMat3::IDENTITY, glam::DVec3::new(0.3, 0.005, 0.0)),
        );
        assert!((h - 0.015).abs() < 1e-12 && t.abs() < 1e-9, "{h} {t}");
        let (_, t) = moved_plane(
            &p,
            &RigidTransform::from_axis_angle(glam::DVec3::Z, 2f64.to_radians(), glam::DVec3::ZERO),
        );
        assert!((t - 2.0).abs() < 1e-9, "{t}");
    }
}
