//! The merge of one shot: every camera's depth image processed into a
//! world-frame view (m), the views refined together ([`refine_views`]),
//! on a rig calibrated by the target the pin rule applied
//! ([`crate::register::pinned`]), and the merged cloud, report and corrected
//! rig returned. The session entry points read a recorded shot's frames;
//! [`merge_session_available`] merges the cameras present when some have no
//! usable frame, holding the first present camera still if the fixed one is
//! missing.

use super::{AlignmentStats, CameraReport, MultiviewOptions, MultiviewResult, View, refine_views};
use crate::calib::Rig;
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
        .map(|(camera, image)| {
            let pose = camera.camera_to_world()?;
            let view = process_view(image, camera, &rig.volume, &rig.floor, process)?;
            Ok(View {
                camera: camera.id,
                camera_to_world: pose,
                points_world: view.points_world,
                noise: Some(DepthNoise::of_camera(camera)),
            })
        })
        .collect::<Result<Vec<View>, RegisterError>>()?;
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
    let mut result = refine_views(&views, fixed, &refine_options)?;
    let pinned = pin_to_target(rig, &views, &mut result, fixed, &options.pin);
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
    /// Why its frame was not used (no frame in the shot, or the reader's
    /// error naming the file).
    pub reason: String,
}

/// What [`merge_session_available`] merged and what it left out.
#[derive(Debug, Clone, PartialEq)]
pub struct PartialMerge {
    /// The merge of the cameras present; its `rig` holds those cameras only.
    pub output: MergeOutput,
    /// Cameras of the rig without a usable frame in the shot, in rig order.
    pub missing: Vec<MissingView>,
    /// The fixed camera asked for, when it was missing and
    /// `output.report.fixed_camera` (the first present camera) replaced it.
    pub fixed_replaced: Option<u16>,
}

/// [`merge_session`] that tolerates cameras without a usable frame in the
/// shot (none recorded, or the file unreadable/corrupt): the cameras present
/// are merged, and when `fixed` is among the missing, the first present
/// camera (rig order) is held still instead. A full shot gives exactly what
/// [`merge_session`] gives. Errors when no camera has a usable frame (the
/// first camera's read error) or as [`merge_shot`].
pub fn merge_session_available(
    session: &Session,
    shot: usize,
    process: &ProcessOptions,
    options: &MultiviewOptions,
    fixed: u16,
) -> Result<PartialMerge, RegisterError> {
    let rig = &session.manifest().rig;
    let mut present = rig.clone();
    present.cameras.clear();
    let mut images = Vec::new();
    let mut missing = Vec::new();
    let mut first_error = None;
    for camera in &rig.cameras {
        match session.frame(shot, camera.id) {
            Ok(image) => {
                present.cameras.push(camera.clone());
                images.push(image);
            }
            Err(e) => {
                missing.push(MissingView {
                    camera: camera.id,
                    reason: e.to_string(),
                });
                first_error.get_or_insert(e);
            }
        }
    }
    let Some(first) = present.cameras.first().map(|c| c.id) else {
        return Err(match first_error {
            Some(e) => e.into(),
            None => RegisterError::ImageCount {
                images: 0,
                cameras: 0,
            },
        });
    };
    // An id the rig does not know stays an error (merge_shot names it).
    let replaced =
        rig.cameras.iter().any(|c| c.id == fixed) && !present.cameras.iter().any(|c| c.id == fixed);
    let used_fixed = if replaced { first } else { fixed };
    let output = merge_shot(&present, &images, process, options, used_fixed)?;
    Ok(PartialMerge {
        output,
        missing,
        fixed_replaced: replaced.then_some(fixed),
    })
}
