//! The settings of the joint multi-view refinement ([`MultiviewOptions`]):
//! the coarse-to-fine schedule and its gates (distances in metres, angles in
//! degrees), the refinement's surface (neighbourhood normals, denoising,
//! quadric fits, outlier tests), the residual ([`Objective`]), the rule that
//! keeps the recorded poses unless the refinement measurably improves them,
//! and the pin rule of a rig calibrated by the target.

use crate::register::gicp::PlaneCovariance;
use crate::register::icp::{Stage, validate_common};
use crate::register::pinned::PinOptions;
use crate::register::{Kernel, RegisterError};
use serde::{Deserialize, Serialize};

/// The residual the joint refinement minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Point-to-plane distance (symmetric normal if `symmetric`).
    #[default]
    PointToPlane,
    /// Plane-to-plane with per-point covariances (generalized ICP,
    /// [`crate::register::gicp`]): plane + sensor noise.
    PlaneToPlane,
}

fn default_plane() -> PlaneCovariance {
    PlaneCovariance {
        tangent_m: 0.05,
        normal_m: 0.0005,
    }
}

/// Settings of [`refine_views`](super::refine_views).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MultiviewOptions {
    /// Coarse-to-fine schedule; before/after statistics are measured at the
    /// last stage's distance.
    pub stages: Vec<Stage>,
    /// Normal-angle limit of a correspondence (degrees, (0, 180]).
    pub max_normal_angle_deg: f64,
    /// Source points per view and pair at most (every `stride`-th point is
    /// used, stride = ⌈points / this⌉); ≥ 1.
    pub max_points_per_view: usize,
    /// Pairs with fewer inliers than this do not contribute (≥ 6).
    pub min_correspondences: usize,
    /// Relative change of the overall fitness ending a stage.
    pub relative_fitness: f64,
    /// Relative change of the overall inlier RMSE ending a stage.
    pub relative_rmse: f64,
    /// Largest per-camera update (rad) below which a stage ends …
    pub min_update_rad: f64,
    /// … together with this largest translation update (m).
    pub min_update_m: f64,
    /// Radius (m) of the neighbourhood whose principal axes give the
    /// normals the refinement uses (re-estimated per view in world, oriented
    /// like the input normals); 0 uses the input normals as they are. The
    /// grid normals of `depth::process_view` span one pixel, so depth noise
    /// tilts them and biases the point-to-plane minimum
    /// (docs/registration.md).
    #[serde(default)]
    pub normal_radius: f64,
    /// Points whose (refinement) normal is more than this angle from the
    /// ray to their own camera (degrees, (0, 90]) are left out of the
    /// refinement: grazing points near each view's silhouette are where the
    /// sensor's lateral jitter and depth noise displace the surface
    /// (docs/registration.md). 90 keeps every point. They stay in the merged
    /// cloud.
    #[serde(default = "default_incidence")]
    pub max_incidence_deg: f64,
    /// Symmetric point-to-plane: the plane normal of a correspondence is the
    /// mean of both views' normals instead of the target's alone.
    #[serde(default)]
    pub symmetric: bool,
    /// The residual minimised.
    #[serde(default)]
    pub objective: Objective,
    /// The plane part of each point's covariance (plane-to-plane only).
    #[serde(default = "default_plane")]
    pub plane: PlaneCovariance,
    /// Refinement points moved onto their neighbourhood's fitted plane
    /// (the `normal_radius` one) before use: a denoised surface. They stay
    /// as measured in the merged cloud.
    #[serde(default)]
    pub denoise: bool,
    /// The refinement normals (and, with `denoise`, the denoised points)
    /// from a quadric height field fitted over the `normal_radius`
    /// neighbourhood and evaluated at the point itself
    /// (`register::surface`), instead of the neighbourhood's plane: exact
    /// on curved surfaces whatever the neighbourhood's shape (cut off at a
    /// silhouette or a hole), where the plane moves a point by the patch's
    /// mean height. Points whose fit is missing or noisier than the point
    /// keep the plane's normal and their measured position. A missing JSON
    /// field means false (what reports written before it ran with).
    #[serde(default)]
    pub quadric: bool,
    /// The refined poses are applied only when they lower the views' inlier
    /// RMSE (at the last stage's distance) by at least this fraction of its
    /// value under the input poses; otherwise the input (recorded) poses are
    /// kept and [`MultiviewResult::kept_input`](super::MultiviewResult::kept_input)
    /// says so. 0 always applies them. Measured (docs/registration.md): with exact extrinsics the
    /// refinement changes the RMSE by −0.4 % to +1.1 % while moving cameras
    /// by 2 mm (640×480), 14 mm (320×240) and 100 mm (160×120, degenerate);
    /// a 0.3° / 3 mm calibration error lowers it by 27-42 %.
    #[serde(default = "default_min_rmse_gain")]
    pub min_rmse_gain: f64,
    /// Radius outlier removal before the refinement: points with fewer than
    /// this many points (themselves included) within `normal_radius` are
    /// left out of the refinement, before its normals and denoised surface
    /// are computed (they stay in the merged cloud). 0 (or `normal_radius`
    /// 0) removes none; a missing JSON field means 0 (what reports written
    /// before it ran with).
    #[serde(default)]
    pub outlier_min_neighbours: usize,
    /// Points farther from their `normal_radius` neighbourhood's fitted
    /// plane than this many σ (σ² = the neighbourhood's mean squared
    /// distance to the plane) are left out of the refinement too; 0: no
    /// such test.
    #[serde(default)]
    pub outlier_plane_sigma: f64,
    /// Per stage (same order as `stages`), the source points per view and
    /// pair at most in that stage, replacing `max_points_per_view`; a
    /// missing or 0 entry uses `max_points_per_view`. The coarse stages only
    /// have to bring the views within the fine gates, and their wide gates
    /// make every nearest-neighbour search expensive (docs/registration.md,
    /// timing).
    #[serde(default)]
    pub stage_points: Vec<usize>,
    /// The rule for a rig calibrated by the target ([`crate::register::pinned`]):
    /// the body corrects a calibrated camera only beyond these limits.
    #[serde(default)]
    pub pin: PinOptions,
}

fn default_incidence() -> f64 {
    90.0
}

fn default_min_rmse_gain() -> f64 {
    0.10
}

impl Default for MultiviewOptions {
    /// The booth schedule: from 12 cm (a few degrees of calibration error
    /// move a body 1.5 m away by several cm) down to 1 cm, Huber then Tukey;
    /// symmetric point-to-plane on a denoised surface (2.5 cm neighbourhood
    /// planes), the combination that measured best (docs/registration.md).
    fn default() -> Self {
        let stage = |d: f64, it: usize, kernel: Kernel| Stage {
            max_correspondence_distance: d,
            max_iterations: it,
            kernel,
        };
        MultiviewOptions {
            stages: vec![
                stage(0.12, 10, Kernel::Huber { k: 0.03 }),
                stage(0.06, 10, Kernel::Huber { k: 0.015 }),
                stage(0.03, 10, Kernel::Huber { k: 0.008 }),
                stage(0.015, 15, Kernel::Tukey { k: 0.015 }),
                stage(0.01, 20, Kernel::Tukey { k: 0.01 }),
            ],
            max_normal_angle_deg: 45.0,
            max_points_per_view: 6000,
            min_correspondences: 50,
            relative_fitness: 1e-4,
            relative_rmse: 1e-4,
            min_update_rad: 1e-6,
            min_update_m: 1e-6,
            normal_radius: 0.025,
            max_incidence_deg: 90.0,
            symmetric: true,
            objective: Objective::PointToPlane,
            plane: default_plane(),
            denoise: true,
            quadric: false,
            min_rmse_gain: default_min_rmse_gain(),
            // Radius outlier removal (8 points within 2.5 cm) and a 3σ plane
            // test: measured on the outliers + missing-pixels case and the
            // clean ones (docs/registration.md, "Outliers").
            outlier_min_neighbours: 8,
            outlier_plane_sigma: 3.0,
            // The two coarse stages' wide gates make each nearest search
            // several times dearer; 1000 / 1500 / 3000 points there reach
            // the same final poses as 6000 (docs/registration.md, timing).
            stage_points: vec![1000, 1500, 3000],
            pin: PinOptions::default(),
        }
    }
}

impl MultiviewOptions {
    /// The source points per view and pair of stage `index`
    /// (`stage_points`, else `max_points_per_view`).
    pub(super) fn stage_budget(&self, index: usize) -> usize {
        match self.stage_points.get(index) {
            Some(&k) if k > 0 => k,
            _ => self.max_points_per_view,
        }
    }

    /// Checks every field (named in the error).
    pub fn validate(&self) -> Result<(), RegisterError> {
        validate_common(
            &self.stages,
            self.max_normal_angle_deg,
            &[
                ("relative_fitness", self.relative_fitness),
                ("relative_rmse", self.relative_rmse),
                ("min_update_rad", self.min_update_rad),
                ("min_update_m", self.min_update_m),
                ("normal_radius", self.normal_radius),
                ("outlier_plane_sigma", self.outlier_plane_sigma),
            ],
        )?;
        if !(self.max_incidence_deg > 0.0 && self.max_incidence_deg <= 90.0) {
            return Err(RegisterError::BadOption {
                field: "max_incidence_deg".into(),
                value: self.max_incidence_deg,
                expected: "an angle in (0, 90] degrees",
            });
        }
        if !(0.0..1.0).contains(&self.min_rmse_gain) {
            return Err(RegisterError::BadOption {
                field: "min_rmse_gain".into(),
                value: self.min_rmse_gain,
                expected: "a fraction in [0, 1)",
            });
        }
        if self.stage_points.len() > self.stages.len() {
            return Err(RegisterError::BadOption {
                field: "stage_points".into(),
                value: self.stage_points.len() as f64,
                expected: "at most one entry per stage (set it together with stages)",
            });
        }
        if self.max_points_per_view == 0 {
            return Err(RegisterError::BadOption {
                field: "max_points_per_view".into(),
                value: 0.0,
                expected: "at least 1",
            });
        }
        if self.min_correspondences < 6 {
            return Err(RegisterError::BadOption {
                field: "min_correspondences".into(),
                value: self.min_correspondences as f64,
                expected: "at least 6 (six unknowns per camera)",
            });
        }
        Ok(())
    }
}
