//! Normals of a cloud from elsewhere: which way is out, and normals made
//! where a cloud has none.
//!
//! Outward is judged locally: the body's parts are convex in cross-section
//! (torso, limbs, head), so the centroid of the points within a radius `r`
//! of a point lies inside the body, and the outward normal `n` at `p` has
//! `(p − c)·n > 0`. `r` is 4 % of the cloud's largest extent (7 cm for a
//! 1.7 m person), large enough that the centroid's offset (the sagitta,
//! about r²/4R on a limb of radius R: 5-12 mm) stands above sensor noise.
//! In the concave folds (armpits, crotch, between the buttocks) the rule
//! errs; estimated normals are therefore smoothed by a vote: a normal that
//! disagrees in sign with most of its neighbours' is flipped, twice.
//!
//! Estimation: per point the plane of its [`NEIGHBOURS`] nearest points
//! (the eigenvector of the smallest eigenvalue of their covariance).

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::geom::KdTree;

/// A cloud whose share of outward normals is below this has them inward.
pub const INWARD_BELOW: f64 = 0.3;
/// Points whose plane gives an estimated normal.
pub const NEIGHBOURS: usize = 16;
/// Points sampled to judge a cloud's normals.
const SAMPLE: usize = 4000;
/// The outward test's radius as a share of the cloud's largest extent.
const RADIUS_SHARE: f64 = 0.04;

fn radius(points: &[Vec3]) -> f32 {
    let (lo, hi) = points
        .iter()
        .filter(|p| p.is_finite())
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    ((hi - lo).max_element() as f64 * RADIUS_SHARE) as f32
}

/// `Some(true)` when `n` at `points[i]` points outward by the local rule
/// (module docs), `None` when the neighbourhood cannot tell.
fn outward_at(tree: &KdTree, points: &[Vec3], i: usize, n: Vec3, r: f32) -> Option<bool> {
    let p = points[i];
    let near = tree.within_radius(p, r);
    if near.len() < 8 {
        return None;
    }
    let c = near
        .iter()
        .map(|m| points[m.index].as_dvec3())
        .sum::<DVec3>()
        / near.len() as f64;
    let d = (p.as_dvec3() - c).dot(n.as_dvec3());
    (d.abs() > 1e-4 * f64::from(r)).then_some(d > 0.0)
}

/// The share of `normals` (one per point) that point outward, judged on a
/// spread sample of at most 4,000 points (module docs). 1 when it cannot be
/// judged (too few points).
pub fn outward_share(points: &[Vec3], normals: &[Vec3]) -> f64 {
    if points.len() != normals.len() || points.is_empty() {
        return 1.0;
    }
    let tree = KdTree::build(points);
    let r = radius(points);
    let step = points.len().div_ceil(SAMPLE).max(1);
    let votes: Vec<bool> = (0..points.len())
        .into_par_iter()
        .step_by(step)
        .filter_map(|i| outward_at(&tree, points, i, normals[i], r))
        .collect();
    if votes.is_empty() {
        return 1.0;
    }
    votes.iter().filter(|&&v| v).count() as f64 / votes.len() as f64
}

/// A unit normal per point, estimated and oriented outward (module docs).
/// A point whose neighbours are degenerate (fewer than three, or all on a
/// line) gets the direction away from the cloud's centroid.
pub fn estimate_outward(points: &[Vec3]) -> Vec<Vec3> {
    let tree = KdTree::build(points);
    let r = radius(points);
    let finite: Vec<DVec3> = points
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| p.as_dvec3())
        .collect();
    let centre = finite.iter().copied().sum::<DVec3>() / finite.len().max(1) as f64;
    let mut normals: Vec<Vec3> = points
        .par_iter()
        .enumerate()
        .map(|(i, &p)| {
            let away = (p.as_dvec3() - centre).try_normalize().unwrap_or(DVec3::Y);
            let n = plane_normal(&tree, points, p).unwrap_or(away).as_vec3();
            match outward_at(&tree, points, i, n, r) {
                Some(false) => -n,
                Some(true) => n,
                None if n.as_dvec3().dot(away) < 0.0 => -n,
                None => n,
            }
        })
        .collect();
    for _ in 0..2 {
        let snapshot = normals.clone();
        normals
            .par_iter_mut()
            .zip(points.par_iter())
            .for_each(|(n, &p)| {
                let agree: f32 = tree
                    .k_nearest(p, NEIGHBOURS)
                    .iter()
                    .map(|m| snapshot[m.index].dot(*n).signum())
                    .sum();
                if agree < 0.0 {
                    *n = -*n;
                }
            });
    }
    normals
}

/// The normal of the plane through the [`NEIGHBOURS`] points nearest `p`.
fn plane_normal(tree: &KdTree, points: &[Vec3], p: Vec3) -> Option<DVec3> {
    let near = tree.k_nearest(p, NEIGHBOURS);
    if near.len() < 3 {
        return None;
    }
    let q: Vec<DVec3> = near.iter().map(|m| points[m.index].as_dvec3()).collect();
    let mean = q.iter().copied().sum::<DVec3>() / q.len() as f64;
    let mut c = nalgebra::Matrix3::<f64>::zeros();
    for x in &q {
        let d = nalgebra::Vector3::new(x.x - mean.x, x.y - mean.y, x.z - mean.z);
        c += d * d.transpose();
    }
    let eig = c.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    // A line (two tiny eigenvalues) has no plane.
    if eig.eigenvalues[order[1]] <= 1e-12 {
        return None;
    }
    let v = eig.eigenvectors.column(order[0]);
    DVec3::new(v[0], v[1], v[2]).try_normalize()
}
