//! The fit's options: the schedule's stages, every weight and bound, the
//! measured defaults, and their validation (errors name the field).

use super::super::check::CheckOptions;
use super::super::error::FitError;
use super::super::prior::{JointLimits, PriorWeights};
use glam::DQuat;
use serde::Serialize;
/// What a stage frees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StageKind {
    /// Root head and root rotation only.
    Rigid,
    /// Rigid plus every free bone.
    Pose,
    /// Pose plus the shape coefficients.
    PoseShape,
}

/// One stage of the schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct StageOptions {
    /// What it frees.
    pub kind: StageKind,
    /// Outer iterations (pair refreshes) at most.
    pub iterations: usize,
    /// Iterations over which distances and weights are annealed.
    pub anneal: usize,
    /// Pair distance bound (m), from → to.
    pub max_dist: [f64; 2],
    /// Prior weights, from → to (geometric).
    pub prior: [PriorWeights; 2],
    /// This stage's Tukey threshold factor (multiplies
    /// [`FitOptions::kernel_factor`]).
    pub kernel_scale: f64,
    /// The stage pairs every `sample_stride`-th model sample and scan
    /// sample (≥ 1; 1: all of [`FitOptions::model_samples`] and
    /// [`FitOptions::scan_samples`]).
    pub sample_stride: usize,
}

/// How to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Shape coefficients fitted (the first PCA components).
    pub components: usize,
    /// Model vertices sampled for pairs.
    pub model_samples: usize,
    /// Model vertices sampled evenly by surface area (each vertex's share
    /// of its triangles' areas on the mean body) instead of evenly by index.
    /// The template's hands and face are finely tessellated: by index, the
    /// fingers hold a large share of the samples for little surface.
    pub area_sampling: bool,
    /// Data-term weights per body region: `(bone, w)` multiplies the pairs of
    /// every sampled vertex whose dominant bone is `bone` or in its subtree
    /// (the deepest listed ancestor wins); unlisted regions weigh 1.
    pub region_weights: Vec<(String, f64)>,
    /// Scan points queried scan → model.
    pub scan_samples: usize,
    /// Scan points kept in the kd-tree (an even subsample of the cloud).
    pub scan_points: usize,
    /// Pairs whose normals differ more are dropped (degrees).
    pub max_normal_angle_deg: f64,
    /// Tukey threshold as a multiple of the current distance bound.
    pub kernel_factor: f64,
    /// `λ_pt` (point-to-point beside point-to-plane).
    pub point_weight: f64,
    /// Residual scale σ of the data energy (m).
    pub sigma: f64,
    /// Weight of scan → model pairs.
    pub scan_to_model_weight: f64,
    /// Bones not fitted: they follow their parents at their start rotation
    /// ([`FitOptions::start_rotations`], the model's mean pose in the
    /// replay; the canonical rotation without one): by default the hip
    /// links, toes, finger bases, fingers and thumbs.
    /// [`FitOptions::distal_free`] fits all but the fingers.
    pub frozen_bones: Vec<String>,
    /// Local rotations (relative to the canonical structure, one per bone)
    /// the fit starts from; frozen bones keep theirs. `None`: the canonical
    /// pose. The root's entry is ignored (the facing sets it).
    pub start_rotations: Option<Vec<DQuat>>,
    /// Joint limits of the pose prior.
    pub limits: JointLimits,
    /// Facings about +Y tried at the start (degrees from the booth's front
    /// [`FitOptions::front_deg`]) when the scan gives no evidence of its own
    /// ([`FitOptions::facing_evidence`]).
    pub facings_deg: Vec<f64>,
    /// The booth's front: the facing the customer is asked to take (degrees
    /// about +Y from +Z, positive towards +X; the rig's
    /// [`crate::calib::Rig::front_yaw_deg`]). Facings reported by the fit
    /// are absolute (from +Z).
    pub front_deg: f64,
    /// Take the facing from the feet ([`crate::fit::evidence`]): when the scan
    /// shows two feet, the trials are the feet's yaw and that yaw
    /// ± [`FitOptions::facing_spread_deg`] instead of
    /// [`FitOptions::facings_deg`], so a body turned by tens of degrees starts
    /// near its facing and a back-to-front start is never tried.
    pub facing_evidence: bool,
    /// Spread of the facing trials around the feet's yaw (degrees).
    pub facing_spread_deg: f64,
    /// Start the shape from the scan's height: β is the smallest (in
    /// standard deviations) that gives the start pose the scan's height
    /// (`start` module), so tall and short people do not start a quarter of
    /// a metre off. False: β = 0.
    pub stature_start: bool,
    /// Run the limb search between the first stage and the pose stages
    /// (`limbs` module).
    pub limb_search: bool,
    /// When the limb search moved a limb, also run the rest of the schedule
    /// from the state before the search, and keep whichever run scores
    /// better ([`FitOptions::run_score`]).
    pub keep_unsearched_run: bool,
    /// How the concurrent runs (kernel alternatives, searched and unsearched
    /// starts) are compared.
    pub run_score: RunScore,
    /// After the schedule, search the limbs again on the fitted shape; when a
    /// limb's restricted score drops by more than
    /// [`LIMB_SECOND_LOOK_GAIN`], keep the move and run the last stage again
    /// (at most [`SECOND_LOOK_ITERATIONS`] iterations).
    pub limb_second_look: bool,
    /// Iterations of the first stage run per facing trial (its annealing
    /// shortened in proportion); the kept facing then runs the whole first
    /// stage.
    pub facing_iterations: usize,
    /// The facing trials (their short first stage and their score) use
    /// every `facing_subsample`-th model sample and scan sample (≥ 1; 1:
    /// all). Only the choice of facing depends on it: the kept facing
    /// restarts from its initial state with every sample.
    pub facing_subsample: usize,
    /// The schedule.
    pub stages: Vec<StageOptions>,
    /// Alternative Tukey scales of the second stage (the pose stage),
    /// tried besides its own `kernel_scale`: after the first stage the rest
    /// of the schedule runs once per scale from the same state, and the
    /// result whose model → scan mean distance is lowest is kept (a wider
    /// kernel escapes some local minima of the hands on complete clouds; on
    /// sparse noisy clouds it admits outliers: docs/fit.md). Empty: one
    /// run.
    pub pose_kernel_alternatives: Vec<f64>,
    /// Evidence-scaled shape prior: `Some(n_ref)` multiplies the shape
    /// weights `λ_β` of every stage by `min(1, (n_ref / n)²)`, at least
    /// [`SHAPE_PRIOR_MIN_SCALE`], `n` the number of points of the scan (all
    /// of them, before [`FitOptions::scan_points`] subsamples). The data
    /// term is a mean over a fixed number of sampled pairs, so on its own
    /// the prior weighs the same against a dense six-view cloud as against
    /// a sparse one; a MAP estimate with independent points would relax it
    /// as `1 / n`. Measured (docs/fit.md, "Shape prior"): a dense 640×480
    /// cloud fits markedly better with a tenth to a fifth of the weights,
    /// while at 320×240 even half of them costs the fit's repeatability
    /// between two poses (stature 5.6 mm apart), hence no relaxation below
    /// `n_ref` points and the steeper square law above. `None`: the stage
    /// weights as given.
    pub shape_prior_points_ref: Option<f64>,
    /// Convergence: the largest step component (m, rad, std) below this.
    pub step_tolerance: f64,
    /// Convergence: after annealing, [`FitOptions::energy_patience`]
    /// accepted steps in a row that each lower the energy (with their
    /// pairs) by less than this fraction of it, `(E₀ − E₁) < tol · E₀`.
    /// 0: off.
    pub energy_tolerance: f64,
    /// Consecutive small-gain steps that end a stage (≥ 1).
    pub energy_patience: usize,
    /// Truncation τ of the facing score (m).
    pub facing_tau: f64,
    /// Scan points within this distance of the fitted mesh are inliers (m).
    pub inlier_threshold: f64,
    /// Plausibility: the fit is refused when the scan → model mean exceeds
    /// this (m) ...
    pub plausible_mean: f64,
    /// ... or the inlier fraction is below this.
    pub plausible_inliers: f64,
    /// `w_floor` of the floor-contact term (the body's lowest point held to
    /// the booth's floor, [`super::floor`]); 0 turns it off.
    pub floor_weight: f64,
    /// The plausibility self-check's bounds and retries
    /// ([`crate::fit::check`]).
    pub checks: CheckOptions,
}

/// The default [`FitOptions::shape_prior_points_ref`]: the six-view
/// 640×480 demo session's merged cloud (≈ 154,000 points) gets 0.19 of the
/// stage weights; clouds of ≤ 67,000 points (the 320×240 and 160×120
/// fixtures: ≈ 57,000 and 11,600) keep them (docs/fit.md, "Shape prior").
pub const DEFAULT_SHAPE_PRIOR_POINTS_REF: f64 = 67_000.0;

/// The relative drop of a limb's restricted score that makes the second look
/// move it ([`FitOptions::limb_second_look`]).
pub const LIMB_SECOND_LOOK_GAIN: f64 = 0.05;

/// Iterations of the last stage's rerun after a second look moved a limb.
pub const SECOND_LOOK_ITERATIONS: usize = 30;

pub use crate::fit::evidence::{FEET_AGREEMENT_DEG, FEET_UNRELIABLE_DEG};

/// The smallest evidence-scaled shape-prior factor
/// ([`FitOptions::shape_prior_points_ref`]).
pub const SHAPE_PRIOR_MIN_SCALE: f64 = 0.05;

fn pw(shape: f64, pose: f64, limits: f64) -> PriorWeights {
    PriorWeights {
        shape,
        pose,
        limits,
    }
}

impl FitOptions {
    /// The distal chains fitted: finger bases, thumbs, toes and hip links
    /// free (only `LeftHandFinger1` / `RightHandFinger1` frozen), model
    /// samples spread by surface area, scan → model pairs weighted 2.
    /// Measured on the demo session (docs/fit.md): with the test model of
    /// `tests/fit.rs` (its own joint regressor) 11.22 / 30.84 → 7.52 / 14.43
    /// mm mean / p95; with the embedded default model (the assets' encoder)
    /// it is *worse* than [`FitOptions::default`] (18.45 / 50.22 → 19.28 /
    /// 45.47 mm with the LARAP-built model, 11.47 / 45.99 → 14.93 / 49.17
    /// with the generated-mesh model), so it is not the default.
    pub fn distal_free() -> FitOptions {
        FitOptions {
            area_sampling: true,
            scan_to_model_weight: 2.0,
            frozen_bones: ["LeftHandFinger1", "RightHandFinger1"]
                .iter()
                .map(|s| (*s).to_string())
                .collect(),
            ..FitOptions::default()
        }
    }
}

impl Default for FitOptions {
    /// The measured defaults for the embedded default model (`docs/fit.md`):
    /// the distal chains frozen in the model's rest pose, samples by vertex
    /// index, both pair directions weighted 1.
    fn default() -> Self {
        FitOptions {
            components: 40,
            model_samples: 2500,
            area_sampling: false,
            region_weights: Vec::new(),
            scan_samples: 3000,
            scan_points: 30_000,
            max_normal_angle_deg: 60.0,
            kernel_factor: 1.0,
            point_weight: 0.1,
            sigma: 0.01,
            scan_to_model_weight: 1.0,
            frozen_bones: [
                "LHipJoint",
                "RHipJoint",
                "LeftToeBase",
                "RightToeBase",
                "LeftFingerBase",
                "RightFingerBase",
                "LeftHandFinger1",
                "RightHandFinger1",
                "LThumb",
                "RThumb",
            ]
            .iter()
            .map(|s| (*s).to_string())
            .collect(),
            start_rotations: None,
            limits: JointLimits::default(),
            facings_deg: vec![0.0, 90.0, 180.0, 270.0],
            front_deg: 0.0,
            facing_evidence: true,
            facing_spread_deg: 25.0,
            stature_start: true,
            limb_search: true,
            keep_unsearched_run: true,
            run_score: RunScore::Truncated,
            limb_second_look: true,
            facing_iterations: 5,
            facing_subsample: 4,
            stages: vec![
                StageOptions {
                    kind: StageKind::Rigid,
                    iterations: 12,
                    anneal: 8,
                    max_dist: [0.20, 0.06],
                    prior: [pw(0.0, 0.0, 0.0); 2],
                    kernel_scale: 1.0,
                    sample_stride: 1,
                },
                StageOptions {
                    kind: StageKind::Pose,
                    iterations: 15,
                    anneal: 10,
                    max_dist: [0.08, 0.03],
                    prior: [pw(0.0, 1e-1, 10.0), pw(0.0, 1e-2, 10.0)],
                    kernel_scale: 1.0,
                    sample_stride: 1,
                },
                StageOptions {
                    kind: StageKind::PoseShape,
                    iterations: 50,
                    anneal: 15,
                    max_dist: [0.04, 0.015],
                    prior: [pw(1e-2, 1e-2, 10.0), pw(1e-3, 1e-3, 10.0)],
                    kernel_scale: 1.0,
                    sample_stride: 1,
                },
            ],
            pose_kernel_alternatives: vec![1.5],
            shape_prior_points_ref: Some(DEFAULT_SHAPE_PRIOR_POINTS_REF),
            step_tolerance: 1e-4,
            energy_tolerance: 2e-4,
            energy_patience: 1,
            facing_tau: 0.05,
            inlier_threshold: 0.01,
            plausible_mean: 0.03,
            plausible_inliers: 0.5,
            floor_weight: 25.0,
            checks: CheckOptions::default(),
        }
    }
}

/// How the fit's concurrent runs are compared (the lowest wins).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunScore {
    /// The mean distance of the model's vertices to the scan: blind to scan
    /// that no model part explains (an arm left at the side of the body).
    ModelToScan,
    /// The facing trials' truncated score over both directions
    /// ([`FitOptions::facing_tau`]): scan points no model part explains count.
    Truncated,
}

pub(super) fn check_options(o: &FitOptions) -> Result<(), FitError> {
    let bad = |field: String, expected: &'static str, got: String| {
        Err(FitError::Option {
            field,
            expected,
            got,
        })
    };
    let pos = |x: f64| x.is_finite() && x > 0.0;
    if o.model_samples == 0 || o.scan_samples == 0 || o.scan_points == 0 {
        return bad(
            "model_samples / scan_samples / scan_points".into(),
            "≥ 1",
            format!(
                "{} / {} / {}",
                o.model_samples, o.scan_samples, o.scan_points
            ),
        );
    }
    if o.facing_subsample == 0 {
        return bad("facing_subsample".into(), "≥ 1", "0".into());
    }
    if o.energy_patience == 0 {
        return bad("energy_patience".into(), "≥ 1", "0".into());
    }
    for (name, v) in [
        ("sigma", o.sigma),
        ("kernel_factor", o.kernel_factor),
        ("facing_tau", o.facing_tau),
        ("inlier_threshold", o.inlier_threshold),
        ("step_tolerance", o.step_tolerance),
        ("checks.short_m", o.checks.short_m),
        ("checks.tall_m", o.checks.tall_m),
        ("checks.floor_m", o.checks.floor_m),
        ("checks.facing_deg", o.checks.facing_deg),
        ("checks.swap_m", o.checks.swap_m),
        ("checks.limb_m", o.checks.limb_m),
        ("checks.unexplained_m", o.checks.unexplained_m),
    ] {
        if !pos(v) {
            return bad(name.into(), "a positive finite number", v.to_string());
        }
    }
    for (name, v) in [
        ("checks.rival_inliers", o.checks.rival_inliers),
        ("checks.unexplained_share", o.checks.unexplained_share),
    ] {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return bad(name.into(), "a share in [0, 1]", v.to_string());
        }
    }
    for (name, v) in [
        ("checks.rival_margin", o.checks.rival_margin),
        ("checks.keep_margin", o.checks.keep_margin),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(name.into(), "a finite number ≥ 0", v.to_string());
        }
    }
    if !(o.energy_tolerance.is_finite() && o.energy_tolerance >= 0.0) {
        return bad(
            "energy_tolerance".into(),
            "a finite number ≥ 0",
            o.energy_tolerance.to_string(),
        );
    }
    if let Some(k) = o.pose_kernel_alternatives.iter().find(|k| !pos(**k)) {
        return bad(
            "pose_kernel_alternatives".into(),
            "positive finite scales",
            k.to_string(),
        );
    }
    if let Some(r) = o.shape_prior_points_ref.filter(|r| !pos(*r)) {
        return bad(
            "shape_prior_points_ref".into(),
            "a positive finite point count or none",
            r.to_string(),
        );
    }
    if !(o.floor_weight.is_finite() && o.floor_weight >= 0.0) {
        return bad(
            "floor_weight".into(),
            "a finite weight ≥ 0",
            o.floor_weight.to_string(),
        );
    }
    if !o.front_deg.is_finite() {
        return bad(
            "front_deg".into(),
            "a finite angle (degrees)",
            o.front_deg.to_string(),
        );
    }
    if !(o.facing_spread_deg.is_finite() && (0.0..=90.0).contains(&o.facing_spread_deg)) {
        return bad(
            "facing_spread_deg".into(),
            "a finite angle in [0, 90] degrees",
            o.facing_spread_deg.to_string(),
        );
    }
    if o.facings_deg.is_empty() || o.facings_deg.iter().any(|f| !f.is_finite()) {
        return bad(
            "facings_deg".into(),
            "at least one finite angle",
            format!("{:?}", o.facings_deg),
        );
    }
    if let Some((bone, w)) = o
        .region_weights
        .iter()
        .find(|(_, w)| !(w.is_finite() && *w >= 0.0))
    {
        return bad(
            format!("region_weights[{bone}]"),
            "a finite weight ≥ 0",
            w.to_string(),
        );
    }
    if o.stages.is_empty() {
        return bad("stages".into(), "at least one stage", "none".into());
    }
    for (i, s) in o.stages.iter().enumerate() {
        if s.iterations == 0 || !s.max_dist.iter().all(|d| pos(*d)) {
            return bad(
                format!("stages[{i}]"),
                "iterations ≥ 1 and positive distances",
                format!("{} iterations, max_dist {:?}", s.iterations, s.max_dist),
            );
        }
        if s.sample_stride == 0 {
            return bad(format!("stages[{i}].sample_stride"), "≥ 1", "0".into());
        }
        if !pos(s.kernel_scale) {
            return bad(
                format!("stages[{i}].kernel_scale"),
                "a positive finite number",
                s.kernel_scale.to_string(),
            );
        }
        for p in &s.prior {
            if ![p.shape, p.pose, p.limits]
                .iter()
                .all(|w| w.is_finite() && *w >= 0.0)
            {
                return bad(
                    format!("stages[{i}].prior"),
                    "finite weights ≥ 0",
                    format!("{p:?}"),
                );
            }
        }
    }
    Ok(())
}
