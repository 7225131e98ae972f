//! [`refine_rig`]: a rig's extrinsics refined from several shots at once
//! (one correction per camera shared by all its views, pairs formed within
//! a shot, one joint system per iteration), with each camera's evidence:
//! inliers and RMSE before and after, its information matrix and its
//! marginal covariance, both in camera-centre coordinates (ω in rad about
//! the corrected centre, v in m, world frame).

use super::prepare::prepare_views;
use super::problem::{Sums, build_problem};
use super::solve::{JointOutcome, Shot, accumulate, free_slots, joint_stats, solve_joint};
use super::{AlignmentStats, MultiviewOptions, View};
use crate::geom::RigidTransform;
use crate::register::RegisterError;
use crate::register::icp::{NormalEquations, Termination};
use nalgebra::DMatrix;
use std::borrow::Cow;

/// One camera's evidence in a joint refinement of a rig over several shots
/// ([`refine_rig`]). Poses in metres and radians; the 6×6 matrices are in
/// the camera-centre coordinates (ωx ωy ωz in rad, vx vy vz in m): a small
/// correction rotates the camera by ω about its own (corrected) centre and
/// moves that centre by v, both in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RigCameraEvidence {
    /// Camera id.
    pub camera: u16,
    /// Whether this is the fixed (gauge) camera.
    pub fixed: bool,
    /// Shots in which the camera has a view.
    pub shots: usize,
    /// Points of all its views (after the refinement's preparation:
    /// neighbourhood normals, incidence filter).
    pub points: usize,
    /// The correction Δ applied on the left in world.
    pub correction: RigidTransform,
    /// The corrected `camera_to_world` = Δ ∘ input pose.
    pub camera_to_world: RigidTransform,
    /// Fraction of the camera's sampled points (over all its shots) with an
    /// inlier in another view of the same shot (final poses, last stage's
    /// distance).
    pub overlap_fraction: f64,
    /// Inlier correspondences of the ordered pairs the camera is in, either
    /// way, input poses (last stage's distance; every pair, also those below
    /// `min_correspondences`).
    pub inliers_before: usize,
    /// The same at the corrected poses.
    pub inliers_after: usize,
    /// RMS point-to-point distance of those inliers at the input poses (m).
    pub rmse_before_m: f64,
    /// The same at the corrected poses (m).
    pub rmse_after_m: f64,
    /// Σ w·JᵀJ of the contributing pairs the camera is in (final poses,
    /// last stage's kernel and distance): the camera's diagonal block of
    /// the joint system, the others held still. A direction of motion it
    /// does not constrain (a plane sliding in itself, a sphere turning
    /// about its centre) has a (near) zero eigenvalue.
    pub information_centre: [[f64; 6]; 6],
    /// Marginal covariance of the camera's pose (the joint system's inverse
    /// block, every other free camera marginalised), scaled by the
    /// residual variance `σ²` ([`RigRefinement::residual_sigma_m`]); `None`
    /// for the fixed camera or when the joint system is singular. A formal
    /// figure: neighbouring points' errors are correlated, so it is
    /// optimistic in absolute terms but shrinks as evidence is added.
    pub covariance_centre: Option<[[f64; 6]; 6]>,
}

/// The outcome of [`refine_rig`].
#[derive(Debug, Clone, PartialEq)]
pub struct RigRefinement {
    /// Per camera, in order of first appearance over the shots.
    pub cameras: Vec<RigCameraEvidence>,
    /// Gauss-Newton iterations over all stages.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Agreement of the input poses, over every shot's pairs.
    pub before: AlignmentStats,
    /// Agreement of the corrected poses.
    pub after: AlignmentStats,
    /// √(Σ d² / (m − 6(N−1))) over the m inlier correspondences of the
    /// final contributing pairs (point-to-point distances d, m): the
    /// residual scale of the covariances.
    pub residual_sigma_m: f64,
}

/// `[[I, 0], [[c]×, I]]`: maps camera-centre coordinates (ω, v) of a small
/// left update to the world-origin ones (ω, t = v + c × ω).
fn centre_to_origin(c: glam::DVec3) -> nalgebra::Matrix6<f64> {
    let mut t = nalgebra::Matrix6::<f64>::identity();
    let cross = [[0.0, -c.z, c.y], [c.z, 0.0, -c.x], [-c.y, c.x, 0.0]];
    for i in 0..3 {
        for j in 0..3 {
            t[(3 + i, j)] = cross[i][j];
        }
    }
    t
}

fn to_array6(m: &nalgebra::Matrix6<f64>) -> [[f64; 6]; 6] {
    let mut out = [[0.0; 6]; 6];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    out
}

/// Refines a rig's extrinsics from several shots at once: the cameras do
/// not move between shots (the person does), so each camera has one
/// correction shared by all its views, and every shot's view pairs add
/// their normal equations to one joint 6(N−1) system per iteration (N:
/// cameras over all shots; camera `fixed` held still). A camera may be
/// missing from some shots; pairs are only formed within a shot. Same
/// schedule, kernels, pruning and convergence as
/// [`refine_views`](super::refine_views), which is
/// the one-shot case.
///
/// Errors: no shot, an empty shot, duplicate cameras within a shot, a
/// camera whose `camera_to_world` differs between shots, an unknown fixed
/// camera, a view without points or normals, or invalid options. A
/// non-overlapping or degenerate configuration comes back as a
/// [`Termination`] and in the per-camera evidence.
pub fn refine_rig(
    views_per_shot: &[Vec<View>],
    fixed: u16,
    options: &MultiviewOptions,
) -> Result<RigRefinement, RegisterError> {
    options.validate()?;
    let mut ids: Vec<u16> = Vec::new();
    let mut poses: Vec<RigidTransform> = Vec::new();
    for (shot, views) in views_per_shot.iter().enumerate() {
        if views.is_empty() {
            return Err(RegisterError::EmptyCloud {
                cloud: format!("shot {shot} (no view)"),
            });
        }
        for (k, v) in views.iter().enumerate() {
            if views[..k].iter().any(|w| w.camera == v.camera) {
                return Err(RegisterError::DuplicateCamera { camera: v.camera });
            }
            match ids.iter().position(|&c| c == v.camera) {
                Some(c) => {
                    let (a, b) = (poses[c].to_rows(), v.camera_to_world.to_rows());
                    let differs = a
                        .iter()
                        .flatten()
                        .zip(b.iter().flatten())
                        .any(|(x, y)| (x - y).abs() > 1e-12);
                    if differs {
                        return Err(RegisterError::InconsistentPose {
                            camera: v.camera,
                            shot,
                        });
                    }
                }
                None => {
                    ids.push(v.camera);
                    poses.push(v.camera_to_world);
                }
            }
        }
    }
    let Some(fixed_index) = ids.iter().position(|&c| c == fixed) else {
        return Err(RegisterError::UnknownFixedCamera {
            camera: fixed,
            available: ids,
        });
    };
    let prepared: Vec<Cow<'_, [View]>> = views_per_shot
        .iter()
        .map(|v| prepare_views(v, options))
        .collect();
    let shots = prepared
        .iter()
        .map(|views| {
            Ok(Shot {
                problem: build_problem(views, options)?,
                cameras: views
                    .iter()
                    .map(|v| ids.iter().position(|&c| c == v.camera).unwrap_or(0))
                    .collect(),
            })
        })
        .collect::<Result<Vec<_>, RegisterError>>()?;
    let n = ids.len();
    let min = options.min_correspondences;
    let last_stage = options.stages[options.stages.len() - 1];
    let final_distance = last_stage.max_correspondence_distance;
    let equations_at = |deltas: &[RigidTransform]| -> Vec<Vec<NormalEquations>> {
        shots
            .iter()
            .map(|s| s.equations(deltas, final_distance, &last_stage.kernel))
            .collect()
    };
    let identity = vec![RigidTransform::IDENTITY; n];
    let before_eqs = equations_at(&identity);
    let before = joint_stats(&shots, &before_eqs, final_distance, min);
    let JointOutcome {
        deltas,
        iterations,
        termination,
    } = solve_joint(&shots, n, fixed_index, options);
    let final_eqs = equations_at(&deltas);
    let after = joint_stats(&shots, &final_eqs, final_distance, min);

    // The joint system at the final poses, for the covariances.
    let slot = free_slots(n, fixed_index);
    let dim = 6 * (n - 1);
    let mut h = DMatrix::<f64>::zeros(dim, dim);
    let mut g = vec![0.0; dim];
    let mut constrained = vec![false; n];
    for (shot, e) in shots.iter().zip(&final_eqs) {
        accumulate(
            e,
            &shot.cameras,
            &slot,
            min,
            &mut h,
            &mut g,
            &mut constrained,
        );
    }
    let dof = (after.correspondences as f64 - dim as f64).max(1.0);
    let sigma_sq = if after.correspondences == 0 {
        0.0
    } else {
        (after.inlier_rmse_mm / 1000.0).powi(2) * after.correspondences as f64 / dof
    };
    let inverse = if dim > 0 && constrained.iter().all(|&c| c) {
        h.clone().cholesky().map(|c| c.inverse())
    } else {
        None
    };

    // Per camera: pair sums either way, information and covariance blocks.
    let mut cameras = Vec::with_capacity(n);
    for c in 0..n {
        let mut shots_in = 0;
        let mut points = 0;
        let mut sampled_weight = 0.0;
        let mut overlap_sum = 0.0;
        let mut before_sums = Sums::default();
        let mut after_sums = Sums::default();
        let mut info = nalgebra::Matrix6::<f64>::zeros();
        for ((shot, be), fe) in shots.iter().zip(&before_eqs).zip(&final_eqs) {
            let m = shot.cameras.len();
            let Some(local) = shot.cameras.iter().position(|&k| k == c) else {
                continue;
            };
            shots_in += 1;
            let len = shot.problem.views[local].points_world.len();
            points += len;
            let weight = len.div_ceil(shot.problem.strides[local]) as f64;
            overlap_sum += weight
                * shot
                    .problem
                    .overlap(local, &shot.local(&deltas), final_distance);
            sampled_weight += weight;
            for other in (0..m).filter(|&o| o != local) {
                for ab in [local * m + other, other * m + local] {
                    for (sums, e) in [(&mut before_sums, &be[ab]), (&mut after_sums, &fe[ab])] {
                        sums.inliers += e.inliers;
                        sums.sum_dist_sq += e.sum_dist_sq;
                    }
                    let e = &fe[ab];
                    if e.inliers >= min {
                        for i in 0..6 {
                            for j in 0..6 {
                                info[(i, j)] += e.jtj[i][j];
                            }
                        }
                    }
                }
            }
        }
        let correction = deltas[c];
        let camera_to_world = correction.compose(&poses[c]);
        let t = centre_to_origin(camera_to_world.translation);
        let info_centre = t.transpose() * info * t;
        let covariance_centre = match (slot[c], &inverse) {
            (Some(s), Some(inv)) => {
                let block: nalgebra::Matrix6<f64> =
                    inv.fixed_view::<6, 6>(6 * s, 6 * s).into_owned() * sigma_sq;
                let t_inv = centre_to_origin(-camera_to_world.translation);
                Some(to_array6(&(t_inv * block * t_inv.transpose())))
            }
            _ => None,
        };
        let rmse = |s: &Sums| {
            if s.inliers == 0 {
                0.0
            } else {
                (s.sum_dist_sq / s.inliers as f64).sqrt()
            }
        };
        cameras.push(RigCameraEvidence {
            camera: ids[c],
            fixed: c == fixed_index,
            shots: shots_in,
            points,
            correction,
            camera_to_world,
            overlap_fraction: if sampled_weight > 0.0 {
                overlap_sum / sampled_weight
            } else {
                0.0
            },
            inliers_before: before_sums.inliers,
            inliers_after: after_sums.inliers,
            rmse_before_m: rmse(&before_sums),
            rmse_after_m: rmse(&after_sums),
            information_centre: to_array6(&info_centre),
            covariance_centre,
        });
    }
    Ok(RigRefinement {
        cameras,
        iterations,
        termination,
        before,
        after,
        residual_sigma_m: sigma_sq.sqrt(),
    })
}
