//! Joint multi-view refinement of a rig's extrinsics (DESIGN.md §5, "Rigid
//! ICP", multi-view) and the merge of one shot.
//!
//! Input: N views, each a world-frame cloud (with normals) placed by its
//! calibrated `camera_to_world`. Unknowns: one correction Δ_c per camera but
//! the fixed one, applied on the left in world, so the corrected pose is
//! `Δ_c ∘ camera_to_world` and the corrected points `Δ_c·p`.
//!
//! Per iteration, for every ordered pair (a, b) of views, a's points (every
//! `stride`-th, at most `max_points_per_view`) are mapped into b's input frame
//! by `Δ_b⁻¹Δ_a`, matched to b's nearest point (kd-tree built once per view),
//! pruned by distance and normal angle, and give a point-to-plane residual
//! `r = n·(x − y)` in world (x = Δ_a·p, y = Δ_b·q, n = R_b·n_q). For left
//! updates ξ_a, ξ_b its Jacobian is `J = [x × n, n]` for ξ_a and exactly
//! `−J` for ξ_b (the residual is unchanged by a common motion). All pairs'
//! `Σ w JᵀJ` and `Σ w J r` are stacked into one 6(N−1) Gauss-Newton system
//! (the fixed camera's block removed), solved by Cholesky, and every Δ
//! updated at once: no sequential chaining, so no error accumulates around
//! the ring. Pairs with fewer than `min_correspondences` inliers do not
//! contribute (they do not overlap under the current estimate); a view that
//! has no contributing pair keeps its correction for that iteration.
//!
//! The pieces, one idea per file:
//! - `options`: [`MultiviewOptions`] (schedule, gates, normals, outlier
//!   tests, the keep-the-input rule) and the [`Objective`];
//! - `prepare`: one view's cloud as the refinement uses it (outliers left
//!   out, neighbourhood normals, denoised surface, grazing points dropped);
//! - `problem`: the prepared views' kd-trees, strides and covariances, the
//!   normal equations of every ordered pair and the agreement sums;
//! - `solve`: the coarse-to-fine Gauss-Newton iterations of the stacked
//!   6(N−1) system over one or several shots;
//! - `views`: [`refine_views`], one shot's views refined together;
//! - `rig`: [`refine_rig`], a rig's extrinsics from several shots, with the
//!   per-camera evidence (information, covariance);
//! - `screen`: which cameras of a shot are plausible enough to merge (a lens
//!   cap, a wrong `depth_scale`, a camera turned away are left out);
//! - `merge`: [`merge_shot`] and the session merges (also with cameras
//!   missing from the shot or screened out).

mod merge;
mod options;
mod prepare;
mod problem;
mod rig;
mod screen;
mod solve;
mod views;

pub use merge::{
    MergeOutput, MergeReport, MissingView, PartialMerge, merge_session, merge_session_available,
    merge_session_screened, merge_shot,
};
pub use options::{MultiviewOptions, Objective};
pub use prepare::refinement_cloud;
pub use rig::{RigCameraEvidence, RigRefinement, refine_rig};
pub use screen::{ScreenOptions, Unusable, ViewFigures, screen_views};
pub use views::{CameraReport, MultiviewResult, refine_views};

use super::gicp::DepthNoise;
use crate::geom::{PointCloud, RigidTransform};
use serde::{Deserialize, Serialize};

/// One camera's view: its points in world, as placed by `camera_to_world`.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Camera id (unique among the views).
    pub camera: u16,
    /// The calibrated pose the points were placed with.
    pub camera_to_world: RigidTransform,
    /// World-frame points (m) with unit normals (required).
    pub points_world: PointCloud,
    /// The camera's depth noise, for the plane-to-plane objective's
    /// per-point covariances (`None`: plane covariances alone).
    pub noise: Option<DepthNoise>,
}

/// How well the views agree: over all ordered pairs that overlap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlignmentStats {
    /// Distance the statistics were measured at (mm).
    pub max_distance_mm: f64,
    /// Inlier correspondences / sampled source points, over all ordered pairs.
    pub fitness: f64,
    /// RMS point-to-point distance of the inliers (mm).
    pub inlier_rmse_mm: f64,
    /// Inlier correspondences.
    pub correspondences: usize,
}
