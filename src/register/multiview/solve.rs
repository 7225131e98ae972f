//! The joint Gauss-Newton solve: per iteration every shot's contributing
//! pairs (at least `min_correspondences` inliers) add `Σ w JᵀJ` and
//! `Σ w J r` to one 6(N−1) system over the free cameras (the fixed one's
//! block removed; `+J` for the source view's left update, `−J` for the
//! target's), solved by Cholesky, and every camera's correction Δ (on the
//! left, in world) updated at once. A camera without a contributing pair
//! keeps its correction for that iteration. Coarse to fine over the
//! options' stages, each ended by small updates or small relative changes
//! of fitness and inlier RMSE.

use super::problem::{Problem, Sums};
use super::{AlignmentStats, MultiviewOptions};
use crate::geom::RigidTransform;
use crate::register::Kernel;
use crate::register::icp::{
    NormalEquations, Termination, exp_update, relative_change_small, solve_spd, update_is_small,
};
use nalgebra::DMatrix;

/// One shot of a joint problem: its views and, per view, the index of the
/// camera (unknown) it belongs to.
pub(super) struct Shot<'a> {
    pub(super) problem: Problem<'a>,
    pub(super) cameras: Vec<usize>,
}

impl Shot<'_> {
    /// The shot's views' corrections, picked from the cameras' `deltas`.
    pub(super) fn local(&self, deltas: &[RigidTransform]) -> Vec<RigidTransform> {
        self.cameras.iter().map(|&c| deltas[c]).collect()
    }

    pub(super) fn equations(
        &self,
        deltas: &[RigidTransform],
        distance: f64,
        kernel: &Kernel,
    ) -> Vec<NormalEquations> {
        self.problem
            .pair_equations(&self.local(deltas), distance, kernel)
    }

    /// [`Shot::equations`] with at most `budget` source points per view.
    pub(super) fn equations_budget(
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
pub(super) fn joint_stats(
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
pub(super) struct JointOutcome {
    /// Per camera: the correction applied on the left in world.
    pub(super) deltas: Vec<RigidTransform>,
    pub(super) iterations: usize,
    pub(super) termination: Termination,
}

/// Adds every contributing pair of `eqs` (one shot, cameras `cameras`) to
/// the joint system `h`, `g` over the free cameras' `slot`s, marking the
/// cameras that took part in `constrained`.
pub(super) fn accumulate(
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
pub(super) fn free_slots(n: usize, fixed: usize) -> Vec<Option<usize>> {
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
pub(super) fn solve_joint(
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
