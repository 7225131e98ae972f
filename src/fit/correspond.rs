//! Correspondences in both directions, robust weights, and the data energy
//! as one quadratic form per model vertex.
//!
//! - **model → scan**: each sampled model vertex `v` (normal `n_m`) pairs
//!   with its nearest scan point `q` (normal `n_s`); residual `n_s·(v − q)`.
//! - **scan → model**: each sampled scan point `s` (normal `n_s`) pairs with
//!   the nearest sampled model vertex `v` (normal `n_m`); residual
//!   `n_m·(v − s)`. These pull model parts that have scan data but that no
//!   model vertex reaches (a limb off to the side); the model → scan pairs
//!   alone would let a partial view drag the surface.
//!
//! Pairs are pruned by distance (`|v − q| > max_dist`) and normal angle
//! (`n_m·n_s < cos max_normal_angle`), and weighted by the robust kernel of
//! the point-to-plane residual. Each pair `c` adds `w_c [(n_c·(v − q_c))² +
//! λ_pt |v − q_c|²] / (σ² N)` (`N` the number of queries, σ the residual
//! scale) to its vertex's quadratic form `E_i(v) = vᵀ S v − 2 hᵀ v + k`, so
//! the data energy for any trial position of the vertices is exact with the
//! pairs held fixed.

use crate::geom::KdTree;
use crate::register::Kernel;
use glam::{DMat3, DVec3, Vec3};
use rayon::prelude::*;

/// How pairs are made and weighted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairOptions {
    /// Pairs farther apart are dropped (m).
    pub max_dist: f64,
    /// Pairs whose normals differ more are dropped (degrees).
    pub max_normal_angle_deg: f64,
    /// Robust kernel of the point-to-plane residual (m).
    pub kernel: Kernel,
    /// `λ_pt`: weight of the point-to-point term beside point-to-plane.
    pub point_weight: f64,
    /// Residual scale σ (m).
    pub sigma: f64,
    /// Weight of the scan → model pairs relative to the model → scan ones.
    pub scan_to_model_weight: f64,
}

/// The scan, prepared once: points, normals, a kd-tree, and the points used
/// for scan → model queries.
pub struct ScanData {
    /// Points (world m).
    pub positions: Vec<Vec3>,
    /// Unit normals.
    pub normals: Vec<Vec3>,
    /// kd-tree over `positions`.
    pub tree: KdTree,
    /// Indices into `positions` queried scan → model.
    pub samples: Vec<usize>,
}

/// `E(v) = vᵀ S v − 2 hᵀ v + k` of one vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadric {
    /// Symmetric 3 × 3.
    pub s: DMat3,
    /// Linear part.
    pub h: DVec3,
    /// Constant.
    pub k: f64,
}

impl Quadric {
    const ZERO: Quadric = Quadric {
        s: DMat3::ZERO,
        h: DVec3::ZERO,
        k: 0.0,
    };

    fn add(&mut self, weight: f64, n: DVec3, point_weight: f64, q: DVec3) {
        let a = DMat3::from_cols(n * n.x, n * n.y, n * n.z)
            + DMat3::from_diagonal(DVec3::splat(point_weight));
        let a = weight * a;
        let aq = a * q;
        self.s += a;
        self.h += aq;
        self.k += q.dot(aq);
    }

    /// The energy at `v`.
    pub fn energy(&self, v: DVec3) -> f64 {
        v.dot(self.s * v) - 2.0 * self.h.dot(v) + self.k
    }

    /// Half the gradient at `v`: `S v − h`.
    pub fn half_gradient(&self, v: DVec3) -> DVec3 {
        self.s * v - self.h
    }
}

/// The pairs of one outer iteration, folded into per-vertex quadrics.
#[derive(Debug, Clone)]
pub struct Pairs {
    /// Model vertices with at least one pair (body vertex index).
    pub vertices: Vec<usize>,
    /// Their quadrics.
    pub quadrics: Vec<Quadric>,
    /// Inlier pairs model → scan.
    pub model_to_scan: usize,
    /// Inlier pairs scan → model.
    pub scan_to_model: usize,
    /// Queries made (model samples + scan samples).
    pub queries: usize,
}

impl Pairs {
    /// Data energy with the vertices at `positions` (indexed like
    /// `vertices`).
    pub fn energy(&self, positions: &[DVec3]) -> f64 {
        self.quadrics
            .iter()
            .zip(positions)
            .map(|(q, v)| q.energy(*v))
            .sum()
    }
}

/// Makes the pairs (module docs) for the sampled model vertices `samples`
/// (body vertex indices) with all body vertices at `positions` and unit
/// normals `normals` (world). `sample_weights` (indexed like `samples`;
/// empty: all 1) multiplies every pair of a sampled vertex, in both
/// directions (region weights of the data term).
pub fn make_pairs(
    samples: &[usize],
    sample_weights: &[f64],
    positions: &[DVec3],
    normals: &[Vec3],
    scan: &ScanData,
    options: &PairOptions,
) -> Pairs {
    make_pairs_with(
        samples,
        sample_weights,
        positions,
        normals,
        scan,
        &scan.samples,
        options,
    )
}

/// [`make_pairs`] querying scan → model from the scan points `scan_samples`
/// (indices into `scan.positions`) instead of `scan.samples`.
pub fn make_pairs_with(
    samples: &[usize],
    sample_weights: &[f64],
    positions: &[DVec3],
    normals: &[Vec3],
    scan: &ScanData,
    scan_samples: &[usize],
    options: &PairOptions,
) -> Pairs {
    let cos_max = options.max_normal_angle_deg.to_radians().cos();
    let max_sq = options.max_dist * options.max_dist;
    let queries = samples.len() + scan_samples.len();
    let norm = 1.0 / (options.sigma * options.sigma * queries.max(1) as f64);
    let mut quadrics = vec![Quadric::ZERO; samples.len()];
    let mut used = vec![false; samples.len()];
    // model → scan
    let m2s: Vec<Option<(f64, DVec3, DVec3)>> = samples
        .par_iter()
        .map(|&i| {
            let v = positions[i];
            let hit = scan.tree.nearest(v.as_vec3())?;
            if f64::from(hit.dist_sq) > max_sq {
                return None;
            }
            let ns = scan.normals[hit.index].as_dvec3();
            if ns.dot(normals[i].as_dvec3()) < cos_max {
                return None;
            }
            let q = scan.positions[hit.index].as_dvec3();
            let w = options.kernel.weight(ns.dot(v - q));
            (w > 0.0).then_some((w, ns, q))
        })
        .collect();
    let region = |slot: usize| sample_weights.get(slot).copied().unwrap_or(1.0);
    let mut model_to_scan = 0;
    for (slot, pair) in m2s.into_iter().enumerate() {
        if let Some((w, n, q)) = pair {
            quadrics[slot].add(w * norm * region(slot), n, options.point_weight, q);
            used[slot] = true;
            model_to_scan += 1;
        }
    }
    // scan → model
    let sample_points: Vec<Vec3> = samples.iter().map(|&i| positions[i].as_vec3()).collect();
    let model_tree = KdTree::build(&sample_points);
    let s2m: Vec<Option<(usize, f64, DVec3, DVec3)>> = scan_samples
        .par_iter()
        .map(|&k| {
            let s = scan.positions[k];
            let hit = model_tree.nearest(s)?;
            if f64::from(hit.dist_sq) > max_sq {
                return None;
            }
            let i = samples[hit.index];
            let nm = normals[i].as_dvec3();
            if nm.dot(scan.normals[k].as_dvec3()) < cos_max {
                return None;
            }
            let sd = s.as_dvec3();
            let w = options.kernel.weight(nm.dot(positions[i] - sd));
            (w > 0.0).then_some((hit.index, w, nm, sd))
        })
        .collect();
    let mut scan_to_model = 0;
    for (slot, w, n, s) in s2m.into_iter().flatten() {
        quadrics[slot].add(
            w * norm * options.scan_to_model_weight * region(slot),
            n,
            options.point_weight,
            s,
        );
        used[slot] = true;
        scan_to_model += 1;
    }
    let mut vertices = Vec::new();
    let mut kept = Vec::new();
    for ((slot, q), u) in quadrics.into_iter().enumerate().zip(used) {
        if u {
            vertices.push(samples[slot]);
            kept.push(q);
        }
    }
    Pairs {
        vertices,
        quadrics: kept,
        model_to_scan,
        scan_to_model,
        queries,
    }
}
