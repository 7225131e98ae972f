//! [`refine_views`]: one shot's views refined together, camera `fixed`
//! held still, and its result: per-view corrections (applied on the left
//! in world), corrected `camera_to_world` poses, per-camera reports (mm,
//! degrees), the merged cloud and the agreement before and after. The
//! refined poses are kept only when they lower the inlier RMSE by
//! [`MultiviewOptions::min_rmse_gain`].

use super::prepare::prepare_views;
use super::problem::build_problem;
use super::solve::{JointOutcome, Shot, solve_joint};
use super::{AlignmentStats, MultiviewOptions, View};
use crate::geom::{PointCloud, RigidTransform};
use crate::register::RegisterError;
use crate::register::icp::Termination;
use serde::{Deserialize, Serialize};

/// What the refinement did to one camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraReport {
    /// Camera id.
    pub camera: u16,
    /// Whether this is the fixed (gauge) camera.
    pub fixed: bool,
    /// Points of the view.
    pub points: usize,
    /// How far the correction moved the camera centre (mm).
    pub correction_mm: f64,
    /// Rotation angle of the correction (degrees).
    pub correction_deg: f64,
    /// Fraction of the view's sampled points that have an inlier
    /// correspondence in at least one other view (final poses, last stage's
    /// distance).
    pub overlap_fraction: f64,
    /// RMS distance of this view's inlier correspondences to all other views
    /// (mm, final poses).
    pub inlier_rmse_mm: f64,
    /// The corrected `camera_to_world` (row-major, m).
    pub camera_to_world: [[f64; 4]; 4],
}

/// The outcome of [`refine_views`].
#[derive(Debug, Clone, PartialEq)]
pub struct MultiviewResult {
    /// Per view (input order): the correction Δ applied on the left in world.
    pub corrections: Vec<RigidTransform>,
    /// Per view: the corrected `camera_to_world` = Δ ∘ input pose.
    pub camera_to_world: Vec<RigidTransform>,
    /// Per view report.
    pub cameras: Vec<CameraReport>,
    /// Every view's points moved by its correction (normals rotated),
    /// camera ids set to the view's camera.
    pub merged: PointCloud,
    /// Gauss-Newton iterations over all stages.
    pub iterations: usize,
    /// Why it stopped (as pairwise ICP).
    pub termination: Termination,
    /// Agreement of the input poses.
    pub before: AlignmentStats,
    /// Agreement of the corrected poses (of the input poses when they were
    /// kept).
    pub after: AlignmentStats,
    /// The refinement did not lower the RMSE by
    /// [`MultiviewOptions::min_rmse_gain`]: the input poses were kept (every
    /// correction the identity). `refined_rmse_mm` is what it reached.
    pub kept_input: bool,
    /// Inlier RMSE the refined poses reached (mm), applied or not.
    pub refined_rmse_mm: f64,
}

/// Refines the views' poses jointly with camera `fixed` held still (module
/// docs). Errors: no views, a view without normals or points, duplicate
/// cameras, an unknown fixed camera, or invalid options. Non-overlapping or
/// degenerate configurations come back as a [`Termination`].
pub fn refine_views(
    views: &[View],
    fixed: u16,
    options: &MultiviewOptions,
) -> Result<MultiviewResult, RegisterError> {
    options.validate()?;
    let ids: Vec<u16> = views.iter().map(|v| v.camera).collect();
    for (k, id) in ids.iter().enumerate() {
        if ids[..k].contains(id) {
            return Err(RegisterError::DuplicateCamera { camera: *id });
        }
    }
    let Some(fixed_index) = ids.iter().position(|&c| c == fixed) else {
        return Err(RegisterError::UnknownFixedCamera {
            camera: fixed,
            available: ids,
        });
    };
    let input = views;
    let prepared = prepare_views(views, options);
    let views: &[View] = &prepared;
    let problem = build_problem(views, options)?;
    let n = views.len();
    let min = options.min_correspondences;
    let last_stage = options.stages[options.stages.len() - 1];
    let final_distance = last_stage.max_correspondence_distance;
    let identity = vec![RigidTransform::IDENTITY; n];
    let before = problem.stats(
        &problem.pair_equations(&identity, final_distance, &last_stage.kernel),
        final_distance,
        min,
    );
    let shots = [Shot {
        problem,
        cameras: (0..n).collect(),
    }];
    let JointOutcome {
        deltas,
        iterations,
        termination,
    } = solve_joint(&shots, n, fixed_index, options);
    let [Shot { problem, .. }] = shots;
    let mut final_eqs = problem.pair_equations(&deltas, final_distance, &last_stage.kernel);
    let mut after = problem.stats(&final_eqs, final_distance, min);
    let refined_rmse_mm = after.inlier_rmse_mm;
    // Keep the input poses unless the refinement measurably improved the
    // agreement (the refinement is biased on sparse, noisy overlap strips).
    let gained = after.inlier_rmse_mm <= (1.0 - options.min_rmse_gain) * before.inlier_rmse_mm;
    let kept_input = options.min_rmse_gain > 0.0 && !gained;
    let deltas = if kept_input {
        final_eqs = problem.pair_equations(&identity, final_distance, &last_stage.kernel);
        after = before;
        identity.clone()
    } else {
        deltas
    };
    let camera_to_world: Vec<RigidTransform> = views
        .iter()
        .zip(&deltas)
        .map(|(v, d)| d.compose(&v.camera_to_world))
        .collect();
    let cameras = (0..n)
        .map(|a| {
            let (inl, sum) = (0..n)
                .filter(|&b| b != a)
                .map(|b| &final_eqs[a * n + b])
                .fold((0usize, 0.0), |(i, s), e| {
                    (i + e.inliers, s + e.sum_dist_sq)
                });
            let centre = views[a].camera_to_world.translation;
            CameraReport {
                camera: views[a].camera,
                fixed: a == fixed_index,
                points: views[a].points_world.len(),
                correction_mm: (deltas[a].apply_point_f64(centre) - centre).length() * 1000.0,
                correction_deg: deltas[a].rotation_angle().to_degrees(),
                overlap_fraction: problem.overlap(a, &deltas, final_distance),
                inlier_rmse_mm: if inl == 0 {
                    0.0
                } else {
                    (sum / inl as f64).sqrt() * 1000.0
                },
                camera_to_world: camera_to_world[a].to_rows(),
            }
        })
        .collect();
    let mut merged = PointCloud::default();
    for (v, d) in input.iter().zip(&deltas) {
        let mut cloud = v.points_world.clone();
        cloud.transform(d);
        cloud.camera_ids = Some(vec![v.camera; cloud.len()]);
        merged.append(&cloud);
    }
    Ok(MultiviewResult {
        corrections: deltas,
        camera_to_world,
        cameras,
        merged,
        iterations,
        termination,
        before,
        after,
        kept_input,
        refined_rmse_mm,
    })
}
