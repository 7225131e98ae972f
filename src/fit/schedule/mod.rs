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

mod facing;
mod floor;
mod limbs;
mod options;
mod result;
mod start;

pub use facing::{RETRY_APART_DEG, wrap_deg};
use facing::{accept, facing_trials, with_retries};
use options::check_options;
pub use options::{
    DEFAULT_SHAPE_PRIOR_POINTS_REF, FEET_AGREEMENT_DEG, FEET_UNRELIABLE_DEG, FitOptions,
    LIMB_SECOND_LOOK_GAIN, RunScore, SECOND_LOOK_ITERATIONS, SHAPE_PRIOR_MIN_SCALE, StageKind,
    StageOptions,
};
pub use result::{
    Attempt, AttemptCause, FitResult, LimbChoice, RunReport, StageReport, Termination, fit_score,
};

use super::FitModel;
use super::check::{CheckInput, PartLabels, ResidualBound, feet_shown, self_check};
use super::correspond::{PairOptions, Pairs, ScanData, make_pairs_with};
use super::error::FitError;
use super::evidence::{FEET_HIGH_M, feet_facing};
use super::jacobian::{Evaluator, FitState, ParamLayout};
use super::lm::{add_priors, damped_step, data_normal_equations};
use super::prior::{AxisRanges, PriorWeights, prior_energy, prior_residuals};
use super::stats::{model_to_scan_mean, one_rings, residual_stats, vertex_normals};
use crate::geom::{KdTree, PointCloud, TriMesh};
use crate::register::Kernel;
use glam::{DQuat, DVec3, Vec3};
use rayon::prelude::*;
use std::borrow::Cow;
use std::time::Instant;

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
    /// β of every start state.
    start_beta: Vec<f64>,
    samples: Vec<usize>,
    sample_weights: Vec<f64>,
    free_bones: Vec<usize>,
    limits: Vec<AxisRanges>,
    /// `w_floor` of the floor term ([`floor`]); 0 when it is off.
    floor_weight: f64,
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
            let floor = self.floor_contact(&posed, &positions, &layout);
            let floor_vertex = floor.as_ref().map(|(i, _)| *i);
            if let Some((_, r)) = &floor {
                add_priors(&mut ne, std::slice::from_ref(r));
            }
            let e0 = e_data
                + prior_energy(&priors)
                + floor.as_ref().map_or(0.0, |(_, r)| r.value * r.value);
            let mut accepted = None;
            for _ in 0..8 {
                let Some(step) = damped_step(&ne, lambda) else {
                    lambda *= 10.0;
                    continue;
                };
                let cand = self.ev.apply_step(state, &posed, &layout, step.as_slice());
                let e1 = self
                    .energy(&cand, &pairs, &layout, &weights, floor_vertex)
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
        floor_vertex: Option<usize>,
    ) -> Result<f64, FitError> {
        let posed = self.ev.pose(state)?;
        let positions: Vec<DVec3> = pairs
            .vertices
            .iter()
            .map(|&i| self.ev.vertex(&posed, i))
            .collect();
        let priors = prior_residuals(self.ev, &posed, layout, &self.limits, weights);
        Ok(pairs.energy(&positions)
            + prior_energy(&priors)
            + self.floor_energy(&posed, floor_vertex))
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
            beta: self.start_beta.clone(),
        };
        let posed = self.ev.pose(&state)?;
        let verts = self.ev.vertices(&posed);
        let (lo, hi) = bounds(verts.iter().copied());
        let (slo, shi) = bounds(self.scan.positions.iter().map(|p| p.as_dvec3()));
        // In x and z the scan's extent above the feet band, trimmed to its
        // 1st-99th percentiles: flying pixels and floor remnants spread
        // tens of centimetres around the feet (a time-of-flight camera's
        // multipath) and would move the start off the body.
        let (cx, cz) = trimmed_centre(&self.scan.positions, FEET_HIGH_M)
            .unwrap_or((0.5 * (slo.x + shi.x), 0.5 * (slo.z + shi.z)));
        let shift = DVec3::new(
            cx - 0.5 * (lo.x + hi.x),
            slo.y - lo.y,
            cz - 0.5 * (lo.z + hi.z),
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

/// The midpoints in x and z of the 1st and 99th percentiles of the points
/// higher than `above` (m); `None` with fewer than 100 such points.
fn trimmed_centre(points: &[Vec3], above: f64) -> Option<(f64, f64)> {
    let (mut xs, mut zs): (Vec<f64>, Vec<f64>) = points
        .iter()
        .filter(|p| p.is_finite() && f64::from(p.y) > above)
        .map(|p| (f64::from(p.x), f64::from(p.z)))
        .unzip();
    if xs.len() < 100 {
        return None;
    }
    let mid = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let n = v.len() - 1;
        0.5 * (v[n / 100] + v[n - n / 100])
    };
    Some((mid(&mut xs), mid(&mut zs)))
}

fn bounds(points: impl Iterator<Item = DVec3>) -> (DVec3, DVec3) {
    points.fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    )
}

/// Fits `model` to `scan` (a merged booth cloud with normals, world m, +Y
/// up, floor at y = 0) with `options` (module docs), self-checks the result
/// ([`crate::fit::check`]) and fits again from other facings when a check
/// fails or the facing is in doubt ([`facing`]). Errors: an empty cloud,
/// missing or wrong-count normals, NaN/∞ values, model parts that
/// disagree, bad options, and [`FitError::Rejected`] when no fit passes
/// every check ([`fit_body_inspect`] returns the best of them).
pub fn fit_body(
    model: &FitModel<'_>,
    scan: &PointCloud,
    options: &FitOptions,
) -> Result<FitResult, FitError> {
    accept(fit_body_inspect(model, scan, options)?)
}

/// [`fit_body`] without the refusal: when no fit passes every check, the
/// best one (lowest [`fit_score`]) is returned with `checks.passed` false,
/// for a caller that shows the operator what was found and then refuses it
/// (the replay's diagnostic folder).
pub fn fit_body_inspect(
    model: &FitModel<'_>,
    scan: &PointCloud,
    options: &FitOptions,
) -> Result<FitResult, FitError> {
    let first = fit_impl(model, scan, options, None, None)?;
    with_retries(first, options, |facing| {
        fit_impl(model, scan, options, None, Some(facing))
    })
}

/// Like [`fit_body`] but from a given start state (world m, β in standard
/// deviations, the β count cut or padded to [`FitOptions::components`]):
/// no facing trials and no retries, the whole schedule runs from `start`
/// (`facing_deg` is reported as NaN, `facing_scores` empty). For diagnostics
/// (does the fit leave a known-good state?) and for refitting a previous
/// result.
pub fn fit_body_from(
    model: &FitModel<'_>,
    scan: &PointCloud,
    options: &FitOptions,
    start: &FitState,
) -> Result<FitResult, FitError> {
    accept(fit_impl(model, scan, options, Some(start), None)?)
}

/// The fit from the facing trials, from `start` (no trials), or from the one
/// `forced` facing (degrees from +Z; a retry: the feet's evidence is still
/// taken, for the checks).
fn fit_impl(
    model: &FitModel<'_>,
    scan: &PointCloud,
    options: &FitOptions,
    start: Option<&FitState>,
    forced: Option<f64>,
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
        start_beta: vec![0.0; ev.components()],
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
        floor_weight: if feet_shown(&scan.positions) {
            options.floor_weight
        } else {
            0.0
        },
        options,
    };
    if options.stature_start && start.is_none() {
        problem.start_beta = problem.stature_start_beta()?;
    }
    let facing_evidence = if options.facing_evidence {
        feet_facing(&scan.positions, 0.0)
    } else {
        None
    };
    // Feet that disagree (one foot turned out, a foot off the floor) give a
    // wider fan of trials.
    let facings = match forced {
        Some(f) => vec![f],
        None => facing_trials(
            facing_evidence.as_ref(),
            options.facing_spread_deg,
            &options.facings_deg,
            options.front_deg,
        ),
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
        facings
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
    let unsearched = state.clone();
    let limb_search = if options.limb_search && start.is_none() {
        problem.search_limbs(&mut state)?
    } else {
        Vec::new()
    };
    let rings = one_rings(ev.vertex_count(), model.triangles);
    let stat_points: Vec<Vec3> = strided(problem.scan.positions.len(), 20_000)
        .into_iter()
        .map(|i| problem.scan.positions[i])
        .collect();
    let shape_scale = options
        .shape_prior_points_ref
        .map_or(1.0, |n_ref| shape_prior_scale(scan.positions.len(), n_ref));
    let mut stats_ms = 0.0;
    // The runs: (start, pose-stage kernel scale, whether the start is the
    // limb search's). The searched start with the stage's own scale and each
    // alternative scale; and, when the search moved a limb, the start before
    // it with the stage's own scale (a limb held close to the trunk can fool
    // the search's score; the full fit decides).
    let own_scale = rest.first().map_or(1.0, |s| s.kernel_scale);
    let mut starts: Vec<(&FitState, f64, bool)> =
        vec![(&state, own_scale, !limb_search.is_empty())];
    if !rest.is_empty() {
        starts.extend(
            options
                .pose_kernel_alternatives
                .iter()
                .map(|&k| (&state, k, !limb_search.is_empty())),
        );
    }
    let limbs_moved = limb_search
        .iter()
        .any(|c| c.abduction_deg != 0.0 || c.flexion_deg != 0.0 || c.bend_deg != 0.0);
    if limbs_moved && options.keep_unsearched_run && !rest.is_empty() {
        starts.push((&unsearched, own_scale, false));
    }
    // The rest of the schedule runs once per pose-stage kernel scale from
    // the first stage's state; the model → scan mean of each result picks
    // (the full residual statistics are taken for the kept one only).
    // The runs are independent: they run concurrently (on the booth's two
    // cores the fit's inner loops alone keep about 1.5 busy), then are
    // compared in scale order, so the choice does not depend on scheduling.
    type Run = (
        FitState,
        Vec<StageReport>,
        Vec<LimbChoice>,
        Vec<DVec3>,
        f64,
        f64,
    );
    let runs: Vec<Result<Run, FitError>> = starts
        .par_iter()
        .map(|&(from, scale, _)| {
            let mut candidate = from.clone();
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
            // A second look at the limbs with the fitted shape: a limb the
            // first search could not place on a body of the start shape (a
            // heavy trunk, a stride) is searched again; when it moves, the
            // last stage runs again from there.
            let mut second_look = Vec::new();
            if options.limb_second_look
                && options.limb_search
                && start.is_none()
                && let Some(last) = rest.last()
            {
                let mut moved = candidate.clone();
                let choices = problem.search_limbs(&mut moved)?;
                if choices
                    .iter()
                    .any(|c| c.score_after < (1.0 - LIMB_SECOND_LOOK_GAIN) * c.score_before)
                {
                    let mut stage = StageOptions {
                        iterations: last.iterations.min(SECOND_LOOK_ITERATIONS),
                        anneal: last.anneal.clamp(1, SECOND_LOOK_ITERATIONS / 3),
                        max_dist: [last.max_dist[0].max(0.06), last.max_dist[1]],
                        ..last.clone()
                    };
                    for p in &mut stage.prior {
                        p.shape *= shape_scale;
                    }
                    candidate = moved;
                    let mut report = problem.run_stage(&mut candidate, &stage)?;
                    report.shape_prior_scale = shape_scale;
                    reports.push(report);
                    second_look = choices;
                }
            }
            let t_stats = Instant::now();
            let positions = ev.vertices(&ev.pose(&candidate)?);
            let score = match options.run_score {
                RunScore::ModelToScan => model_to_scan_mean(&problem.scan.tree, &positions),
                RunScore::Truncated => problem.facing_score(&candidate)?,
            };
            let ms = t_stats.elapsed().as_secs_f64() * 1e3;
            Ok((candidate, reports, second_look, positions, score, ms))
        })
        .collect();
    type Kept = (FitState, Vec<StageReport>, Vec<LimbChoice>, Vec<DVec3>, f64);
    let mut kept: Option<Kept> = None;
    let mut pose_kernel_scores = Vec::with_capacity(starts.len());
    let mut run_reports = Vec::with_capacity(starts.len());
    for (&(_, scale, searched), run) in starts.iter().zip(runs) {
        let (candidate, reports, second_look, positions, score, ms) = run?;
        stats_ms += ms;
        pose_kernel_scores.push((scale, score));
        run_reports.push(RunReport {
            kernel_scale: scale,
            limb_searched: searched,
            score,
        });
        // The lowest score wins; a NaN score never replaces a kept run.
        if kept.as_ref().is_none_or(|k| score < k.4) {
            kept = Some((candidate, reports, second_look, positions, score));
        }
    }
    let Some((kept_state, reports, second_look, scan_positions, _)) = kept else {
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
    let t_check = Instant::now();
    let labels = PartLabels::new(model);
    let mut checks = self_check(
        &CheckInput {
            scan: &scan.positions,
            tree: &problem.scan.tree,
            posed: &scan_positions,
            canonical: &canonical_positions,
            residuals: &residuals,
            feet: facing_evidence.as_ref(),
            labels: &labels,
        },
        ResidualBound {
            mean: options.plausible_mean,
            inliers: options.plausible_inliers,
        },
        &options.checks,
    );
    checks.time_ms = t_check.elapsed().as_secs_f64() * 1e3;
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
        facing_evidence,
        start_beta: problem.start_beta.clone(),
        limb_search,
        limb_second_look: second_look,
        scan_mesh: to_mesh(&scan_positions),
        canonical_mesh: to_mesh(&canonical_positions),
        residuals,
        checks,
        attempts: Vec::new(),
        stages,
        pose_kernel_scores,
        runs: run_reports,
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
