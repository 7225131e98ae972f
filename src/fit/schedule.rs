//! The fit: input checks, initialisation in the four facings, the stage
//! schedule (rigid → pose → pose + shape) with annealed distances and prior
//! weights, and the result.
//!
//! **Initialisation.** The mean body (β = 0) in the canonical pose, turned
//! about +Y by each facing of [`FitOptions::facings_deg`] (0/90/180/270°:
//! the customer stands in the booth facing roughly +Z, but a back-to-front
//! fit must be impossible) and placed on the scan: bounding-box centres
//! agree in x and z, lowest points agree in y. Each facing runs the first
//! stage; the one with the lowest truncated score (mean over both query
//! sets of `min(d, τ)²`, pairs failing the normal test counting `τ²`) is
//! kept and fitted on.
//!
//! **Stages.** Each outer iteration refreshes the pairs at the current
//! state (distance bound annealed linearly from `max_dist[0]` to
//! `max_dist[1]` over the first `anneal` iterations, prior weights
//! geometrically from `prior[0]` to `prior[1]`) and takes one accepted
//! Levenberg-Marquardt step ([`super::lm`]). A stage ends when, after
//! annealing, the largest step component is below `step_tolerance` or
//! `energy_patience` accepted steps in a row each lowered the energy by
//! less than `energy_tolerance` of it (converged), when no damping gives a
//! decrease (stalled), or after `iterations` (max iterations). The facing
//! trials use every `facing_subsample`-th sample of both query sets.
//!
//! **Concurrency.** The facing trials, and the pose-kernel runs
//! ([`FitOptions::pose_kernel_alternatives`]), are independent and run
//! concurrently; their results are compared in option order, so the fit
//! does not depend on the scheduling.

use super::FitModel;
use super::correspond::{PairOptions, Pairs, ScanData, make_pairs_with};
use super::error::FitError;
use super::jacobian::{Evaluator, FitState, ParamLayout};
use super::lm::{add_priors, damped_step, data_normal_equations};
use super::prior::{AxisRanges, JointLimits, PriorWeights, prior_energy, prior_residuals};
use super::stats::{ResidualStats, model_to_scan_mean, one_rings, residual_stats, vertex_normals};
use crate::geom::{KdTree, PointCloud, TriMesh};
use crate::model::instance::InstancePose;
use crate::register::Kernel;
use glam::{DQuat, DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;
use std::borrow::Cow;
use std::time::Instant;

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
    /// Facings about +Y tried at the start (degrees; 0 = facing +Z).
    pub facings_deg: Vec<f64>,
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
}

/// The default [`FitOptions::shape_prior_points_ref`]: the six-view
/// 640×480 demo session's merged cloud (≈ 154,000 points) gets 0.19 of the
/// stage weights; clouds of ≤ 67,000 points (the 320×240 and 160×120
/// fixtures: ≈ 57,000 and 11,600) keep them (docs/fit.md, "Shape prior").
pub const DEFAULT_SHAPE_PRIOR_POINTS_REF: f64 = 67_000.0;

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
            components: 20,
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
        }
    }
}

/// Why a stage (or the fit) stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The step fell below the tolerance: the result is a local minimum.
    Converged,
    /// No damping reduced the energy with the current pairs: a local
    /// minimum for them; the result is usable.
    Stalled,
    /// The iteration budget ran out; the result is the last accepted state
    /// (usable, maybe not fully converged).
    MaxIterations,
    /// Too few pairs to continue (fewer than the unknowns); the state is the
    /// last one with enough.
    TooFewPairs,
}

/// What one stage did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageReport {
    /// What it freed.
    pub kind: StageKind,
    /// Outer iterations run.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Total energy after its last accepted step (data + priors).
    pub energy: f64,
    /// Pairs of its last iteration (model → scan, scan → model).
    pub pairs: (usize, usize),
    /// The factor its shape weights were multiplied by
    /// ([`FitOptions::shape_prior_points_ref`]; 1 when not scaled).
    pub shape_prior_scale: f64,
    /// Wall time (ms).
    pub time_ms: f64,
}

/// The fit's result.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// Shape coefficients (standard deviations), [`FitOptions::components`].
    pub beta: Vec<f64>,
    /// The pose (local rotations, root head world m).
    pub pose: InstancePose,
    /// The facing the start kept (degrees about +Y).
    pub facing_deg: f64,
    /// Facing scores tried `(degrees, score)`.
    pub facing_scores: Vec<(f64, f64)>,
    /// Fitted body in the scan pose (world m, model triangles).
    pub scan_mesh: TriMesh,
    /// Fitted body in the canonical pose (body positions, m).
    pub canonical_mesh: TriMesh,
    /// Residual statistics of the scan-pose mesh against the scan.
    pub residuals: ResidualStats,
    /// Per stage of the kept facing (and kept pose-stage kernel).
    pub stages: Vec<StageReport>,
    /// Pose-stage kernel scales tried `(scale, model → scan mean m)`, the
    /// kept one lowest ([`FitOptions::pose_kernel_alternatives`]).
    pub pose_kernel_scores: Vec<(f64, f64)>,
    /// Why the last stage stopped.
    pub termination: Termination,
    /// Initialisation and facing trials (ms).
    pub init_ms: f64,
    /// Residual statistics (ms).
    pub stats_ms: f64,
    /// Everything (ms).
    pub total_ms: f64,
}

fn check_scan(scan: &PointCloud) -> Result<&[Vec3], FitError> {
    if scan.positions.is_empty() {
        return Err(FitError::EmptyCloud);
    }
    let normals = match &scan.normals {
        Some(n) if n.len() == scan.positions.len() => n,
        other => {
            return Err(FitError::NoNormals {
                points: scan.positions.len(),
                found: other.as_ref().map_or(0, Vec::len),
            });
        }
    };
    if let Some(index) = scan.positions.iter().position(|p| !p.is_finite()) {
        return Err(FitError::NonFinite {
            field: "scan.positions",
            index,
        });
    }
    if let Some(index) = normals.iter().position(|p| !p.is_finite()) {
        return Err(FitError::NonFinite {
            field: "scan.normals",
            index,
        });
    }
    Ok(normals)
}

fn check_options(o: &FitOptions) -> Result<(), FitError> {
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
    ] {
        if !pos(v) {
            return bad(name.into(), "a positive finite number", v.to_string());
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

/// The evidence-scaled shape-prior factor `min(1, (n_ref / n)²)`, at least
/// [`SHAPE_PRIOR_MIN_SCALE`], for a scan of `n` points
/// ([`FitOptions::shape_prior_points_ref`]).
pub fn shape_prior_scale(n: usize, n_ref: f64) -> f64 {
    let f = (n_ref / n.max(1) as f64).powi(2);
    if f.is_finite() {
        f.clamp(SHAPE_PRIOR_MIN_SCALE, 1.0)
    } else {
        1.0
    }
}

/// Every `stride`-th entry of `v` (borrowed for stride 1).
fn thin_samples<T: Copy>(v: &[T], stride: usize) -> Cow<'_, [T]> {
    if stride <= 1 {
        Cow::Borrowed(v)
    } else {
        Cow::Owned(v.iter().step_by(stride).copied().collect())
    }
}

/// Every `ceil(n / k)`-th index of `0..n` (at most about `k`).
fn strided(n: usize, k: usize) -> Vec<usize> {
    let step = n.div_ceil(k.max(1)).max(1);
    (0..n).step_by(step).collect()
}

/// The fit's working set.
struct Problem<'e, 'a> {
    ev: &'e Evaluator<'a>,
    scan: ScanData,
    samples: Vec<usize>,
    sample_weights: Vec<f64>,
    free_bones: Vec<usize>,
    limits: Vec<AxisRanges>,
    options: &'e FitOptions,
}

impl Problem<'_, '_> {
    fn layout(&self, kind: StageKind) -> ParamLayout {
        let n = self.ev.bone_count();
        match kind {
            StageKind::Rigid => ParamLayout::new(n, true, &[0], 0),
            StageKind::Pose => ParamLayout::new(n, true, &self.free_bones, 0),
            StageKind::PoseShape => {
                ParamLayout::new(n, true, &self.free_bones, self.ev.components())
            }
        }
    }

    fn pair_options(&self, max_dist: f64, kernel_scale: f64) -> PairOptions {
        PairOptions {
            max_dist,
            max_normal_angle_deg: self.options.max_normal_angle_deg,
            kernel: Kernel::Tukey {
                k: self.options.kernel_factor * kernel_scale * max_dist,
            },
            point_weight: self.options.point_weight,
            sigma: self.options.sigma,
            scan_to_model_weight: self.options.scan_to_model_weight,
        }
    }

    fn positions_normals(&self, state: &FitState) -> Result<(Vec<DVec3>, Vec<Vec3>), FitError> {
        let posed = self.ev.pose(state)?;
        let positions = self.ev.vertices(&posed);
        let normals = vertex_normals(&positions, self.ev.model().triangles);
        Ok((positions, normals))
    }

    /// Runs one stage from `state`.
    fn run_stage(
        &self,
        state: &mut FitState,
        stage: &StageOptions,
    ) -> Result<StageReport, FitError> {
        let t0 = Instant::now();
        let layout = self.layout(stage.kind);
        let mut lambda = 1e-4;
        let mut termination = Termination::MaxIterations;
        let mut energy = f64::NAN;
        let mut pairs_count = (0, 0);
        let mut it = 0;
        let mut small_gains = 0;
        // The stage's samples (every `sample_stride`-th).
        let stride = stage.sample_stride.max(1);
        let samples = thin_samples(&self.samples, stride);
        let scan_samples = thin_samples(&self.scan.samples, stride);
        let sample_weights = thin_samples(&self.sample_weights, stride);
        while it < stage.iterations {
            let t = if stage.anneal <= 1 {
                1.0
            } else {
                (it as f64 / (stage.anneal - 1) as f64).min(1.0)
            };
            let max_dist = stage.max_dist[0] + t * (stage.max_dist[1] - stage.max_dist[0]);
            let geo = |a: f64, b: f64| {
                if a > 0.0 && b > 0.0 {
                    a * (b / a).powf(t)
                } else {
                    a + t * (b - a)
                }
            };
            let [w0, w1] = stage.prior;
            let weights = PriorWeights {
                shape: geo(w0.shape, w1.shape),
                pose: geo(w0.pose, w1.pose),
                limits: geo(w0.limits, w1.limits),
            };
            it += 1;
            let posed = self.ev.pose(state)?;
            let positions = self.ev.vertices(&posed);
            let normals = vertex_normals(&positions, self.ev.model().triangles);
            let pairs = make_pairs_with(
                &samples,
                &sample_weights,
                &positions,
                &normals,
                &self.scan,
                &scan_samples,
                &self.pair_options(max_dist, stage.kernel_scale),
            );
            pairs_count = (pairs.model_to_scan, pairs.scan_to_model);
            if pairs.model_to_scan + pairs.scan_to_model < layout.len() {
                termination = Termination::TooFewPairs;
                break;
            }
            let (mut ne, e_data) = data_normal_equations(self.ev, &posed, &layout, &pairs);
            let priors = prior_residuals(self.ev, &posed, &layout, &self.limits, &weights);
            add_priors(&mut ne, &priors);
            let e0 = e_data + prior_energy(&priors);
            let mut accepted = None;
            for _ in 0..8 {
                let Some(step) = damped_step(&ne, lambda) else {
                    lambda *= 10.0;
                    continue;
                };
                let cand = self.ev.apply_step(state, &posed, &layout, step.as_slice());
                let e1 = self
                    .energy(&cand, &pairs, &layout, &weights)
                    .unwrap_or(f64::INFINITY);
                if e1 < e0 {
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = Some((cand, e1, step.amax()));
                    break;
                }
                lambda *= 4.0;
            }
            match accepted {
                Some((cand, e1, step_max)) => {
                    *state = cand;
                    energy = e1;
                    if t >= 1.0 && e0 - e1 < self.options.energy_tolerance * e0 {
                        small_gains += 1;
                    } else {
                        small_gains = 0;
                    }
                    let small_gain = small_gains >= self.options.energy_patience.max(1);
                    if t >= 1.0 && (step_max < self.options.step_tolerance || small_gain) {
                        termination = Termination::Converged;
                        break;
                    }
                }
                None => {
                    energy = e0;
                    if t >= 1.0 {
                        termination = Termination::Stalled;
                        break;
                    }
                    lambda = 1e-4;
                }
            }
        }
        Ok(StageReport {
            kind: stage.kind,
            iterations: it,
            termination,
            energy,
            pairs: pairs_count,
            shape_prior_scale: 1.0,
            time_ms: t0.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// Data + prior energy of `state` with `pairs` held fixed.
    fn energy(
        &self,
        state: &FitState,
        pairs: &Pairs,
        layout: &ParamLayout,
        weights: &PriorWeights,
    ) -> Result<f64, FitError> {
        let posed = self.ev.pose(state)?;
        let positions: Vec<DVec3> = pairs
            .vertices
            .iter()
            .map(|&i| self.ev.vertex(&posed, i))
            .collect();
        let priors = prior_residuals(self.ev, &posed, layout, &self.limits, weights);
        Ok(pairs.energy(&positions) + prior_energy(&priors))
    }

    /// Truncated score of a state (module docs).
    fn facing_score(&self, state: &FitState) -> Result<f64, FitError> {
        let (positions, normals) = self.positions_normals(state)?;
        let tau = self.options.facing_tau;
        let cos_max = self.options.max_normal_angle_deg.to_radians().cos();
        let mut total = 0.0;
        for &i in &self.samples {
            let v = positions[i];
            total += match self.scan.tree.nearest(v.as_vec3()) {
                Some(h) if self.scan.normals[h.index].dot(normals[i]) as f64 >= cos_max => {
                    f64::from(h.dist_sq).min(tau * tau)
                }
                _ => tau * tau,
            };
        }
        let pts: Vec<Vec3> = self
            .samples
            .iter()
            .map(|&i| positions[i].as_vec3())
            .collect();
        let tree = KdTree::build(&pts);
        for &k in &self.scan.samples {
            total += match tree.nearest(self.scan.positions[k]) {
                Some(h)
                    if self.scan.normals[k].dot(normals[self.samples[h.index]]) as f64
                        >= cos_max =>
                {
                    f64::from(h.dist_sq).min(tau * tau)
                }
                _ => tau * tau,
            };
        }
        Ok(total / (self.samples.len() + self.scan.samples.len()) as f64)
    }

    /// The start state for a facing (module docs).
    fn initial_state(&self, facing_deg: f64) -> Result<FitState, FitError> {
        let emb = self.ev.model().encoding.embedding();
        let mut pose = emb.canonical_pose();
        if let Some(start) = &self.options.start_rotations {
            for (dst, src) in pose.local_rotations.iter_mut().zip(start).skip(1) {
                if src.is_finite() && src.length() > 0.5 {
                    *dst = src.normalize();
                }
            }
        }
        let q_root = emb.canonical_bone_to_parent[0];
        let turn = DQuat::from_rotation_y(facing_deg.to_radians());
        pose.local_rotations[0] = (q_root.inverse() * turn * q_root).normalize();
        let mut state = FitState {
            pose,
            beta: vec![0.0; self.ev.components()],
        };
        let posed = self.ev.pose(&state)?;
        let verts = self.ev.vertices(&posed);
        let (lo, hi) = bounds(verts.iter().copied());
        let (slo, shi) = bounds(self.scan.positions.iter().map(|p| p.as_dvec3()));
        let shift = DVec3::new(
            0.5 * (slo.x + shi.x) - 0.5 * (lo.x + hi.x),
            slo.y - lo.y,
            0.5 * (slo.z + shi.z) - 0.5 * (lo.z + hi.z),
        );
        state.pose.root_head += shift;
        Ok(state)
    }
}

/// About `k` vertices evenly spaced by surface area: vertex `i` owns a
/// third of each incident triangle's area `a_i`; with the cumulative areas
/// `A_i = Σ_{j<i} a_j` and `A = Σ a`, vertex `i` is kept when the interval
/// `[A_i, A_i + a_i)` holds a point `(s + ½) A / k`, `s` an integer (so a
/// vertex larger than the spacing is kept once).
fn area_samples(positions: &[DVec3], triangles: &[[u32; 3]], k: usize) -> Vec<usize> {
    let mut area = vec![0.0; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let third = (b - a).cross(c - a).length() / 6.0;
        for &i in t {
            area[i as usize] += third;
        }
    }
    let total: f64 = area.iter().sum();
    if !total.is_finite() || total <= 0.0 {
        return strided(positions.len(), k);
    }
    let spacing = total / k.max(1) as f64;
    let mut kept = Vec::with_capacity(k);
    let mut acc = 0.0;
    for (i, a) in area.iter().enumerate() {
        // The next sample point at or after `acc`.
        let next = ((acc / spacing - 0.5).ceil().max(0.0) + 0.5) * spacing;
        if next < acc + a {
            kept.push(i);
        }
        acc += a;
    }
    kept
}

/// Per sampled vertex, the region weight of its dominant bone
/// ([`FitOptions::region_weights`]; 1 when no listed bone is an ancestor).
fn region_weights(ev: &Evaluator<'_>, samples: &[usize], weights: &[(String, f64)]) -> Vec<f64> {
    if weights.is_empty() {
        return Vec::new();
    }
    let enc = ev.model().encoding;
    let names = &enc.embedding().bone_names;
    samples
        .iter()
        .map(|&i| {
            let Some(dominant) = enc
                .weights()
                .vertex(i)
                .iter()
                .max_by(|a, b| a.weight.total_cmp(&b.weight))
                .map(|inf| inf.bone as usize)
            else {
                return 1.0;
            };
            ev.ancestors(dominant)
                .iter()
                .find_map(|&b| {
                    weights
                        .iter()
                        .find(|(n, _)| *n == names[b])
                        .map(|(_, w)| *w)
                })
                .unwrap_or(1.0)
        })
        .collect()
}

fn bounds(points: impl Iterator<Item = DVec3>) -> (DVec3, DVec3) {
    points.fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    )
}

/// Fits `model` to `scan` (a merged booth cloud with normals, world m, +Y
/// up, floor at y = 0) with `options` (module docs). Errors: an empty
/// cloud, missing or wrong-count normals, NaN/∞ values, model parts that
/// disagree, bad options, and a result that is not plausible (scan → model
/// mean above [`FitOptions::plausible_mean`] or inliers below
/// [`FitOptions::plausible_inliers`]).
pub fn fit_body(
    model: &FitModel<'_>,
    scan: &PointCloud,
    options: &FitOptions,
) -> Result<FitResult, FitError> {
    fit_impl(model, scan, options, None)
}

/// Like [`fit_body`] but from a given start state (world m, β in standard
/// deviations, the β count cut or padded to [`FitOptions::components`]):
/// no facing trials, the whole schedule runs from `start` (`facing_deg` is
/// reported as NaN, `facing_scores` empty). For diagnostics (does the fit
/// leave a known-good state?) and for refitting a previous result.
pub fn fit_body_from(
    model: &FitModel<'_>,
    scan: &PointCloud,
    options: &FitOptions,
    start: &FitState,
) -> Result<FitResult, FitError> {
    fit_impl(model, scan, options, Some(start))
}

fn fit_impl(
    model: &FitModel<'_>,
    scan: &PointCloud,
    options: &FitOptions,
    start: Option<&FitState>,
) -> Result<FitResult, FitError> {
    let t0 = Instant::now();
    let normals = check_scan(scan)?;
    check_options(options)?;
    let ev = Evaluator::new(model, options.components)?;
    let emb = model.encoding.embedding();
    let keep = strided(scan.positions.len(), options.scan_points);
    let positions: Vec<Vec3> = keep.iter().map(|&i| scan.positions[i]).collect();
    let scan_normals: Vec<Vec3> = keep
        .iter()
        .map(|&i| normals[i].normalize_or_zero())
        .collect();
    let tree = KdTree::build(&positions);
    let samples_scan = strided(positions.len(), options.scan_samples);
    let free_bones: Vec<usize> = (0..ev.bone_count())
        .filter(|&j| !options.frozen_bones.iter().any(|n| *n == emb.bone_names[j]))
        .collect();
    let samples = if options.area_sampling {
        let mean = ev.vertices(&ev.pose(&FitState {
            pose: emb.canonical_pose(),
            beta: vec![0.0; ev.components()],
        })?);
        area_samples(&mean, model.triangles, options.model_samples)
    } else {
        strided(ev.vertex_count(), options.model_samples)
    };
    let mut problem = Problem {
        ev: &ev,
        scan: ScanData {
            positions,
            normals: scan_normals,
            tree,
            samples: samples_scan,
        },
        sample_weights: region_weights(&ev, &samples, &options.region_weights),
        samples,
        free_bones,
        limits: options.limits.resolve(&emb.bone_names),
        options,
    };
    // Facings: a short first stage from each; keep the best score.
    let first = &options.stages[0];
    let trial = StageOptions {
        iterations: options.facing_iterations.clamp(1, first.iterations),
        anneal: (first.anneal * options.facing_iterations)
            .div_ceil(first.iterations.max(1))
            .max(1),
        ..first.clone()
    };
    let mut best: Option<(f64, f64, FitState)> = None;
    let mut facing_scores = Vec::new();
    if let Some(s) = start {
        let mut beta = s.beta.clone();
        beta.resize(ev.components(), 0.0);
        best = Some((
            f64::NAN,
            f64::NAN,
            FitState {
                pose: s.pose.clone(),
                beta,
            },
        ));
    }
    // The trials on every `facing_subsample`-th sample of both sets.
    let stride = options.facing_subsample.max(1);
    let thinned = (
        thin_samples(&problem.samples, stride).into_owned(),
        thin_samples(&problem.sample_weights, stride).into_owned(),
        thin_samples(&problem.scan.samples, stride).into_owned(),
    );
    let full_samples = std::mem::replace(&mut problem.samples, thinned.0);
    let full_weights = std::mem::replace(&mut problem.sample_weights, thinned.1);
    let full_scan_samples = std::mem::replace(&mut problem.scan.samples, thinned.2);
    // The trials are independent: run concurrently (the inner loops of one
    // trial are too small to fill two cores), then kept in facing order so
    // the choice does not depend on the scheduling.
    let trials: Vec<Result<(f64, f64), FitError>> = if start.is_none() {
        options
            .facings_deg
            .par_iter()
            .map(|&facing| {
                let mut state = problem.initial_state(facing)?;
                problem.run_stage(&mut state, &trial)?;
                Ok((facing, problem.facing_score(&state)?))
            })
            .collect()
    } else {
        Vec::new()
    };
    for t in trials {
        let (facing, score) = t?;
        facing_scores.push((facing, score));
        if best.as_ref().is_none_or(|b| score < b.1) {
            best = Some((facing, score, problem.initial_state(facing)?));
        }
    }
    problem.samples = full_samples;
    problem.sample_weights = full_weights;
    problem.scan.samples = full_scan_samples;
    let problem = problem;
    let Some((facing_deg, _, mut state)) = best else {
        return Err(FitError::Implausible {
            reason: "no facing could be tried".into(),
        });
    };
    let init_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut stages = Vec::with_capacity(options.stages.len());
    let (first_stage, rest) =
        options
            .stages
            .split_first()
            .ok_or_else(|| FitError::Implausible {
                reason: "the schedule has no stage".into(),
            })?;
    stages.push(problem.run_stage(&mut state, first_stage)?);
    let rings = one_rings(ev.vertex_count(), model.triangles);
    let stat_points: Vec<Vec3> = strided(problem.scan.positions.len(), 20_000)
        .into_iter()
        .map(|i| problem.scan.positions[i])
        .collect();
    let shape_scale = options
        .shape_prior_points_ref
        .map_or(1.0, |n_ref| shape_prior_scale(scan.positions.len(), n_ref));
    let mut stats_ms = 0.0;
    let mut scales = vec![rest.first().map_or(1.0, |s| s.kernel_scale)];
    if !rest.is_empty() {
        scales.extend(options.pose_kernel_alternatives.iter().copied());
    }
    // The rest of the schedule runs once per pose-stage kernel scale from
    // the first stage's state; the model → scan mean of each result picks
    // (the full residual statistics are taken for the kept one only).
    // The runs are independent: they run concurrently (on the booth's two
    // cores the fit's inner loops alone keep about 1.5 busy), then are
    // compared in scale order, so the choice does not depend on scheduling.
    type Run = (FitState, Vec<StageReport>, Vec<DVec3>, f64, f64);
    let runs: Vec<Result<Run, FitError>> = scales
        .par_iter()
        .map(|&scale| {
            let mut candidate = state.clone();
            let mut reports = Vec::with_capacity(rest.len());
            for (k, stage) in rest.iter().enumerate() {
                let mut stage = if k == 0 {
                    Cow::Owned(StageOptions {
                        kernel_scale: scale,
                        ..stage.clone()
                    })
                } else {
                    Cow::Borrowed(stage)
                };
                if shape_scale != 1.0 {
                    for p in &mut stage.to_mut().prior {
                        p.shape *= shape_scale;
                    }
                }
                let mut report = problem.run_stage(&mut candidate, &stage)?;
                report.shape_prior_scale = shape_scale;
                reports.push(report);
            }
            let t_stats = Instant::now();
            let positions = ev.vertices(&ev.pose(&candidate)?);
            let score = model_to_scan_mean(&problem.scan.tree, &positions);
            let ms = t_stats.elapsed().as_secs_f64() * 1e3;
            Ok((candidate, reports, positions, score, ms))
        })
        .collect();
    let mut kept: Option<(FitState, Vec<StageReport>, Vec<DVec3>, f64)> = None;
    let mut pose_kernel_scores = Vec::with_capacity(scales.len());
    for (&scale, run) in scales.iter().zip(runs) {
        let (candidate, reports, positions, score, ms) = run?;
        stats_ms += ms;
        pose_kernel_scores.push((scale, score));
        // The lowest score wins; a NaN score never replaces a kept run.
        if kept.as_ref().is_none_or(|k| score < k.3) {
            kept = Some((candidate, reports, positions, score));
        }
    }
    let Some((kept_state, reports, scan_positions, _)) = kept else {
        return Err(FitError::Implausible {
            reason: "no schedule could be run".into(),
        });
    };
    let t_stats = Instant::now();
    let residuals = residual_stats(
        &stat_points,
        &problem.scan.tree,
        &scan_positions,
        model.triangles,
        &rings,
        options.inlier_threshold,
    );
    stats_ms += t_stats.elapsed().as_secs_f64() * 1e3;
    state = kept_state;
    stages.extend(reports);
    let canonical_state = FitState {
        pose: emb.canonical_pose(),
        beta: state.beta.clone(),
    };
    let canonical_positions = ev.vertices(&ev.pose(&canonical_state)?);
    if !(residuals.scan_to_model_mean <= options.plausible_mean
        && residuals.inlier_fraction >= options.plausible_inliers)
    {
        return Err(FitError::Implausible {
            reason: format!(
                "scan → model mean {:.1} mm (bound {:.1} mm), inlier fraction {:.2} within {:.0} mm (bound {:.2})",
                residuals.scan_to_model_mean * 1e3,
                options.plausible_mean * 1e3,
                residuals.inlier_fraction,
                options.inlier_threshold * 1e3,
                options.plausible_inliers
            ),
        });
    }
    let to_mesh = |p: &[DVec3]| {
        TriMesh::new(
            p.iter().map(|v| v.as_vec3()).collect(),
            model.triangles.to_vec(),
        )
    };
    let termination = stages
        .last()
        .map_or(Termination::MaxIterations, |s| s.termination);
    Ok(FitResult {
        beta: state.beta.clone(),
        pose: state.pose.clone(),
        facing_deg,
        facing_scores,
        scan_mesh: to_mesh(&scan_positions),
        canonical_mesh: to_mesh(&canonical_positions),
        residuals,
        stages,
        pose_kernel_scores,
        termination,
        init_ms,
        stats_ms,
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shape_prior_relaxes_only_on_dense_clouds() {
        let r = DEFAULT_SHAPE_PRIOR_POINTS_REF;
        // The demo's six-view 640×480 cloud: (67,000 / 153,808)² = 0.18975…
        let demo = shape_prior_scale(153_808, r);
        assert!((demo - (67_000.0f64 / 153_808.0).powi(2)).abs() < 1e-12);
        assert!((0.189..0.190).contains(&demo), "{demo}");
        // The 320×240 and 160×120 fixtures keep the stage weights.
        assert_eq!(shape_prior_scale(56_855, r), 1.0);
        assert_eq!(shape_prior_scale(11_574, r), 1.0);
        assert_eq!(shape_prior_scale(0, r), 1.0);
        // Never below the floor, however dense.
        assert_eq!(shape_prior_scale(100_000_000, r), SHAPE_PRIOR_MIN_SCALE);
    }
}
