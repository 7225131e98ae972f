//! Pairwise point-to-plane ICP (anchor: Open3D `registration_icp` with
//! `TransformationEstimationPointToPlane`).
//!
//! Per iteration: the source points are mapped by the current estimate
//! `source_to_target`, each finds its nearest target point in a kd-tree built
//! once ([`IcpTarget`]), pairs farther than the stage's
//! `max_correspondence_distance` or whose normals differ by more than
//! `max_normal_angle_deg` are rejected, and the residuals
//! `r = n_t · (T·p_s − p_t)` are linearised for a small left update
//! `T ← exp(ξ)·T`, ξ = (ω, v): `r(ξ) ≈ r + [x × n, n]·ξ` with `x = T·p_s`.
//! The 6×6 normal equations `Σ w JᵀJ ξ = −Σ w J r` (w the [`Kernel`]'s IRLS
//! weight) are solved; the rotation part of ξ is re-orthonormalised through
//! the axis-angle exponential ([`exp_update`]).
//!
//! Convergence, as Open3D but relative as the name says: an iteration ends a
//! stage when both `|Δfitness| ≤ relative_fitness·fitness` and
//! `|Δrmse| ≤ relative_rmse·rmse`, or when the update is below
//! `min_update_rad` and `min_update_m`.

use super::occupancy::Occupancy;
use super::{Kernel, RegisterError};
use crate::geom::{KdTree, PointCloud, RigidTransform};
use glam::{DMat3, DVec3, Vec3};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// Source points per parallel work item; fixed, so sums are the same bytes
/// whatever the thread count.
const CHUNK: usize = 1024;

/// Smallest eigenvalue of the normal matrix, relative to its largest, below
/// which the problem is called degenerate (a plane, a line, a sphere).
pub const DEGENERATE_RATIO: f64 = 1e-10;

/// One step of the coarse-to-fine schedule.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stage {
    /// Correspondences farther than this are rejected (m).
    pub max_correspondence_distance: f64,
    /// Iterations at most in this stage.
    pub max_iterations: usize,
    /// Robust kernel of this stage (its `k` in metres).
    pub kernel: Kernel,
}

/// Settings of [`icp_point_to_plane`].
#[derive(Debug, Clone, PartialEq)]
pub struct IcpOptions {
    /// The schedule, run in order (coarse to fine). Fitness and RMSE of the
    /// result are measured at the last stage's distance.
    pub stages: Vec<Stage>,
    /// Pairs whose normals (when both clouds have them) differ by more than
    /// this are rejected (degrees, in (0, 180]; 180 turns the test off).
    pub max_normal_angle_deg: f64,
    /// Relative fitness change ending a stage (Open3D's default 1e-6).
    pub relative_fitness: f64,
    /// Relative RMSE change ending a stage (Open3D's default 1e-6).
    pub relative_rmse: f64,
    /// An update rotating less than this (rad) …
    pub min_update_rad: f64,
    /// … and translating less than this (m) ends a stage.
    pub min_update_m: f64,
    /// Fewer inlier correspondences than this stops with
    /// [`Termination::TooFewCorrespondences`] (at least 6 are needed for six
    /// unknowns).
    pub min_correspondences: usize,
}

impl IcpOptions {
    /// Open3D's `registration_icp` defaults: one stage of `max_iterations`
    /// at `max_correspondence_distance` (m), L2, no normal test.
    pub fn single(max_correspondence_distance: f64, max_iterations: usize) -> Self {
        IcpOptions {
            stages: vec![Stage {
                max_correspondence_distance,
                max_iterations,
                kernel: Kernel::L2,
            }],
            max_normal_angle_deg: 180.0,
            relative_fitness: 1e-6,
            relative_rmse: 1e-6,
            min_update_rad: 1e-9,
            min_update_m: 1e-9,
            min_correspondences: 6,
        }
    }

    /// Cosine of the normal-angle limit, `None` when the test is off.
    pub(crate) fn cos_max_normal_angle(&self) -> Option<f64> {
        (self.max_normal_angle_deg < 180.0).then(|| self.max_normal_angle_deg.to_radians().cos())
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
            ],
        )
    }
}

/// Checks a schedule, a normal angle and non-negative tolerances.
pub(crate) fn validate_common(
    stages: &[Stage],
    max_normal_angle_deg: f64,
    tolerances: &[(&str, f64)],
) -> Result<(), RegisterError> {
    let bad = |field: String, value: f64, expected| RegisterError::BadOption {
        field,
        value,
        expected,
    };
    if stages.is_empty() {
        return Err(bad("stages".into(), 0.0, "at least one stage"));
    }
    for (i, s) in stages.iter().enumerate() {
        let d = s.max_correspondence_distance;
        if !(d.is_finite() && d > 0.0) {
            return Err(bad(
                format!("stages[{i}].max_correspondence_distance"),
                d,
                "a positive finite distance in metres",
            ));
        }
        if !s.kernel.is_valid() {
            return Err(bad(
                format!("stages[{i}].kernel.k"),
                s.kernel.threshold().unwrap_or(f64::NAN),
                "a positive finite threshold in metres",
            ));
        }
    }
    if !(max_normal_angle_deg > 0.0 && max_normal_angle_deg <= 180.0) {
        return Err(bad(
            "max_normal_angle_deg".into(),
            max_normal_angle_deg,
            "an angle in (0, 180] degrees",
        ));
    }
    for &(name, v) in tolerances {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(name.into(), v, "a non-negative finite number"));
        }
    }
    Ok(())
}

/// Why ICP stopped. Every variant comes with a usable transform: the last
/// estimate before the stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The last stage met its convergence criteria.
    Converged,
    /// The last stage ran out of iterations (the estimate may still be good:
    /// check fitness and RMSE).
    MaxIterations,
    /// Too few correspondences survived the distance/normal tests: the clouds
    /// do not overlap under the estimate. The transform is the last one
    /// that had enough (the initial one if none had).
    TooFewCorrespondences,
    /// The normal equations are (nearly) singular: the geometry does not fix
    /// all six degrees of freedom (a plane slides, a sphere spins). The
    /// transform is the last estimate before the singular solve.
    Degenerate,
}

/// The outcome of [`icp_point_to_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    /// The estimate of `source_to_target`.
    pub transform: RigidTransform,
    /// Inlier correspondences / source points (all source points, finite or
    /// not, as Open3D), at the last stage's distance.
    pub fitness: f64,
    /// RMS point-to-point distance of the inlier correspondences (m).
    pub inlier_rmse: f64,
    /// Number of inlier correspondences.
    pub correspondences: usize,
    /// Gauss-Newton iterations run, over all stages.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

/// A target cloud prepared once: positions, unit normals and a kd-tree.
pub struct IcpTarget<'a> {
    positions: &'a [Vec3],
    normals: &'a [Vec3],
    tree: KdTree,
    /// The occupancy grid of the last distance asked for (stages reuse it).
    occupancy: Mutex<Option<(f64, Arc<Occupancy>)>>,
}

impl<'a> IcpTarget<'a> {
    /// Builds the kd-tree of `target` (positions in m, unit normals
    /// required). `name` is used in errors (`target`, `camera 3`).
    pub fn new(target: &'a PointCloud, name: &str) -> Result<Self, RegisterError> {
        target.validate().or_else(|e| match e {
            // NaN points are allowed: the tree skips them.
            crate::geom::GeomError::NonFinite { .. } => Ok(()),
            source => Err(RegisterError::BadCloud {
                cloud: name.into(),
                source,
            }),
        })?;
        if target.is_empty() {
            return Err(RegisterError::EmptyCloud { cloud: name.into() });
        }
        let Some(normals) = target.normals.as_deref() else {
            return Err(RegisterError::MissingNormals { cloud: name.into() });
        };
        Ok(IcpTarget {
            positions: &target.positions,
            normals,
            tree: KdTree::build(&target.positions),
            occupancy: Mutex::new(None),
        })
    }

    /// The occupancy grid for `max_distance` (m), built once per distance.
    fn occupancy(&self, max_distance: f64) -> Option<Arc<Occupancy>> {
        // A poisoned lock only means another thread panicked while holding
        // a cache entry; the entry itself is always whole.
        let mut cache = self.occupancy.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((d, grid)) = cache.as_ref()
            && *d == max_distance
        {
            return Some(grid.clone());
        }
        let grid = Arc::new(Occupancy::build(self.positions, max_distance)?);
        *cache = Some((max_distance, grid.clone()));
        Some(grid)
    }

    /// The nearest target point to `q` (m, target frame) within
    /// `max_distance` (m): its index and squared distance (m²). Asks the
    /// occupancy grid first, as [`PointToPlane::equations`] does.
    pub(crate) fn nearest_within(&self, q: DVec3, max_distance: f64) -> Option<(usize, f64)> {
        let occupancy = self.occupancy(max_distance)?;
        if !occupancy.may_have_neighbour(q) {
            return None;
        }
        let hit = self.tree.nearest(q.as_vec3())?;
        let d_sq = (q - self.positions[hit.index].as_dvec3()).length_squared();
        (d_sq <= max_distance * max_distance).then_some((hit.index, d_sq))
    }

    /// Target point `index` (m, target frame).
    pub(crate) fn position(&self, index: usize) -> DVec3 {
        self.positions[index].as_dvec3()
    }

    /// The unit normal of target point `index`, `None` if it is not a
    /// finite non-zero vector.
    pub(crate) fn normal(&self, index: usize) -> Option<DVec3> {
        let n = self.normals.get(index)?.as_dvec3();
        let len = n.length();
        (len.is_finite() && len > 0.0).then(|| n / len)
    }

    /// Number of target points in the tree (finite ones).
    pub fn len(&self) -> usize {
        self.tree.len()
    }

    /// Whether no target point is usable.
    pub fn is_empty(&self) -> bool {
        self.tree.is_empty()
    }
}

/// One correspondence search + linearisation (see [`PointToPlane::equations`]).
#[derive(Debug, Clone, Copy)]
pub struct PointToPlane<'s> {
    /// Source positions (m, source frame).
    pub positions: &'s [Vec3],
    /// Source normals (same frame), for the normal-angle test.
    pub normals: Option<&'s [Vec3]>,
    /// Use every `stride`-th source point (≥ 1).
    pub stride: usize,
}

/// The accumulated point-to-plane normal equations of one correspondence
/// pass, in the frame the Jacobians were written in (see
/// [`PointToPlane::equations`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalEquations {
    /// Σ w·JᵀJ (rows/cols: ωx ωy ωz vx vy vz).
    pub jtj: [[f64; 6]; 6],
    /// Σ w·J·r.
    pub jtr: [f64; 6],
    /// Inlier correspondences.
    pub inliers: usize,
    /// Source points looked at (after the stride).
    pub considered: usize,
    /// Σ of squared point-to-point distances of the inliers (m²).
    pub sum_dist_sq: f64,
}

impl Default for NormalEquations {
    fn default() -> Self {
        NormalEquations {
            jtj: [[0.0; 6]; 6],
            jtr: [0.0; 6],
            inliers: 0,
            considered: 0,
            sum_dist_sq: 0.0,
        }
    }
}

impl NormalEquations {
    #[allow(clippy::needless_range_loop)] // upper triangle: b runs from a
    fn add(&mut self, j: [f64; 6], r: f64, w: f64) {
        for a in 0..6 {
            let wja = w * j[a];
            for b in a..6 {
                self.jtj[a][b] += wja * j[b];
            }
            self.jtr[a] += wja * r;
        }
    }

    /// Adds another pass's sums.
    pub fn merge(mut self, other: &NormalEquations) -> NormalEquations {
        for a in 0..6 {
            for b in 0..6 {
                self.jtj[a][b] += other.jtj[a][b];
            }
            self.jtr[a] += other.jtr[a];
        }
        self.inliers += other.inliers;
        self.considered += other.considered;
        self.sum_dist_sq += other.sum_dist_sq;
        self
    }

    /// Fills the lower triangle from the upper one (accumulation writes
    /// only `b ≥ a`).
    fn symmetrised(mut self) -> NormalEquations {
        for a in 0..6 {
            for b in 0..a {
                self.jtj[a][b] = self.jtj[b][a];
            }
        }
        self
    }

    /// RMS point-to-point distance of the inliers (m); 0 without inliers.
    pub fn rmse(&self) -> f64 {
        if self.inliers == 0 {
            0.0
        } else {
            (self.sum_dist_sq / self.inliers as f64).sqrt()
        }
    }

    /// Inliers / points considered; 0 when none was considered.
    pub fn fitness(&self) -> f64 {
        if self.considered == 0 {
            0.0
        } else {
            self.inliers as f64 / self.considered as f64
        }
    }

    /// Solves `JᵀJ ξ = −Jᵀr` for the update ξ = (ω rad, v m); `None` when
    /// the matrix is singular or nearly so ([`DEGENERATE_RATIO`]).
    pub fn solve(&self) -> Option<[f64; 6]> {
        let h = SMatrix::<f64, 6, 6>::from_fn(|a, b| self.jtj[a][b]);
        let g = SVector::<f64, 6>::from_fn(|a, _| -self.jtr[a]);
        let x = solve_spd(DMatrix::from_column_slice(6, 6, h.as_slice()), g.as_slice())?;
        let mut out = [0.0; 6];
        out.copy_from_slice(x.as_slice());
        Some(out)
    }
}

/// Solves the symmetric positive (semi-)definite system `h x = g`; `None` if
/// it is not finite, or its eigenvalue ratio is below [`DEGENERATE_RATIO`].
pub(crate) fn solve_spd(h: DMatrix<f64>, g: &[f64]) -> Option<DVector<f64>> {
    if h.iter().chain(g).any(|v| !v.is_finite()) {
        return None;
    }
    let eig = h.clone().symmetric_eigen();
    let max = eig.eigenvalues.max();
    let min = eig.eigenvalues.min();
    // NaN-safe: a NaN eigenvalue fails `max > 0.0`.
    if max.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || min <= max * DEGENERATE_RATIO {
        return None;
    }
    let chol = h.cholesky()?;
    let x = chol.solve(&DVector::from_column_slice(g));
    x.iter().all(|v| v.is_finite()).then_some(x)
}

impl PointToPlane<'_> {
    /// Correspondences and normal equations of the source mapped by
    /// `source_to_tree` into the target's own frame, with residuals and
    /// Jacobians written in the frame `tree_to_world` maps that frame to
    /// (identity for pairwise ICP; the target view's correction in the
    /// multi-view merge). The Jacobian is that of a left update
    /// `exp(ξ)` of the source's placement in that frame.
    ///
    /// Non-finite source points and target points without a finite normal
    /// never match. `max_distance` in metres; `cos_max_angle` the cosine of
    /// the normal-angle limit (`None`: no test, or the source has no
    /// normals).
    #[allow(clippy::too_many_arguments)]
    pub fn equations(
        &self,
        target: &IcpTarget<'_>,
        source_to_tree: &RigidTransform,
        tree_to_world: &RigidTransform,
        max_distance: f64,
        cos_max_angle: Option<f64>,
        kernel: &Kernel,
    ) -> NormalEquations {
        self.equations_with(
            target,
            source_to_tree,
            tree_to_world,
            max_distance,
            cos_max_angle,
            kernel,
            false,
        )
    }

    /// [`PointToPlane::equations`]; with `symmetric` (and source normals)
    /// the residual's plane normal is the normalised sum of the source's
    /// (mapped) and the target's normal (Rusinkiewicz 2019, "A symmetric
    /// objective function for ICP"), so neither view's normal noise alone
    /// tilts the plane.
    #[allow(clippy::too_many_arguments)]
    pub fn equations_with(
        &self,
        target: &IcpTarget<'_>,
        source_to_tree: &RigidTransform,
        tree_to_world: &RigidTransform,
        max_distance: f64,
        cos_max_angle: Option<f64>,
        kernel: &Kernel,
        symmetric: bool,
    ) -> NormalEquations {
        let stride = self.stride.max(1);
        let count = self.positions.len().div_ceil(stride);
        let max_dist_sq = max_distance * max_distance;
        let cos = cos_max_angle.filter(|_| self.normals.is_some());
        let s2t_r: DMat3 = source_to_tree.rotation;
        let t2w_r: DMat3 = tree_to_world.rotation;
        let Some(occupancy) = target.occupancy(max_distance) else {
            return NormalEquations {
                considered: count,
                ..Default::default()
            };
        };
        let parts: Vec<NormalEquations> = (0..count.div_ceil(CHUNK))
            .into_par_iter()
            .map(|chunk| {
                let mut acc = NormalEquations::default();
                let end = ((chunk + 1) * CHUNK).min(count);
                for k in chunk * CHUNK..end {
                    let i = k * stride;
                    acc.considered += 1;
                    let p = self.positions[i];
                    if !p.is_finite() {
                        continue;
                    }
                    let q = source_to_tree.apply_point_f64(p.as_dvec3());
                    if !occupancy.may_have_neighbour(q) {
                        continue;
                    }
                    let Some(hit) = target.tree.nearest(q.as_vec3()) else {
                        continue;
                    };
                    let y_tree = target.positions[hit.index].as_dvec3();
                    let d_sq = (q - y_tree).length_squared();
                    if d_sq > max_dist_sq {
                        continue;
                    }
                    let n_tree = target.normals[hit.index].as_dvec3();
                    let n_len = n_tree.length();
                    if !(n_len.is_finite() && n_len > 0.0) {
                        continue;
                    }
                    let mut n_tree = n_tree / n_len;
                    if let (Some(cos), Some(normals)) = (cos, self.normals) {
                        let ns = s2t_r * normals[i].as_dvec3();
                        let len = ns.length();
                        if !(len > 0.0 && ns.dot(n_tree) >= cos * len) {
                            continue;
                        }
                    }
                    if let (true, Some(normals)) = (symmetric, self.normals) {
                        let ns = s2t_r * normals[i].as_dvec3();
                        let len = ns.length();
                        if len > 0.0 {
                            let sum = ns / len + n_tree;
                            let sum_len = sum.length();
                            if sum_len > 1e-6 {
                                n_tree = sum / sum_len;
                            }
                        }
                    }
                    let x = tree_to_world.apply_point_f64(q);
                    let y = tree_to_world.apply_point_f64(y_tree);
                    let n = t2w_r * n_tree;
                    let r = n.dot(x - y);
                    let w = kernel.weight(r);
                    let c = x.cross(n);
                    acc.add([c.x, c.y, c.z, n.x, n.y, n.z], r, w);
                    acc.inliers += 1;
                    acc.sum_dist_sq += d_sq;
                }
                acc
            })
            .collect();
        parts
            .iter()
            .fold(NormalEquations::default(), |a, b| a.merge(b))
            .symmetrised()
    }
}

/// The rigid transform of an update ξ = (ω rad, v m): rotation
/// `exp([ω]×)` (axis-angle, so exactly orthonormal), translation `v`.
pub fn exp_update(xi: &[f64; 6]) -> RigidTransform {
    let w = DVec3::new(xi[0], xi[1], xi[2]);
    let v = DVec3::new(xi[3], xi[4], xi[5]);
    let angle = w.length();
    let rotation = if angle > 0.0 {
        DMat3::from_axis_angle(w / angle, angle)
    } else {
        DMat3::IDENTITY
    };
    RigidTransform::new(rotation, v)
}

/// Whether an update is below both step limits.
pub(crate) fn update_is_small(xi: &[f64], min_rad: f64, min_m: f64) -> bool {
    let w = DVec3::new(xi[0], xi[1], xi[2]).length();
    let v = DVec3::new(xi[3], xi[4], xi[5]).length();
    w <= min_rad && v <= min_m
}

/// Whether fitness and RMSE changed by at most the relative tolerances.
pub(crate) fn relative_change_small(
    prev: (f64, f64),
    cur: (f64, f64),
    rel_fitness: f64,
    rel_rmse: f64,
) -> bool {
    (cur.0 - prev.0).abs() <= rel_fitness * cur.0.abs()
        && (cur.1 - prev.1).abs() <= rel_rmse * cur.1.abs()
}

/// Point-to-plane ICP of `source` onto `target` (module docs), starting from
/// `init` (`source_to_target`). The target needs normals; source normals, if
/// present, enable the normal-angle test.
///
/// Errors: an empty source or target, a target without normals, attribute
/// arrays of the wrong length, or an invalid option. Everything else
/// (NaN points, no overlap, a plane) is a result with its [`Termination`].
pub fn icp_point_to_plane(
    source: &PointCloud,
    target: &PointCloud,
    init: &RigidTransform,
    options: &IcpOptions,
) -> Result<IcpResult, RegisterError> {
    options.validate()?;
    if source.is_empty() {
        return Err(RegisterError::EmptyCloud {
            cloud: "source".into(),
        });
    }
    if let Some(n) = &source.normals
        && n.len() != source.len()
    {
        return Err(RegisterError::BadCloud {
            cloud: "source".into(),
            source: crate::geom::GeomError::AttributeLength {
                attribute: "normals",
                got: n.len(),
                expected: source.len(),
            },
        });
    }
    let target = IcpTarget::new(target, "target")?;
    let p2p = PointToPlane {
        positions: &source.positions,
        normals: source.normals.as_deref(),
        stride: 1,
    };
    let cos = options.cos_max_normal_angle();
    let total = source.len() as f64;
    let mut transform = *init;
    let mut iterations = 0;
    let mut termination = Termination::MaxIterations;
    let mut last = NormalEquations::default();
    'stages: for stage in &options.stages {
        let eq = |t: &RigidTransform| {
            p2p.equations(
                &target,
                t,
                &RigidTransform::IDENTITY,
                stage.max_correspondence_distance,
                cos,
                &stage.kernel,
            )
        };
        last = eq(&transform);
        if last.inliers < options.min_correspondences {
            termination = Termination::TooFewCorrespondences;
            break 'stages;
        }
        termination = Termination::MaxIterations;
        let mut prev = (last.inliers as f64 / total, last.rmse());
        for _ in 0..stage.max_iterations {
            let Some(xi) = last.solve() else {
                termination = Termination::Degenerate;
                break 'stages;
            };
            let next = exp_update(&xi).compose(&transform);
            let next_eq = eq(&next);
            iterations += 1;
            if next_eq.inliers < options.min_correspondences {
                termination = Termination::TooFewCorrespondences;
                break 'stages;
            }
            transform = next;
            last = next_eq;
            let cur = (last.inliers as f64 / total, last.rmse());
            if update_is_small(&xi, options.min_update_rad, options.min_update_m)
                || relative_change_small(prev, cur, options.relative_fitness, options.relative_rmse)
            {
                termination = Termination::Converged;
                break;
            }
            prev = cur;
        }
    }
    Ok(IcpResult {
        transform,
        fitness: last.inliers as f64 / total,
        inlier_rmse: last.rmse(),
        correspondences: last.inliers,
        iterations,
        termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `n` points on the ellipsoid x²/a² + y²/b² + z²/c² = 1 (m) with
    /// exact outward normals: three distinct axes fix all six degrees of
    /// freedom.
    fn ellipsoid(seed: u64, n: usize) -> PointCloud {
        let (a, b, c) = (0.3f32, 0.2, 0.12);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut positions = Vec::with_capacity(n);
        let mut normals = Vec::with_capacity(n);
        while positions.len() < n {
            let d = Vec3::new(
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            );
            let len = d.length();
            if !(0.1..=1.0).contains(&len) {
                continue;
            }
            let d = d / len;
            let p = Vec3::new(a * d.x, b * d.y, c * d.z);
            positions.push(p);
            normals.push(Vec3::new(p.x / (a * a), p.y / (b * b), p.z / (c * c)).normalize());
        }
        let mut cloud = PointCloud::from_positions(positions);
        cloud.normals = Some(normals);
        cloud
    }

    fn truth() -> RigidTransform {
        RigidTransform::from_axis_angle(
            DVec3::new(0.3, -1.0, 0.5),
            4f64.to_radians(),
            DVec3::new(0.015, -0.01, 0.02),
        )
    }

    /// The source is the target moved by `truth()⁻¹`, so `truth()` maps it
    /// back.
    fn moved(target: &PointCloud) -> PointCloud {
        let mut source = target.clone();
        source.transform(&truth().inverse());
        source
    }

    fn error(a: &RigidTransform, b: &RigidTransform) -> (f64, f64) {
        a.difference(b)
    }

    #[test]
    fn known_transform_is_recovered_to_1e6() {
        let target = ellipsoid(1, 4000);
        let mut source = moved(&target);
        // NaN points never match and count in the fitness denominator.
        source.positions.push(Vec3::NAN);
        source.normals.as_mut().unwrap().push(Vec3::Z);
        let result = icp_point_to_plane(
            &source,
            &target,
            &RigidTransform::IDENTITY,
            &IcpOptions::single(0.1, 50),
        )
        .unwrap();
        let (angle, dist) = error(&result.transform, &truth());
        eprintln!("{result:?}: error {angle:e} rad, {dist:e} m");
        assert!(angle < 1e-6 && dist < 1e-6, "{angle} rad {dist} m");
        assert_eq!(result.termination, Termination::Converged);
        assert_eq!(result.correspondences, 4000);
        assert!((result.fitness - 4000.0 / 4001.0).abs() < 1e-12);
        assert!(result.inlier_rmse < 1e-6, "{}", result.inlier_rmse);
        assert!(result.iterations >= 2 && result.iterations < 50);
    }

    #[test]
    fn tukey_ignores_gross_outliers_that_bias_l2() {
        let target = ellipsoid(2, 4000);
        let mut source = moved(&target);
        // 20 % of the points, all on one side, pushed 3 cm outwards (in the
        // source frame): inside the 5 cm gate, far beyond Tukey's 1 cm.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let normals = source.normals.clone().unwrap();
        let mut moved_count = 0;
        for (p, n) in source.positions.iter_mut().zip(&normals) {
            if n.x > 0.0 && rng.random_range(0.0f32..1.0) < 0.45 && moved_count < 800 {
                *p += *n * 0.03;
                moved_count += 1;
            }
        }
        assert_eq!(moved_count, 800);
        let init = exp_update(&[0.005, -0.005, 0.0, 0.003, 0.0, -0.002]).compose(&truth());
        let run = |kernel| {
            let mut options = IcpOptions::single(0.05, 60);
            options.stages[0].kernel = kernel;
            icp_point_to_plane(&source, &target, &init, &options).unwrap()
        };
        let l2 = run(Kernel::L2);
        let tukey = run(Kernel::Tukey { k: 0.01 });
        let (l2_angle, l2_dist) = error(&l2.transform, &truth());
        let (t_angle, t_dist) = error(&tukey.transform, &truth());
        eprintln!("L2: {l2_angle:e} rad {l2_dist:e} m; Tukey: {t_angle:e} rad {t_dist:e} m");
        assert!(l2_dist > 2e-3, "the outliers must bias L2: {l2_dist}");
        assert!(t_angle < 1e-5 && t_dist < 1e-5, "{t_angle} {t_dist}");
    }

    #[test]
    fn every_termination_is_reachable() {
        let target = ellipsoid(4, 2000);
        let source = moved(&target);
        // MaxIterations: one iteration cannot converge from 4°.
        let r = icp_point_to_plane(
            &source,
            &target,
            &RigidTransform::IDENTITY,
            &IcpOptions::single(0.1, 1),
        )
        .unwrap();
        assert_eq!(
            (r.termination, r.iterations),
            (Termination::MaxIterations, 1)
        );
        // TooFewCorrespondences: one metre apart, 5 cm gate; the initial
        // transform is returned.
        let far = RigidTransform::new(DMat3::IDENTITY, DVec3::new(1.0, 0.0, 0.0));
        let r = icp_point_to_plane(&source, &target, &far, &IcpOptions::single(0.05, 30)).unwrap();
        assert_eq!(r.termination, Termination::TooFewCorrespondences);
        assert_eq!((r.transform, r.iterations, r.correspondences), (far, 0, 0));
        // Degenerate: a plane slides in itself.
        let plane: Vec<Vec3> = (0..400)
            .map(|i| Vec3::new((i % 20) as f32 * 0.01, (i / 20) as f32 * 0.01, 0.0))
            .collect();
        let mut flat = PointCloud::from_positions(plane);
        flat.normals = Some(vec![Vec3::Z; 400]);
        let r = icp_point_to_plane(
            &flat,
            &flat,
            &RigidTransform::IDENTITY,
            &IcpOptions::single(0.05, 30),
        )
        .unwrap();
        assert_eq!(r.termination, Termination::Degenerate);
        assert_eq!(r.transform, RigidTransform::IDENTITY);
        // The normal test alone can reject every pair: flipped normals.
        let mut flipped = source.clone();
        for n in flipped.normals.as_mut().unwrap() {
            *n = -*n;
        }
        let mut options = IcpOptions::single(0.1, 30);
        options.max_normal_angle_deg = 60.0;
        let r = icp_point_to_plane(&flipped, &target, &truth(), &options).unwrap();
        assert_eq!(r.termination, Termination::TooFewCorrespondences);
    }

    #[test]
    fn bad_inputs_are_errors_that_name_the_field() {
        let target = ellipsoid(5, 100);
        let id = RigidTransform::IDENTITY;
        let opts = IcpOptions::single(0.05, 10);
        let empty = PointCloud::default();
        let e = icp_point_to_plane(&empty, &target, &id, &opts).unwrap_err();
        assert_eq!(
            e.to_string(),
            "source cloud is empty: expected at least one point"
        );
        let bare = PointCloud::from_positions(target.positions.clone());
        let e = icp_point_to_plane(&target, &bare, &id, &opts).unwrap_err();
        assert!(
            e.to_string().starts_with("target cloud has no normals"),
            "{e}"
        );
        let mut bad = opts.clone();
        bad.stages.push(Stage {
            max_correspondence_distance: f64::NAN,
            max_iterations: 3,
            kernel: Kernel::L2,
        });
        let e = icp_point_to_plane(&target, &target, &id, &bad).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("registration option stages[1].max_correspondence_distance is NaN"),
            "{e}"
        );
        let mut bad = opts.clone();
        bad.stages[0].kernel = Kernel::Huber { k: -1.0 };
        let e = icp_point_to_plane(&target, &target, &id, &bad).unwrap_err();
        assert!(e.to_string().contains("stages[0].kernel.k is -1"), "{e}");
        let mut short = target.clone();
        short.normals.as_mut().unwrap().pop();
        let e = icp_point_to_plane(&short, &target, &id, &opts).unwrap_err();
        assert!(
            e.to_string().contains("source cloud") && e.to_string().contains("normals"),
            "{e}"
        );
        use crate::error::Classify;
        assert_eq!(e.class(), crate::ErrorClass::BadInput);
    }

    #[test]
    fn exp_update_is_orthonormal_and_first_order() {
        let xi = [0.02, -0.01, 0.03, 0.1, 0.2, -0.3];
        let t = exp_update(&xi);
        assert!(crate::geom::orthonormality_error(&t.rotation) < 1e-15);
        let p = DVec3::new(0.4, -0.2, 1.0);
        let lin = p + DVec3::new(xi[0], xi[1], xi[2]).cross(p) + DVec3::new(xi[3], xi[4], xi[5]);
        // Second-order difference: |ω|²·|p| ≈ 1.4e-3 · 1.1.
        assert!((t.apply_point_f64(p) - lin).length() < 2e-3);
        assert_eq!(exp_update(&[0.0; 6]), RigidTransform::IDENTITY);
    }
}
