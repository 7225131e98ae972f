//! Distance from points to a triangle mesh's surface: a kd-tree over the
//! vertices finds the nearest vertices, an exact point-triangle test over
//! the triangles around them decides (a local check).
//!
//! When it is exact: the true nearest surface point lies on a triangle that
//! has one of the [`CANDIDATE_VERTICES`] nearest vertices as a corner. That
//! holds for points near a reasonably even mesh (the preview's scan points,
//! millimetres to centimetres off a body of 1-3 cm triangles); far from a
//! mesh with very uneven triangles it can overestimate. (A search that is
//! exact everywhere, testing every vertex within `nearest + longest edge`,
//! visits hundreds of vertices per point on the MakeHuman body, whose
//! longest edge is 6.5 cm: 8 s instead of 0.2 s for 13 380 points on the
//! loaded 2-core machine.) [`brute_force_distance`] is the oracle the tests
//! compare against, also on the MakeHuman body near its surface.

use super::RenderError;
use crate::geom::{KdTree, TriMesh};
use glam::Vec3;
use rayon::prelude::*;

/// Squared distance (m²) from `p` to the triangle (`a`, `b`, `c`) (closest
/// point by Voronoi regions of the vertices, edges and face; degenerate
/// triangles fall back to their edges).
pub fn point_triangle_distance_sq(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let ab = b - a;
    let ac = c - a;
    let n = ab.cross(ac);
    // sin² of the angle at `a` below 1e-10 (or a zero edge): degenerate.
    if n.length_squared() <= 1e-10 * ab.length_squared() * ac.length_squared() {
        return point_segment_distance_sq(p, a, b)
            .min(point_segment_distance_sq(p, b, c))
            .min(point_segment_distance_sq(p, c, a));
    }
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length_squared();
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let t = d1 / (d1 - d3);
        return (p - (a + ab * t)).length_squared();
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let t = d2 / (d2 - d6);
        return (p - (a + ac * t)).length_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * t)).length_squared();
    }
    // Inside the face: distance to the plane.
    let dist = ap.dot(n);
    dist * dist / n.length_squared()
}

/// Squared distance (m²) from `p` to the segment `a`–`b`.
pub fn point_segment_distance_sq(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = b - a;
    let len_sq = ab.length_squared();
    let t = if len_sq > 0.0 {
        ((p - a).dot(ab) / len_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length_squared()
}

/// Distance (m) from `p` to the nearest triangle of `mesh`, trying every
/// triangle (the oracle). Infinity for a mesh without triangles.
pub fn brute_force_distance(mesh: &TriMesh, p: Vec3) -> f32 {
    mesh.triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions.get(i as usize).copied());
            Some(point_triangle_distance_sq(p, a?, b?, c?))
        })
        .fold(f32::INFINITY, f32::min)
        .sqrt()
}

/// Nearest vertices whose triangles [`SurfaceDistance::distance`] tests.
pub const CANDIDATE_VERTICES: usize = 12;

/// Point-to-surface distances against one mesh (built once, queried many
/// times).
pub struct SurfaceDistance<'m> {
    mesh: &'m TriMesh,
    tree: KdTree,
    /// Triangles around each vertex: `vertex_triangles[starts[v]..starts[v + 1]]`.
    starts: Vec<usize>,
    vertex_triangles: Vec<u32>,
    /// Longest triangle edge (m).
    max_edge: f32,
}

impl<'m> SurfaceDistance<'m> {
    /// Indexes `mesh`; errors if it has no triangle or fails
    /// [`TriMesh::validate`].
    pub fn new(mesh: &'m TriMesh) -> Result<SurfaceDistance<'m>, RenderError> {
        super::check_mesh(mesh)?;
        let n = mesh.positions.len();
        let mut counts = vec![0usize; n + 1];
        let mut max_edge_sq = 0f32;
        for tri in &mesh.triangles {
            for k in 0..3 {
                counts[tri[k] as usize + 1] += 1;
                let (p, q) = (
                    mesh.positions[tri[k] as usize],
                    mesh.positions[tri[(k + 1) % 3] as usize],
                );
                max_edge_sq = max_edge_sq.max(p.distance_squared(q));
            }
        }
        for v in 0..n {
            counts[v + 1] += counts[v];
        }
        let starts = counts;
        let mut fill = starts.clone();
        let mut vertex_triangles = vec![0u32; starts[n]];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for &v in tri {
                vertex_triangles[fill[v as usize]] = t as u32;
                fill[v as usize] += 1;
            }
        }
        // Only vertices on a triangle can be nearest to a surface point.
        let tree = KdTree::build(
            &mesh
                .positions
                .iter()
                .enumerate()
                .map(|(v, &p)| {
                    if starts[v + 1] > starts[v] {
                        p
                    } else {
                        Vec3::NAN
                    }
                })
                .collect::<Vec<_>>(),
        );
        Ok(SurfaceDistance {
            mesh,
            tree,
            starts,
            vertex_triangles,
            max_edge: max_edge_sq.sqrt(),
        })
    }

    /// Distance (m) from `p` to the surface: the nearest of the triangles
    /// around the [`CANDIDATE_VERTICES`] vertices nearest to `p`; NaN for a
    /// non-finite `p`. See the module doc for when this is exact.
    pub fn distance(&self, p: Vec3) -> f32 {
        let hits = self.tree.k_nearest(p, CANDIDATE_VERTICES);
        if hits.is_empty() {
            return f32::NAN;
        }
        let mut best_sq = f32::INFINITY;
        for hit in &hits {
            for &t in &self.vertex_triangles[self.starts[hit.index]..self.starts[hit.index + 1]] {
                let [a, b, c] =
                    self.mesh.triangles[t as usize].map(|i| self.mesh.positions[i as usize]);
                best_sq = best_sq.min(point_triangle_distance_sq(p, a, b, c));
            }
        }
        best_sq.sqrt()
    }

    /// Longest triangle edge of the mesh (m).
    pub fn max_edge(&self) -> f32 {
        self.max_edge
    }

    /// [`SurfaceDistance::distance`] for every point (m), in parallel.
    pub fn distances(&self, points: &[Vec3]) -> Vec<f32> {
        points.par_iter().map(|&p| self.distance(p)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_regions_give_the_expected_distances() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        // Above the face.
        let d = point_triangle_distance_sq(Vec3::new(0.2, 0.2, 0.5), a, b, c);
        assert!((d - 0.25).abs() < 1e-6);
        // Beyond vertex b.
        let d = point_triangle_distance_sq(Vec3::new(2.0, 0.0, 0.0), a, b, c);
        assert!((d - 1.0).abs() < 1e-6);
        // Beyond the hypotenuse: distance to (0.5, 0.5, 0).
        let d = point_triangle_distance_sq(Vec3::new(1.0, 1.0, 0.0), a, b, c);
        assert!((d - 0.5).abs() < 1e-6);
        // Degenerate (collinear) triangle: distance to the segment.
        let d =
            point_triangle_distance_sq(Vec3::new(0.5, 1.0, 0.0), a, b, Vec3::new(2.0, 0.0, 0.0));
        assert!((d - 1.0).abs() < 1e-6);
    }
}
