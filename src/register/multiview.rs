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

use super::gicp::{DepthNoise, PlaneCovariance, plane_to_plane_equations, point_covariances};
use super::icp::{
    IcpTarget, NormalEquations, PointToPlane, Stage, Termination, exp_update,
    relative_change_small, solve_spd, update_is_small, validate_common,
};
use super::neighbourhood::{Moments, map_neighbourhoods, neighbourhood_moments};
use super::pinned::{PinOptions, PinReport, pin_corrections};
use super::{Kernel, RegisterError};
use crate::calib::Rig;
use crate::depth::{ProcessOptions, process_view};
use crate::geom::{PointCloud, RigidTransform};
use crate::io::depth_png::DepthImage;
use crate::io::session::Session;
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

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

/// The residual the joint refinement minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Point-to-plane distance (symmetric normal if `symmetric`).
    #[default]
    PointToPlane,
    /// Plane-to-plane with per-point covariances (generalized ICP,
    /// [`super::gicp`]): plane + sensor noise.
    PlaneToPlane,
}

fn default_plane() -> PlaneCovariance {
    PlaneCovariance {
        tangent_m: 0.05,
        normal_m: 0.0005,
    }
}

/// Settings of [`refine_views`].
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
    /// kept and [`MultiviewResult::kept_input`] says so. 0 always applies
    /// them. Measured (docs/registration.md): with exact extrinsics the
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
    /// The rule for a rig calibrated by the target ([`super::pinned`]):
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
    fn stage_budget(&self, index: usize) -> usize {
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

/// The views prepared once: trees, strides and options in one place.
struct Problem<'a> {
    views: &'a [View],
    targets: Vec<IcpTarget<'a>>,
    strides: Vec<usize>,
    cos: Option<f64>,
    symmetric: bool,
    /// Per view, per point covariances (plane-to-plane only).
    covariances: Option<Vec<Vec<glam::DMat3>>>,
}

impl Problem<'_> {
    /// The normal equations of every ordered pair (a, b), index a·N + b
    /// (a = b left empty).
    fn pair_equations(
        &self,
        deltas: &[RigidTransform],
        distance: f64,
        kernel: &Kernel,
    ) -> Vec<NormalEquations> {
        self.pair_equations_with(deltas, distance, kernel, &self.strides)
    }

    /// Per view, the stride that samples at most `budget` source points.
    fn strides_for(&self, budget: usize) -> Vec<usize> {
        self.views
            .iter()
            .map(|v| v.points_world.len().div_ceil(budget.max(1)).max(1))
            .collect()
    }

    /// [`Problem::pair_equations`] with the given per-view source strides.
    fn pair_equations_with(
        &self,
        deltas: &[RigidTransform],
        distance: f64,
        kernel: &Kernel,
        strides: &[usize],
    ) -> Vec<NormalEquations> {
        let n = self.views.len();
        (0..n * n)
            .into_par_iter()
            .map(|ab| {
                let (a, b) = (ab / n, ab % n);
                if a == b {
                    return NormalEquations::default();
                }
                let p2p = PointToPlane {
                    positions: &self.views[a].points_world.positions,
                    normals: self.views[a].points_world.normals.as_deref(),
                    stride: strides[a],
                };
                let a_to_b = deltas[b].inverse().compose(&deltas[a]);
                if let (Some(cov), Some(normals)) = (
                    &self.covariances,
                    self.views[a].points_world.normals.as_deref(),
                ) {
                    return plane_to_plane_equations(
                        &self.views[a].points_world.positions,
                        normals,
                        &cov[a],
                        strides[a],
                        &self.targets[b],
                        &cov[b],
                        &a_to_b,
                        &deltas[b],
                        distance,
                        self.cos,
                        kernel,
                    );
                }
                p2p.equations_with(
                    &self.targets[b],
                    &a_to_b,
                    &deltas[b],
                    distance,
                    self.cos,
                    kernel,
                    self.symmetric,
                )
            })
            .collect()
    }

    fn stats(&self, eqs: &[NormalEquations], distance: f64, min: usize) -> AlignmentStats {
        self.sums(eqs, min).stats(distance)
    }

    /// Inliers, considered points and Σ squared distances over the ordered
    /// pairs with at least `min` inliers (considered: over every pair).
    fn sums(&self, eqs: &[NormalEquations], min: usize) -> Sums {
        let n = self.views.len();
        let mut sums = Sums::default();
        for (ab, e) in eqs.iter().enumerate() {
            if ab / n == ab % n {
                continue;
            }
            sums.considered += e.considered;
            if e.inliers >= min {
                sums.inliers += e.inliers;
                sums.sum_dist_sq += e.sum_dist_sq;
            }
        }
        sums
    }

    /// Fraction of view `a`'s sampled points with an inlier in any other view.
    fn overlap(&self, a: usize, deltas: &[RigidTransform], distance: f64) -> f64 {
        let view = &self.views[a].points_world;
        let stride = self.strides[a];
        let normals = view.normals.as_deref();
        let sampled: Vec<usize> = (0..view.len()).step_by(stride).collect();
        if sampled.is_empty() {
            return 0.0;
        }
        let hits = sampled
            .par_iter()
            .filter(|&&i| {
                (0..self.views.len()).filter(|&b| b != a).any(|b| {
                    let one = PointToPlane {
                        positions: std::slice::from_ref(&view.positions[i]),
                        normals: normals.map(|n| std::slice::from_ref(&n[i])),
                        stride: 1,
                    };
                    let a_to_b = deltas[b].inverse().compose(&deltas[a]);
                    one.equations(
                        &self.targets[b],
                        &a_to_b,
                        &deltas[b],
                        distance,
                        self.cos,
                        &Kernel::L2,
                    )
                    .inliers
                        > 0
                })
            })
            .count();
        hits as f64 / sampled.len() as f64
    }
}

/// Running totals behind [`AlignmentStats`].
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    inliers: usize,
    considered: usize,
    sum_dist_sq: f64,
}

impl Sums {
    fn add(&mut self, other: Sums) {
        self.inliers += other.inliers;
        self.considered += other.considered;
        self.sum_dist_sq += other.sum_dist_sq;
    }

    fn stats(&self, distance: f64) -> AlignmentStats {
        AlignmentStats {
            max_distance_mm: distance * 1000.0,
            fitness: if self.considered == 0 {
                0.0
            } else {
                self.inliers as f64 / self.considered as f64
            },
            inlier_rmse_mm: if self.inliers == 0 {
                0.0
            } else {
                (self.sum_dist_sq / self.inliers as f64).sqrt() * 1000.0
            },
            correspondences: self.inliers,
        }
    }
}

/// The views as the refinement uses them ([`refinement_cloud`] of each,
/// in parallel); borrowed unchanged when neither `normal_radius > 0` nor
/// `max_incidence_deg < 90`.
fn prepare_views<'a>(views: &'a [View], options: &MultiviewOptions) -> Cow<'a, [View]> {
    if !(options.normal_radius > 0.0 || options.max_incidence_deg < 90.0) {
        return Cow::Borrowed(views);
    }
    Cow::Owned(
        views
            .par_iter()
            .map(|v| View {
                points_world: refinement_cloud(
                    &v.points_world,
                    v.camera_to_world.translation,
                    options,
                ),
                ..v.clone()
            })
            .collect(),
    )
}

/// One view's cloud (world frame, m, with normals) as the refinement uses
/// it: when `normal_radius > 0`, outliers left out ([`outliers`],
/// `outlier_*` options) and neighbourhood normals (and, with `denoise`, the
/// denoised surface: plane or `quadric`) computed on what is left; then
/// points facing away from `camera_centre` (world, m) by more than
/// `max_incidence_deg` dropped. Public for diagnostics (how far the
/// refinement's surface lies from the truth, tests/merge.rs).
pub fn refinement_cloud(
    cloud: &PointCloud,
    camera_centre: glam::DVec3,
    options: &MultiviewOptions,
) -> PointCloud {
    let surface = if options.normal_radius > 0.0 {
        let flagged = outliers(
            cloud,
            options.normal_radius,
            options.outlier_min_neighbours,
            options.outlier_plane_sigma,
        );
        let cleaned = if flagged.iter().any(|&f| f) {
            let mut kept = cloud.clone();
            let keep: Vec<bool> = flagged.iter().map(|f| !f).collect();
            crate::depth::retain_cloud(&mut kept, &keep);
            Cow::Owned(kept)
        } else {
            Cow::Borrowed(cloud)
        };
        with_neighbourhood_normals(
            &cleaned,
            options.normal_radius,
            options.denoise,
            options.quadric,
        )
    } else {
        cloud.clone()
    };
    facing_camera(surface, camera_centre, options.max_incidence_deg)
}

/// One shot's (prepared) views: kd-trees, strides and covariances.
fn build_problem<'a>(
    views: &'a [View],
    options: &MultiviewOptions,
) -> Result<Problem<'a>, RegisterError> {
    let targets = views
        .iter()
        .map(|v| IcpTarget::new(&v.points_world, &format!("camera {}", v.camera)))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Problem {
        views,
        targets,
        strides: views
            .iter()
            .map(|v| {
                v.points_world
                    .len()
                    .div_ceil(options.max_points_per_view)
                    .max(1)
            })
            .collect(),
        cos: (options.max_normal_angle_deg < 180.0)
            .then(|| options.max_normal_angle_deg.to_radians().cos()),
        symmetric: options.symmetric,
        covariances: (options.objective == Objective::PlaneToPlane).then(|| {
            views
                .iter()
                .map(|v| {
                    v.points_world
                        .normals
                        .as_deref()
                        .map(|normals| {
                            point_covariances(
                                &v.points_world.positions,
                                normals,
                                &v.camera_to_world,
                                v.noise.as_ref(),
                                &options.plane,
                            )
                        })
                        .unwrap_or_default()
                })
                .collect()
        }),
    })
}

/// One shot of a joint problem: its views and, per view, the index of the
/// camera (unknown) it belongs to.
struct Shot<'a> {
    problem: Problem<'a>,
    cameras: Vec<usize>,
}

impl Shot<'_> {
    /// The shot's views' corrections, picked from the cameras' `deltas`.
    fn local(&self, deltas: &[RigidTransform]) -> Vec<RigidTransform> {
        self.cameras.iter().map(|&c| deltas[c]).collect()
    }

    fn equations(
        &self,
        deltas: &[RigidTransform],
        distance: f64,
        kernel: &Kernel,
    ) -> Vec<NormalEquations> {
        self.problem
            .pair_equations(&self.local(deltas), distance, kernel)
    }

    /// [`Shot::equations`] with at most `budget` source points per view.
    fn equations_budget(
        &self,
        deltas: &[RigidTransform],
        distance: f64,
        kernel: &Kernel,
        budget: usize,
    ) -> Vec<NormalEquations> {
        let strides = self.problem.strides_for(budget);
        self.problem
            .pair_equations_with(&self.local(deltas), distance, kernel, &strides)
    }
}

/// Overall statistics of every shot's pair equations.
fn joint_stats(
    shots: &[Shot<'_>],
    eqs: &[Vec<NormalEquations>],
    distance: f64,
    min: usize,
) -> AlignmentStats {
    let mut sums = Sums::default();
    for (shot, e) in shots.iter().zip(eqs) {
        sums.add(shot.problem.sums(e, min));
    }
    sums.stats(distance)
}

/// The outcome of the joint Gauss-Newton iterations.
struct JointOutcome {
    /// Per camera: the correction applied on the left in world.
    deltas: Vec<RigidTransform>,
    iterations: usize,
    termination: Termination,
}

/// Adds every contributing pair of `eqs` (one shot, cameras `cameras`) to
/// the joint system `h`, `g` over the free cameras' `slot`s, marking the
/// cameras that took part in `constrained`.
fn accumulate(
    eqs: &[NormalEquations],
    cameras: &[usize],
    slot: &[Option<usize>],
    min: usize,
    h: &mut DMatrix<f64>,
    g: &mut [f64],
    constrained: &mut [bool],
) {
    let m = cameras.len();
    for (ab, e) in eqs.iter().enumerate() {
        if ab / m == ab % m || e.inliers < min {
            continue;
        }
        let (a, b) = (cameras[ab / m], cameras[ab % m]);
        constrained[a] = true;
        constrained[b] = true;
        for (view, sign) in [(a, 1.0), (b, -1.0)] {
            if let Some(s) = slot[view] {
                for i in 0..6 {
                    g[6 * s + i] -= sign * e.jtr[i];
                    for j in 0..6 {
                        h[(6 * s + i, 6 * s + j)] += e.jtj[i][j];
                    }
                }
            }
        }
        if let (Some(sa), Some(sb)) = (slot[a], slot[b]) {
            for i in 0..6 {
                for j in 0..6 {
                    h[(6 * sa + i, 6 * sb + j)] -= e.jtj[i][j];
                    h[(6 * sb + i, 6 * sa + j)] -= e.jtj[i][j];
                }
            }
        }
    }
}

/// Free unknowns: every camera but the fixed one, in order.
fn free_slots(n: usize, fixed: usize) -> Vec<Option<usize>> {
    (0..n)
        .map(|c| match c.cmp(&fixed) {
            std::cmp::Ordering::Less => Some(c),
            std::cmp::Ordering::Equal => None,
            std::cmp::Ordering::Greater => Some(c - 1),
        })
        .collect()
}

/// The coarse-to-fine Gauss-Newton iterations over `n` cameras (camera
/// `fixed` held still), every shot's pairs summed into one 6(n−1) system.
fn solve_joint(
    shots: &[Shot<'_>],
    n: usize,
    fixed: usize,
    options: &MultiviewOptions,
) -> JointOutcome {
    let slot = free_slots(n, fixed);
    let dim = 6 * (n - 1);
    let min = options.min_correspondences;
    let mut deltas = vec![RigidTransform::IDENTITY; n];
    let mut iterations = 0;
    let mut termination = if dim == 0 {
        Termination::Converged
    } else {
        Termination::MaxIterations
    };
    'stages: for (index, stage) in options.stages.iter().enumerate().filter(|_| dim > 0) {
        let d = stage.max_correspondence_distance;
        let budget = options.stage_budget(index);
        let equations = |deltas: &[RigidTransform]| -> Vec<Vec<NormalEquations>> {
            shots
                .iter()
                .map(|s| s.equations_budget(deltas, d, &stage.kernel, budget))
                .collect()
        };
        let mut eqs = equations(&deltas);
        let mut prev = joint_stats(shots, &eqs, d, min);
        termination = Termination::MaxIterations;
        for _ in 0..stage.max_iterations {
            let mut h = DMatrix::<f64>::zeros(dim, dim);
            let mut g = vec![0.0; dim];
            let mut constrained = vec![false; n];
            for (shot, e) in shots.iter().zip(&eqs) {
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
            let free_constrained = (0..n).filter(|&c| slot[c].is_some() && constrained[c]);
            if free_constrained.count() == 0 {
                termination = Termination::TooFewCorrespondences;
                break 'stages;
            }
            // A camera with no overlapping pair stays where it is this
            // iteration: its block becomes the identity with a zero
            // right-hand side (ξ = 0), scaled like the others.
            let scale = h.diagonal().max().max(1.0);
            for c in 0..n {
                if let (Some(s), false) = (slot[c], constrained[c]) {
                    for i in 0..6 {
                        h[(6 * s + i, 6 * s + i)] = scale;
                    }
                }
            }
            let Some(xi) = solve_spd(h, &g) else {
                termination = Termination::Degenerate;
                break 'stages;
            };
            let mut small = true;
            for c in 0..n {
                if let Some(s) = slot[c] {
                    let mut x = [0.0; 6];
                    x.copy_from_slice(&xi.as_slice()[6 * s..6 * s + 6]);
                    small &= update_is_small(&x, options.min_update_rad, options.min_update_m);
                    deltas[c] = exp_update(&x).compose(&deltas[c]);
                }
            }
            iterations += 1;
            eqs = equations(&deltas);
            let cur = joint_stats(shots, &eqs, d, min);
            if small
                || relative_change_small(
                    (prev.fitness, prev.inlier_rmse_mm),
                    (cur.fitness, cur.inlier_rmse_mm),
                    options.relative_fitness,
                    options.relative_rmse,
                )
            {
                termination = Termination::Converged;
                break;
            }
            prev = cur;
        }
    }
    JointOutcome {
        deltas,
        iterations,
        termination,
    }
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
/// schedule, kernels, pruning and convergence as [`refine_views`], which is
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

/// The points of `cloud` (m, world, with normals) whose normal is within
/// `max_deg` of the ray to `centre` (the camera centre, m, world); all of
/// them when `max_deg ≥ 90` or the cloud has no normals.
fn facing_camera(cloud: PointCloud, centre: glam::DVec3, max_deg: f64) -> PointCloud {
    let Some(normals) = cloud.normals.as_deref() else {
        return cloud;
    };
    if max_deg >= 90.0 {
        return cloud;
    }
    let cos = max_deg.to_radians().cos();
    let keep: Vec<bool> = cloud
        .positions
        .iter()
        .zip(normals)
        .map(|(p, n)| {
            let ray = centre - p.as_dvec3();
            let len = ray.length() * n.as_dvec3().length();
            len > 0.0 && n.as_dvec3().dot(ray).abs() >= cos * len
        })
        .collect();
    let pick = |v: &[Vec3Like]| -> Vec<Vec3Like> {
        v.iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(x, _)| *x)
            .collect()
    };
    PointCloud {
        positions: pick(&cloud.positions),
        normals: Some(pick(normals)),
        colors: cloud.colors.as_ref().map(|c| {
            c.iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(x, _)| *x)
                .collect()
        }),
        camera_ids: cloud.camera_ids.as_ref().map(|c| {
            c.iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(x, _)| *x)
                .collect()
        }),
    }
}

type Vec3Like = glam::Vec3;

/// Fewest neighbours (the point included) a neighbourhood normal needs;
/// points with fewer keep their input normal.
const MIN_NORMAL_NEIGHBOURS: usize = 6;

/// Smallest σ of the plane outlier test (m): 0.1 mm, far below any depth
/// sensor's noise and far above f32 rounding.
const MIN_PLANE_SIGMA_M: f64 = 1e-4;

/// The plane fitted to a neighbourhood (moments taken about `p`, m): unit
/// normal (eigenvector of the smallest eigenvalue of the scatter), the
/// neighbourhood mean (m) and that smallest eigenvalue (Σ of squared
/// distances to the plane, m²). `None` below [`MIN_NORMAL_NEIGHBOURS`]
/// points or for a line, a single point or a non-finite result.
fn fit_plane(m: &Moments, p: glam::DVec3) -> Option<(glam::DVec3, glam::DVec3, f64)> {
    if m.count < MIN_NORMAL_NEIGHBOURS {
        return None;
    }
    let eigen = nalgebra::SymmetricEigen::new(m.scatter());
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eigen.eigenvalues[i].total_cmp(&eigen.eigenvalues[j]));
    // A line or a single point has no plane.
    if eigen.eigenvalues[order[1]].is_nan() || eigen.eigenvalues[order[1]] <= 0.0 {
        return None;
    }
    let e = eigen.eigenvectors.column(order[0]);
    let n = glam::DVec3::new(e[0], e[1], e[2]);
    let len = n.length();
    if !(len.is_finite() && len > 0.0) {
        return None;
    }
    Some((n / len, m.mean(p), eigen.eigenvalues[order[0]].max(0.0)))
}

/// `cloud` (m, with unit normals) with every normal replaced by the
/// eigenvector of the smallest eigenvalue of the covariance of the points
/// within `radius` (m), flipped to agree with the input normal (which faces
/// the camera); with `project`, every point moved onto that plane through
/// the neighbourhood mean. With `quadric`, normal and (with `project`)
/// point come from the quadric height field fitted around each point
/// ([`crate::register::surface`]) instead, where it exists (else the
/// plane's normal and the measured point). Points with fewer than [`MIN_NORMAL_NEIGHBOURS`]
/// neighbours, non-finite points and degenerate neighbourhoods keep their
/// input normal and position. A cloud without normals is returned
/// unchanged. Neighbourhoods from [`neighbourhood_moments`] (exactly the
/// points a kd-tree radius query returns).
pub(crate) fn with_neighbourhood_normals(
    cloud: &PointCloud,
    radius: f64,
    project: bool,
    quadric: bool,
) -> PointCloud {
    let Some(input) = cloud.normals.as_deref() else {
        return cloud.clone();
    };
    let moments = neighbourhood_moments(&cloud.positions, radius);
    let planes: Vec<Option<(glam::DVec3, glam::DVec3)>> = cloud
        .positions
        .par_iter()
        .zip(input)
        .zip(&moments)
        .map(|((p, n_in), m)| {
            let (n, mean, _) = m.as_ref().and_then(|m| fit_plane(m, p.as_dvec3()))?;
            Some((if n.dot(n_in.as_dvec3()) < 0.0 { -n } else { n }, mean))
        })
        .collect();
    let fitted: Vec<(glam::Vec3, glam::Vec3)> = if quadric {
        let fits = map_neighbourhoods(&cloud.positions, radius, |i, p, neighbours| {
            let (n, _) = planes[i]?;
            crate::register::surface::fit_quadric(p.as_dvec3(), n, neighbours, radius)
        });
        cloud
            .positions
            .iter()
            .zip(input)
            .zip(planes.iter().zip(fits))
            .map(|((p, n_in), (plane, fit))| match (plane, fit.flatten()) {
                (_, Some(f)) => (
                    if project { f.point.as_vec3() } else { *p },
                    f.normal.as_vec3(),
                ),
                (Some((n, _)), None) => (*p, n.as_vec3()),
                (None, None) => (*p, *n_in),
            })
            .collect()
    } else {
        cloud
            .positions
            .iter()
            .zip(input)
            .zip(&planes)
            .map(|((p, n_in), plane)| match plane {
                Some((n, mean)) => {
                    let pd = p.as_dvec3();
                    let moved = if project {
                        (pd - *n * n.dot(pd - *mean)).as_vec3()
                    } else {
                        *p
                    };
                    (moved, n.as_vec3())
                }
                None => (*p, *n_in),
            })
            .collect()
    };
    PointCloud {
        positions: fitted.iter().map(|f| f.0).collect(),
        normals: Some(fitted.iter().map(|f| f.1).collect()),
        ..cloud.clone()
    }
}

/// Which points of `cloud` (m) are outliers for the refinement: fewer than
/// `min_neighbours` points (itself included) within `radius` (m) — radius
/// outlier removal, as Open3D's `remove_radius_outlier` — or, when
/// `plane_sigma > 0`, farther from their neighbourhood's fitted plane than
/// `plane_sigma · σ` with `σ² = λ_min / n` the mean squared distance of the
/// neighbourhood to that plane (at least [`MIN_PLANE_SIGMA_M`], so an exact
/// plane's rounding flags nothing). Non-finite points are not flagged (no view
/// of them is used anyway). 0 disables either test.
pub(crate) fn outliers(
    cloud: &PointCloud,
    radius: f64,
    min_neighbours: usize,
    plane_sigma: f64,
) -> Vec<bool> {
    if min_neighbours == 0 && plane_sigma <= 0.0 {
        return vec![false; cloud.len()];
    }
    let moments = neighbourhood_moments(&cloud.positions, radius);
    cloud
        .positions
        .par_iter()
        .zip(&moments)
        .map(|(p, m)| {
            let Some(m) = m else {
                return false;
            };
            if m.count < min_neighbours {
                return true;
            }
            if plane_sigma > 0.0 {
                let pd = p.as_dvec3();
                if let Some((n, mean, lambda)) = fit_plane(m, pd) {
                    let sigma = (lambda / m.count as f64).sqrt().max(MIN_PLANE_SIGMA_M);
                    return n.dot(pd - mean).abs() > plane_sigma * sigma;
                }
            }
            false
        })
        .collect()
}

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
    /// [`super::pinned`] kept and corrected (the `cameras` above then give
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
/// corrections in `result` by the rule's ([`super::pinned`]): poses, per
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

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec3, Vec3};

    /// A noisy-normal grid on the plane z = 1 (normals tilted by up to
    /// ±0.3 rad, facing −z): the neighbourhood normals are (0, 0, −1) to
    /// 1e-6, with the input orientation kept.
    #[test]
    fn neighbourhood_normals_recover_a_plane_and_keep_orientation() {
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                positions.push(Vec3::new(i as f32 * 0.005, j as f32 * 0.005, 1.0));
                let t = ((i * 7 + j * 3) % 11) as f32 / 10.0 - 0.5;
                normals.push(Vec3::new(0.6 * t, -0.4 * t, -1.0).normalize());
            }
        }
        let cloud = PointCloud {
            positions,
            normals: Some(normals),
            ..Default::default()
        };
        let out = with_neighbourhood_normals(&cloud, 0.012, false, false);
        let n = out.normals.as_ref().unwrap();
        assert_eq!(n.len(), 400);
        for v in n {
            assert!(
                (v.as_dvec3() - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-6,
                "{v}"
            );
        }
        // Too small a radius (no neighbour besides the point): input kept.
        let same = with_neighbourhood_normals(&cloud, 0.001, false, false);
        assert_eq!(same.normals, cloud.normals);
    }

    /// A grid on z = 1 with ±2 mm of alternating noise along z: denoised,
    /// every interior point lies within 0.3 mm of the plane (its
    /// neighbourhood's fitted plane), while without `project` the noise stays.
    #[test]
    fn denoise_projects_points_onto_their_neighbourhood_plane() {
        let mut positions = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                let noise = if (i + j) % 2 == 0 { 0.002 } else { -0.002 };
                positions.push(Vec3::new(i as f32 * 0.005, j as f32 * 0.005, 1.0 + noise));
            }
        }
        let cloud = PointCloud {
            normals: Some(vec![Vec3::new(0.0, 0.0, -1.0); positions.len()]),
            positions,
            ..Default::default()
        };
        let radius = 0.025;
        let denoised = with_neighbourhood_normals(&cloud, radius, true, false);
        let kept = with_neighbourhood_normals(&cloud, radius, false, false);
        let interior = |p: &Vec3| {
            p.x > radius as f32
                && p.x < 0.145 - radius as f32
                && p.y > radius as f32
                && p.y < 0.145 - radius as f32
        };
        let mut checked = 0;
        for (d, k) in denoised.positions.iter().zip(&kept.positions) {
            if interior(k) {
                assert!((d.z - 1.0).abs() < 3e-4, "{d}");
                assert!(((k.z - 1.0).abs() - 0.002).abs() < 1e-6);
                assert!((d.x - k.x).abs() < 1e-4 && (d.y - k.y).abs() < 1e-4);
                checked += 1;
            }
        }
        assert_eq!(checked, 18 * 18);
    }

    /// A 40×40 grid (5 mm) on z = 1 with ±1 mm of alternating noise, three
    /// isolated points 20 cm away and one point 1.5 cm off the plane in the
    /// grid's middle: 8 neighbours within 2.5 cm flag exactly the isolated
    /// three, the 3σ plane test adds the off-plane one, and no grid point
    /// is flagged either way; both tests off flag nothing.
    #[test]
    fn outliers_flags_isolated_and_off_plane_points_only() {
        let mut positions = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let noise = if (i + j) % 2 == 0 { 0.001 } else { -0.001 };
                positions.push(Vec3::new(i as f32 * 0.005, j as f32 * 0.005, 1.0 + noise));
            }
        }
        let grid = positions.len();
        positions.push(Vec3::new(0.1, 0.1, 1.2));
        positions.push(Vec3::new(-0.2, 0.1, 1.0));
        positions.push(Vec3::new(0.1, 0.5, 0.9));
        positions.push(Vec3::new(0.1025, 0.1025, 1.015));
        let cloud = PointCloud {
            normals: Some(vec![Vec3::new(0.0, 0.0, -1.0); positions.len()]),
            positions,
            ..Default::default()
        };
        let flagged = |min, sigma| -> Vec<usize> {
            outliers(&cloud, 0.025, min, sigma)
                .iter()
                .enumerate()
                .filter(|(_, f)| **f)
                .map(|(i, _)| i)
                .collect()
        };
        assert_eq!(flagged(8, 0.0), vec![grid, grid + 1, grid + 2]);
        assert_eq!(flagged(8, 3.0), vec![grid, grid + 1, grid + 2, grid + 3]);
        assert!(flagged(0, 0.0).is_empty());
    }

    /// Points whose normal is 30° / 80° from the ray to the camera: a 65°
    /// limit keeps the first only, 90° keeps both.
    #[test]
    fn facing_camera_drops_grazing_points() {
        let tilt = |deg: f64| {
            let r = deg.to_radians();
            Vec3::new(r.sin() as f32, 0.0, -r.cos() as f32)
        };
        let cloud = PointCloud {
            positions: vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, 1.0)],
            normals: Some(vec![tilt(30.0), tilt(80.0)]),
            camera_ids: Some(vec![4, 5]),
            ..Default::default()
        };
        let kept = facing_camera(cloud.clone(), DVec3::ZERO, 65.0);
        assert_eq!(kept.len(), 1);
        assert_eq!(kept.camera_ids, Some(vec![4]));
        assert_eq!(facing_camera(cloud, DVec3::ZERO, 90.0).len(), 2);
    }
}
