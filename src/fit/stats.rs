//! Residual statistics of a fitted mesh against the scan, and the geometry
//! they need (vertex normals, point-to-triangle distance).
//!
//! Scan → model distance of a point: the exact distance to the triangles
//! around its nearest mesh vertex (the one-ring; exact unless the closest
//! triangle touches none of the nearest vertex's, which on a body mesh with
//! ~1 cm edges only happens far from the surface). Model → scan distance of
//! a vertex: the distance to its nearest scan point (unseen regions such as
//! the soles count with their full distance).

use crate::geom::KdTree;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;

/// Residuals of a fit (m).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ResidualStats {
    /// Scan points measured (an even subsample of the cloud).
    pub scan_points: usize,
    /// Mean scan → model distance (m).
    pub scan_to_model_mean: f64,
    /// Median scan → model distance (m).
    pub scan_to_model_median: f64,
    /// 95th percentile scan → model distance (m).
    pub scan_to_model_p95: f64,
    /// Fraction of scan points within `inlier_threshold` of the mesh.
    pub inlier_fraction: f64,
    /// The inlier threshold (m).
    pub inlier_threshold: f64,
    /// Mean model → scan distance over all body vertices (m).
    pub model_to_scan_mean: f64,
    /// Median model → scan distance (m).
    pub model_to_scan_median: f64,
    /// 95th percentile model → scan distance (m).
    pub model_to_scan_p95: f64,
}

/// Area-weighted unit vertex normals of a mesh (f64 positions, world).
/// Vertices on no triangle get +Y.
pub fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![DVec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let (Some(pa), Some(pb), Some(pc)) = (positions.get(a), positions.get(b), positions.get(c))
        else {
            continue;
        };
        let n = (*pb - *pa).cross(*pc - *pa);
        acc[a] += n;
        acc[b] += n;
        acc[c] += n;
    }
    acc.into_iter()
        .map(|n| n.normalize_or(DVec3::Y).as_vec3())
        .collect()
}

/// Distance from `p` to the triangle `(a, b, c)` (m).
pub fn point_triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    // Closest point by Voronoi regions of the triangle (vertices, edges,
    // face), from the barycentric conditions.
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + v * ab)).length();
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + w * ac)).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + w * (c - b))).length();
    }
    let denom = va + vb + vc;
    if denom.abs() < 1e-300 {
        // Degenerate triangle: the nearest of its corners.
        return ap.length().min(bp.length()).min(cp.length());
    }
    let v = vb / denom;
    let w = vc / denom;
    (p - (a + ab * v + ac * w)).length()
}

/// Triangles around each vertex.
pub fn one_rings(vertex_count: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut rings = vec![Vec::new(); vertex_count];
    for (t, tri) in triangles.iter().enumerate() {
        for &i in tri {
            if let Some(r) = rings.get_mut(i as usize) {
                r.push(t as u32);
            }
        }
    }
    rings
}

/// Distances (m) from each of `points` to the mesh (module docs).
pub fn point_mesh_distances(
    points: &[Vec3],
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    rings: &[Vec<u32>],
) -> Vec<f64> {
    let verts: Vec<Vec3> = positions.iter().map(|p| p.as_vec3()).collect();
    let tree = KdTree::build(&verts);
    points
        .par_iter()
        .map(|p| {
            let Some(hit) = tree.nearest(*p) else {
                return f64::INFINITY;
            };
            let q = p.as_dvec3();
            let mut best = positions[hit.index].distance(q);
            for &t in &rings[hit.index] {
                let [a, b, c] = triangles[t as usize].map(|i| positions[i as usize]);
                best = best.min(point_triangle_distance(q, a, b, c));
            }
            best
        })
        .collect()
}

/// Mean, median and 95th percentile of `values` (0 for none).
pub fn summary(values: &mut [f64]) -> (f64, f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let at = |q: f64| values[((q * (n - 1) as f64).round() as usize).min(n - 1)];
    (mean, at(0.5), at(0.95))
}

/// Distance (m) from each model vertex (`positions`) to its nearest scan
/// point in `scan_tree` (∞ when the tree is empty).
fn model_to_scan_distances(scan_tree: &KdTree, positions: &[DVec3]) -> Vec<f64> {
    positions
        .par_iter()
        .map(|v| {
            scan_tree
                .nearest(v.as_vec3())
                .map_or(f64::INFINITY, |h| f64::from(h.dist_sq).sqrt())
        })
        .collect()
}

/// [`ResidualStats::model_to_scan_mean`] alone (the same value as
/// [`residual_stats`] gives, summed in the same order), for comparing fits.
pub fn model_to_scan_mean(scan_tree: &KdTree, positions: &[DVec3]) -> f64 {
    summary(&mut model_to_scan_distances(scan_tree, positions)).0
}

/// The statistics of mesh (`positions`, `triangles`, `rings`) against the
/// scan points `scan` (a subsample) and the scan kd-tree `scan_tree`.
pub fn residual_stats(
    scan: &[Vec3],
    scan_tree: &KdTree,
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    rings: &[Vec<u32>],
    inlier_threshold: f64,
) -> ResidualStats {
    let mut s2m = point_mesh_distances(scan, positions, triangles, rings);
    let inliers = s2m.iter().filter(|d| **d <= inlier_threshold).count();
    let (s_mean, s_med, s_p95) = summary(&mut s2m);
    let mut m2s = model_to_scan_distances(scan_tree, positions);
    let (m_mean, m_med, m_p95) = summary(&mut m2s);
    ResidualStats {
        scan_points: scan.len(),
        scan_to_model_mean: s_mean,
        scan_to_model_median: s_med,
        scan_to_model_p95: s_p95,
        inlier_fraction: if scan.is_empty() {
            0.0
        } else {
            inliers as f64 / scan.len() as f64
        },
        inlier_threshold,
        model_to_scan_mean: m_mean,
        model_to_scan_median: m_med,
        model_to_scan_p95: m_p95,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force oracle: the minimum over a dense barycentric grid.
    #[test]
    fn point_triangle_distance_matches_a_dense_sampling() {
        let a = DVec3::new(0.0, 0.0, 0.0);
        let b = DVec3::new(1.0, 0.2, 0.0);
        let c = DVec3::new(0.3, 1.0, 0.1);
        let probes = [
            DVec3::new(0.4, 0.4, 0.5),
            DVec3::new(-1.0, -1.0, 0.0),
            DVec3::new(2.0, 0.0, 0.3),
            DVec3::new(0.5, -0.5, -0.2),
            DVec3::new(0.2, 2.0, 0.0),
            DVec3::new(0.8, 0.8, 0.0),
        ];
        let n = 400;
        for p in probes {
            let mut best = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                    best = best.min((a + u * (b - a) + v * (c - a)).distance(p));
                }
            }
            let d = point_triangle_distance(p, a, b, c);
            assert!(d <= best + 1e-12 && best - d < 5e-3, "{p}: {d} vs {best}");
        }
    }

    #[test]
    fn summary_of_known_values() {
        let mut v: Vec<f64> = (0..=100).map(f64::from).collect();
        let (mean, median, p95) = summary(&mut v);
        assert_eq!((mean, median, p95), (50.0, 50.0, 95.0));
    }
}
