//! The merge of one shot: every camera's depth image processed into a
//! world-frame view (m), the views refined together ([`refine_views`]),
//! on a rig calibrated by the target the pin rule applied
//! ([`crate::register::pinned`]), and the merged cloud, report and corrected
//! rig returned. The session entry points read a recorded shot's frames;
//! [`merge_session_available`] merges the cameras it can trust when some
//! have no usable frame or an implausible one ([`super::screen`]), holding
//! the first camera used still if the fixed one is left out.

use super::screen::{ScreenOptions, Unusable, ViewFigures, screen_views};
use super::{AlignmentStats, CameraReport, MultiviewOptions, MultiviewResult, View, refine_views};
use crate::calib::{Camera, Rig};
use crate::depth::{ProcessOptions, process_view};
use crate::geom::{PointCloud, RigidTransform};
use crate::io::depth_png::DepthImage;
use crate::io::session::Session;
use crate::register::RegisterError;
use crate::register::gicp::DepthNoise;
use crate::register::icp::Termination;
use crate::register::pinned::{PinOptions, PinReport, pin_corrections};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// The JSON report of a merge (what `scanbooth merge` prints/writes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MergeReport {
    /// The fixed (gauge) camera.
    pub fixed_camera: u16,
    /// Gauss-Newton iterations.
    pub iterations: usize,
    /// Why the refinement stopped.
    pub termination: Termination,
    /// Agreement of the recorded poses.
    pub before: AlignmentStats,
    /// Agreement of the corrected poses (of the recorded ones when kept).
    pub after: AlignmentStats,
    /// The refinement did not lower the views' RMSE by
    /// [`MultiviewOptions::min_rmse_gain`], so the recorded extrinsics were
    /// kept (every correction zero).
    #[serde(default)]
    pub kept_recorded: bool,
    /// Inlier RMSE the refined poses reached (mm), applied or not.
    #[serde(default)]
    pub refined_rmse_mm: f64,
    /// Per camera, in rig order.
    pub cameras: Vec<CameraReport>,
    /// Points of the merged cloud.
    pub merged_points: usize,
    /// The options used.
    pub options: MultiviewOptions,
    /// For a rig calibrated by the target: what the rule of
    /// [`crate::register::pinned`] kept and corrected (the `cameras` above then give
    /// the corrections applied, their overlap and RMSE the body
    /// refinement's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pinned: Option<PinReport>,
}

/// A merged shot: the cloud, the report and the rig with corrected poses.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeOutput {
    /// World-frame merged cloud (m) with normals and camera ids.
    pub cloud: PointCloud,
    /// The report.
    pub report: MergeReport,
    /// `rig` with every `camera_to_world` replaced by the corrected one.
    pub rig: Rig,
}

/// Processes every camera's depth image of one shot (`images` in rig order)
/// with [`process_view`] (in parallel) and merges the views with
/// [`refine_views`], camera `fixed` held still.
pub fn merge_shot(
    rig: &Rig,
    images: &[DepthImage],
    process: &ProcessOptions,
    options: &MultiviewOptions,
    fixed: u16,
) -> Result<MergeOutput, RegisterError> {
    if images.len() != rig.cameras.len() {
        return Err(RegisterError::ImageCount {
            images: images.len(),
            cameras: rig.cameras.len(),
        });
    }
    let views = rig
        .cameras
        .par_iter()
        .zip(images)
        .map(|(camera, image)| process_camera(rig, camera, image, process).map(|(view, _)| view))
        .collect::<Result<Vec<View>, RegisterError>>()?;
    merge_views(rig, &views, options, fixed)
}

/// One camera's depth image processed ([`process_view`]) into the world-frame
/// [`View`] the merge refines, with the points it kept on the body before
/// voxel downsampling (the screen's figure, [`super::screen`]).
fn process_camera(
    rig: &Rig,
    camera: &Camera,
    image: &DepthImage,
    process: &ProcessOptions,
) -> Result<(View, usize), RegisterError> {
    let pose = camera.camera_to_world()?;
    let view = process_view(image, camera, &rig.volume, &rig.floor, process)?;
    let kept = view.stats.before_voxel;
    Ok((
        View {
            camera: camera.id,
            camera_to_world: pose,
            points_world: view.points_world,
            noise: Some(DepthNoise::of_camera(camera)),
        },
        kept,
    ))
}

/// Refines processed `views` (in `rig`'s camera order) together with camera
/// `fixed` held still, applies the pin rule on a rig calibrated by the
/// target, and returns the merged cloud, report and corrected rig.
fn merge_views(
    rig: &Rig,
    views: &[View],
    options: &MultiviewOptions,
    fixed: u16,
) -> Result<MergeOutput, RegisterError> {
    // On a rig calibrated by the target the pin rule decides what to keep
    // (super::pinned): the refinement's own keep-the-input test
    // (`min_rmse_gain`, on the 1 cm inliers' RMSE) would hide a camera
    // knocked by degrees, whose overlap falls outside the gate.
    let pinned_views = rig
        .cameras
        .iter()
        .filter(|c| rig.target_calibrated_camera(c.id).is_some())
        .count();
    let refine_options = if pinned_views >= 2 {
        Cow::Owned(MultiviewOptions {
            min_rmse_gain: 0.0,
            ..options.clone()
        })
    } else {
        Cow::Borrowed(options)
    };
    let mut result = refine_views(views, fixed, &refine_options)?;
    let pinned = pin_to_target(rig, views, &mut result, fixed, &options.pin);
    let mut corrected = rig.clone();
    for (camera, pose) in corrected.cameras.iter_mut().zip(&result.camera_to_world) {
        camera.camera_to_world = pose.to_rows();
    }
    Ok(MergeOutput {
        report: MergeReport {
            fixed_camera: fixed,
            iterations: result.iterations,
            termination: result.termination,
            before: result.before,
            after: result.after,
            kept_recorded: result.kept_input,
            refined_rmse_mm: result.refined_rmse_mm,
            cameras: result.cameras,
            merged_points: result.merged.len(),
            options: options.clone(),
            pinned,
        },
        cloud: result.merged,
        rig: corrected,
    })
}

/// For a rig calibrated by the target, replaces the body refinement's
/// corrections in `result` by the rule's ([`crate::register::pinned`]): poses, per
/// camera corrections and the merged cloud. `None` (and `result`
/// untouched) when fewer than two views are still target-calibrated.
fn pin_to_target(
    rig: &Rig,
    views: &[View],
    result: &mut MultiviewResult,
    fixed: u16,
    options: &PinOptions,
) -> Option<PinReport> {
    let ids: Vec<u16> = views.iter().map(|v| v.camera).collect();
    let poses: Vec<RigidTransform> = views.iter().map(|v| v.camera_to_world).collect();
    let pinned: Vec<bool> = ids
        .iter()
        .map(|&id| rig.target_calibrated_camera(id).is_some())
        .collect();
    let overlap: Vec<f64> = result.cameras.iter().map(|c| c.overlap_fraction).collect();
    let fixed_index = ids.iter().position(|&c| c == fixed).unwrap_or(0);
    let (deltas, report) = pin_corrections(
        &ids,
        &poses,
        &result.corrections,
        &pinned,
        &overlap,
        fixed_index,
        options,
    )?;
    result.camera_to_world = poses
        .iter()
        .zip(&deltas)
        .map(|(p, d)| d.compose(p))
        .collect();
    for ((c, d), pose) in result.cameras.iter_mut().zip(&deltas).zip(&poses) {
        let centre = pose.translation;
        c.correction_mm = (d.apply_point_f64(centre) - centre).length() * 1000.0;
        c.correction_deg = d.rotation_angle().to_degrees();
        c.camera_to_world = d.compose(pose).to_rows();
    }
    let mut merged = PointCloud::default();
    for (v, d) in views.iter().zip(&deltas) {
        let mut cloud = v.points_world.clone();
        cloud.transform(d);
        cloud.camera_ids = Some(vec![v.camera; cloud.len()]);
        merged.append(&cloud);
    }
    result.merged = merged;
    result.corrections = deltas;
    Some(report)
}

/// [`merge_shot`] of shot `shot` of a recorded session, with the rig its
/// manifest recorded.
pub fn merge_session(
    session: &Session,
    shot: usize,
    process: &ProcessOptions,
    options: &MultiviewOptions,
    fixed: u16,
) -> Result<MergeOutput, RegisterError> {
    let rig = &session.manifest().rig;
    let images = rig
        .cameras
        .iter()
        .map(|c| session.frame(shot, c.id))
        .collect::<Result<Vec<_>, _>>()?;
    merge_shot(rig, &images, process, options, fixed)
}

/// A camera left out of a merge by [`merge_session_available`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissingView {
    /// Camera id.
    pub camera: u16,
    /// Why its frame was not used: no frame in the shot, the reader's or
    /// the processing's error naming the file, or the screen's cause and
    /// what to check ([`Unusable::explain`]).
    pub reason: String,
    /// Set when the frame was read but the screen found it implausible
    /// ([`super::screen`]); `None` for a frame that is absent or unreadable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unusable: Option<Unusable>,
}

/// What [`merge_session_available`] merged and what it left out.
#[derive(Debug, Clone, PartialEq)]
pub struct PartialMerge {
    /// The merge of the cameras used; its `rig` holds those cameras only.
    pub output: MergeOutput,
    /// Cameras of the rig left out, in rig order: without a usable frame in
    /// the shot, or screened out as implausible.
    pub missing: Vec<MissingView>,
    /// The fixed camera asked for, when it was left out and
    /// `output.report.fixed_camera` (the first camera used) replaced it.
    pub fixed_replaced: Option<u16>,
}

/// [`merge_session`] that tolerates bad cameras: a camera without a usable
/// frame in the shot (none recorded, the file unreadable or corrupt, its
/// processing failing) or whose view the screen finds implausible
/// ([`super::screen`], default [`ScreenOptions`]: a lens cap, a wrong
/// `depth_scale`, a camera turned away) is left out and the others are
/// merged; when `fixed` is among those left out, the first camera used (rig
/// order) is held still instead. A sound full shot gives exactly what
/// [`merge_session`] gives. Errors when fewer cameras than
/// [`ScreenOptions::cameras_needed`] remain
/// ([`RegisterError::TooFewCameras`], naming each camera left out and why;
/// the first read error when no frame could be read at all), or as
/// [`merge_shot`].
pub fn merge_session_available(
    session: &Session,
    shot: usize,
    process: &ProcessOptions,
    options: &MultiviewOptions,
    fixed: u16,
) -> Result<PartialMerge, RegisterError> {
    merge_session_screened(
        session,
        shot,
        process,
        options,
        &ScreenOptions::default(),
        fixed,
    )
}

/// [`merge_session_available`] with the screen's thresholds given.
pub fn merge_session_screened(
    session: &Session,
    shot: usize,
    process: &ProcessOptions,
    options: &MultiviewOptions,
    screen: &ScreenOptions,
    fixed: u16,
) -> Result<PartialMerge, RegisterError> {
    let rig = &session.manifest().rig;
    let mut missing = Vec::new();
    let mut read = Vec::new();
    let mut first_read_error = None;
    for camera in &rig.cameras {
        match session.frame(shot, camera.id) {
            Ok(image) => read.push((camera, image)),
            Err(e) => {
                missing.push(MissingView {
                    camera: camera.id,
                    reason: e.to_string(),
                    unusable: None,
                });
                first_read_error.get_or_insert(e);
            }
        }
    }
    if read.is_empty() {
        return Err(match first_read_error {
            Some(e) => e.into(),
            None => RegisterError::ImageCount {
                images: 0,
                cameras: 0,
            },
        });
    }
    // Every frame read is processed (in parallel); a camera whose processing
    // fails is left out like one without a frame.
    let processed: Vec<_> = read
        .par_iter()
        .map(|(camera, image)| {
            process_camera(rig, camera, image, process).map(|(view, kept)| {
                let figures = ViewFigures::of_image(camera.id, camera.depth_scale, image, kept);
                (view, figures)
            })
        })
        .collect();
    let mut processed_views = Vec::new();
    for ((camera, _), result) in read.iter().zip(processed) {
        match result {
            Ok((view, figures)) => processed_views.push((*camera, view, figures)),
            Err(e) => missing.push(MissingView {
                camera: camera.id,
                reason: e.to_string(),
                unusable: None,
            }),
        }
    }
    let figures: Vec<ViewFigures> = processed_views.iter().map(|(_, _, f)| *f).collect();
    let verdicts = screen_views(&figures, screen);
    let mut present = rig.clone();
    present.cameras.clear();
    let mut views = Vec::new();
    for ((camera, view, _), verdict) in processed_views.into_iter().zip(verdicts) {
        match verdict {
            None => {
                present.cameras.push(camera.clone());
                views.push(view);
            }
            Some(why) => missing.push(MissingView {
                camera: camera.id,
                reason: why.explain(),
                unusable: Some(why),
            }),
        }
    }
    let rank = |id: u16| rig.cameras.iter().position(|c| c.id == id);
    missing.sort_by_key(|m| rank(m.camera));
    let needed = screen.cameras_needed(rig.cameras.len());
    let too_few = || RegisterError::TooFewCameras {
        usable: views.len(),
        cameras: rig.cameras.len(),
        needed,
        left_out: missing
            .iter()
            .map(|m| format!("camera {}: {}", m.camera, m.reason))
            .collect::<Vec<_>>()
            .join("; "),
    };
    if views.len() < needed {
        return Err(too_few());
    }
    let Some(first) = present.cameras.first().map(|c| c.id) else {
        return Err(too_few());
    };
    // An id the rig does not know stays an error (merge_views names it).
    let replaced =
        rig.cameras.iter().any(|c| c.id == fixed) && !present.cameras.iter().any(|c| c.id == fixed);
    let used_fixed = if replaced { first } else { fixed };
    let output = merge_views(&present, &views, options, used_fixed)?;
    Ok(PartialMerge {
        output,
        missing,
        fixed_replaced: replaced.then_some(fixed),
    })
}
