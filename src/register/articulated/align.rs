//! [`ArticulatedIcp::align`]: the outer iterations of the articulated ICP.
//! Per stage and iteration: the template skinned at the current pose,
//! template → target pairs (the nearest target point of every
//! `vertex_stride`-th vertex) and optionally target → template pairs, both
//! pruned by distance (m) and normal angle; then Levenberg-Marquardt steps
//! on the stage's free unknowns until the energy drops, and the stage ended
//! by a small relative energy change.

use super::gauss_newton::solve_damped;
use super::{
    ArticulatedError, ArticulatedFit, ArticulatedIcp, ArticulatedIteration, ArticulatedPose,
    ArticulatedStage, Pair,
};
use crate::geom::{KdTree, PointCloud};
use glam::Vec3;
use rayon::prelude::*;

impl ArticulatedIcp {
    /// Poses the template to `target` (m, with unit normals) from `init`
    /// (`None`: [`ArticulatedIcp::initial_pose`]).
    pub fn align(
        &self,
        target: &PointCloud,
        init: Option<&ArticulatedPose>,
    ) -> Result<ArticulatedFit, ArticulatedError> {
        let normals = target
            .normals
            .as_ref()
            .ok_or_else(|| ArticulatedError::Input {
                field: "target.normals".into(),
                problem: "the target cloud has no normals; point-to-plane needs them".into(),
            })?;
        if normals.len() != target.positions.len() {
            return Err(ArticulatedError::Input {
                field: "target.normals".into(),
                problem: format!(
                    "{} normals for {} points",
                    normals.len(),
                    target.positions.len()
                ),
            });
        }
        if target.positions.is_empty() {
            return Err(ArticulatedError::Input {
                field: "target.positions".into(),
                problem: "the target cloud is empty".into(),
            });
        }
        let mut pose = match init {
            Some(p) => {
                self.check_pose(p)?;
                p.clone()
            }
            None => self.initial_pose(&target.positions),
        };
        let tree = KdTree::build(&target.positions);
        let cos_max = self.options.max_normal_angle_deg.to_radians().cos();
        let mut iterations = Vec::new();
        let mut mu = 1e-4;
        for (s, stage) in self.options.stages.iter().enumerate() {
            let active = self.active_mask(stage);
            let mut last_energy = f64::INFINITY;
            for _ in 0..stage.iterations {
                let t0 = std::time::Instant::now();
                let fk = self.forward_kinematics(&pose);
                let (posed, posed_normals) = self.skin(&fk);
                let posed_f: Vec<Vec3> = posed.iter().map(|p| p.as_vec3()).collect();
                let max_sq = (stage.max_distance_m * stage.max_distance_m) as f32;
                // Template → target.
                let seekers: Vec<Vec3> = posed_f
                    .iter()
                    .step_by(stage.vertex_stride)
                    .copied()
                    .collect();
                let hits = tree.nearest_batch(&seekers);
                let mut pairs: Vec<Pair> = Vec::with_capacity(seekers.len());
                let mut dist_sum = 0.0;
                for (q, hit) in hits.iter().enumerate() {
                    let i = q * stage.vertex_stride;
                    let Some(h) = hit else { continue };
                    let n = normals[h.index].as_dvec3();
                    if h.dist_sq <= max_sq && n.dot(posed_normals[i]) >= cos_max {
                        dist_sum += f64::from(h.dist_sq).sqrt();
                        pairs.push(Pair {
                            vertex: i,
                            target: target.positions[h.index].as_dvec3(),
                            normal: n,
                            weight: 1.0,
                        });
                    }
                }
                let forward_kept = pairs.len();
                if forward_kept == 0 {
                    break;
                }
                for p in &mut pairs {
                    p.weight = 1.0 / forward_kept as f64;
                }
                // Target → template.
                let mut reverse_kept = 0;
                if self.options.reverse_correspondences && self.options.reverse_weight > 0.0 {
                    let vtree = KdTree::build(&posed_f);
                    let n_target = target.positions.len();
                    let mut stride = self.options.reverse_stride;
                    if self.options.max_reverse_points > 0 {
                        stride = stride.max(n_target.div_ceil(self.options.max_reverse_points));
                    }
                    let queries: Vec<usize> = (0..n_target).step_by(stride).collect();
                    let rev: Vec<Option<Pair>> = queries
                        .par_iter()
                        .map(|&q| {
                            let h = vtree.nearest(target.positions[q])?;
                            let n = normals[q].as_dvec3();
                            (h.dist_sq <= max_sq && n.dot(posed_normals[h.index]) >= cos_max).then(
                                || Pair {
                                    vertex: h.index,
                                    target: target.positions[q].as_dvec3(),
                                    normal: n,
                                    weight: 1.0,
                                },
                            )
                        })
                        .collect();
                    let rev: Vec<Pair> = rev.into_iter().flatten().collect();
                    reverse_kept = rev.len();
                    let w = self.options.reverse_weight / reverse_kept.max(1) as f64;
                    pairs.extend(rev.into_iter().map(|p| Pair { weight: w, ..p }));
                }
                let nn_time = t0.elapsed();
                let t1 = std::time::Instant::now();
                let (jtj, jtr) = self.normal_equations(&pose, &fk, &posed, &pairs, &active);
                let jacobian_time = t1.elapsed();
                let t2 = std::time::Instant::now();
                let energy_before = self.energy(&pose, &pairs, &active);
                // Levenberg-Marquardt: raise the damping until the energy drops.
                let mut accepted = None;
                for _ in 0..6 {
                    let Some(step) = solve_damped(&jtj, &jtr, &active, mu) else {
                        mu *= 10.0;
                        continue;
                    };
                    let candidate = self.apply_step(&pose, &fk, &step);
                    let e = self.energy(&candidate, &pairs, &active);
                    if e < energy_before {
                        accepted = Some((candidate, e));
                        mu = (mu / 3.0).max(1e-9);
                        break;
                    }
                    mu *= 10.0;
                }
                let energy = match accepted {
                    Some((candidate, e)) => {
                        pose = candidate;
                        e
                    }
                    None => energy_before,
                };
                iterations.push(ArticulatedIteration {
                    stage: s,
                    forward_kept,
                    reverse_kept,
                    energy,
                    mean_distance_m: dist_sum / forward_kept as f64,
                    nn_time,
                    jacobian_time,
                    solve_time: t2.elapsed(),
                });
                let converged = (last_energy - energy).abs() <= self.options.tolerance * energy;
                last_energy = energy;
                if converged {
                    break;
                }
            }
        }
        let vertices = self.posed_vertices(&pose)?;
        Ok(ArticulatedFit {
            vertices,
            pose,
            iterations,
        })
    }

    /// Which unknowns are free in `stage`.
    fn active_mask(&self, stage: &ArticulatedStage) -> Vec<bool> {
        let mut active = vec![false; self.unknowns()];
        active[..3].fill(true);
        for k in 0..self.heads.len() {
            let free = k == 0
                || match &stage.free_bones {
                    None => true,
                    Some(list) => list.iter().any(|n| *n == self.names[k]),
                };
            let base = 3 + 4 * k;
            if free {
                active[base..base + 3].fill(true);
            }
            active[base + 3] = k == 0 || (free && stage.scales && self.options.bone_scales);
        }
        active
    }
}
