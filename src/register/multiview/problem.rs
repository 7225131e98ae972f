//! The prepared views of one shot as a least-squares problem: a kd-tree per
//! view, the source stride that samples at most the budget of points, the
//! per-point covariances of the plane-to-plane objective, the normal
//! equations of every ordered pair (a, b) under per-view corrections Δ
//! (a's points mapped into b's input frame by `Δ_b⁻¹Δ_a`, residuals in
//! world), and the sums behind [`AlignmentStats`] (distances in m, reported
//! in mm).

use super::{AlignmentStats, MultiviewOptions, Objective, View};
use crate::geom::RigidTransform;
use crate::register::Kernel;
use crate::register::RegisterError;
use crate::register::gicp::{plane_to_plane_equations, point_covariances};
use crate::register::icp::{IcpTarget, NormalEquations, PointToPlane};
use rayon::prelude::*;

/// The views prepared once: trees, strides and options in one place.
pub(super) struct Problem<'a> {
    pub(super) views: &'a [View],
    targets: Vec<IcpTarget<'a>>,
    pub(super) strides: Vec<usize>,
    cos: Option<f64>,
    symmetric: bool,
    /// Per view, per point covariances (plane-to-plane only).
    covariances: Option<Vec<Vec<glam::DMat3>>>,
}

impl Problem<'_> {
    /// The normal equations of every ordered pair (a, b), index a·N + b
    /// (a = b left empty).
    pub(super) fn pair_equations(
        &self,
        deltas: &[RigidTransform],
        distance: f64,
        kernel: &Kernel,
    ) -> Vec<NormalEquations> {
        self.pair_equations_with(deltas, distance, kernel, &self.strides)
    }

    /// Per view, the stride that samples at most `budget` source points.
    pub(super) fn strides_for(&self, budget: usize) -> Vec<usize> {
        self.views
            .iter()
            .map(|v| v.points_world.len().div_ceil(budget.max(1)).max(1))
            .collect()
    }

    /// [`Problem::pair_equations`] with the given per-view source strides.
    pub(super) fn pair_equations_with(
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

    pub(super) fn stats(
        &self,
        eqs: &[NormalEquations],
        distance: f64,
        min: usize,
    ) -> AlignmentStats {
        self.sums(eqs, min).stats(distance)
    }

    /// Inliers, considered points and Σ squared distances over the ordered
    /// pairs with at least `min` inliers (considered: over every pair).
    pub(super) fn sums(&self, eqs: &[NormalEquations], min: usize) -> Sums {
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
    pub(super) fn overlap(&self, a: usize, deltas: &[RigidTransform], distance: f64) -> f64 {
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
pub(super) struct Sums {
    pub(super) inliers: usize,
    pub(super) considered: usize,
    pub(super) sum_dist_sq: f64,
}

impl Sums {
    pub(super) fn add(&mut self, other: Sums) {
        self.inliers += other.inliers;
        self.considered += other.considered;
        self.sum_dist_sq += other.sum_dist_sq;
    }

    pub(super) fn stats(&self, distance: f64) -> AlignmentStats {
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

/// One shot's (prepared) views: kd-trees, strides and covariances.
pub(super) fn build_problem<'a>(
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
