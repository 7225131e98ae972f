//! Closed triangle meshes of analytic shapes, the tessellated counterparts of
//! [`crate::synth::analytic::Shape`] for renderer tests and benchmarks.
//!
//! Triangles are counter-clockwise seen from outside (outward normals), as
//! [`TriMesh`] expects.

use crate::geom::TriMesh;
use glam::Vec3;
use std::collections::HashMap;

/// An icosphere: the regular icosahedron with each triangle split into four
/// `subdivisions` times, every vertex pushed onto the sphere. It has
/// `20·4^subdivisions` triangles and `10·4^subdivisions + 2` vertices; its
/// edges are about `1.05·radius / 2^subdivisions` long. Use
/// [`max_chord_deviation`] for the exact distance between its faces and the
/// sphere.
pub fn icosphere(center: Vec3, radius: f32, subdivisions: u32) -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut unit: Vec<glam::DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| glam::DVec3::new(x, y, z).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut midpoints: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(triangles.len() * 4);
        let mut midpoint = |a: u32, b: u32, unit: &mut Vec<glam::DVec3>| -> u32 {
            let key = (a.min(b), a.max(b));
            *midpoints.entry(key).or_insert_with(|| {
                let m = (unit[a as usize] + unit[b as usize]).normalize();
                unit.push(m);
                (unit.len() - 1) as u32
            })
        };
        for &[a, b, c] in &triangles {
            let ab = midpoint(a, b, &mut unit);
            let bc = midpoint(b, c, &mut unit);
            let ca = midpoint(c, a, &mut unit);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    let r = f64::from(radius);
    let c = center.as_dvec3();
    let positions = unit.iter().map(|&p| (c + p * r).as_vec3()).collect();
    TriMesh::new(positions, triangles)
}

/// A capsule around the segment `a`–`b` (m): an icosphere of `radius` cut at
/// its equator perpendicular to the segment, the two halves moved to `a` and
/// `b`, the equator band stretched between them. Closed, with the triangle
/// count of `icosphere(.., subdivisions)`. The cylinder is approximated by the
/// stretched band, whose cross-section is the icosphere's equator polygon.
pub fn capsule(a: Vec3, b: Vec3, radius: f32, subdivisions: u32) -> TriMesh {
    let mut mesh = icosphere(Vec3::ZERO, radius, subdivisions);
    let axis = b - a;
    let len = axis.length();
    let dir = if len > 0.0 { axis / len } else { Vec3::Y };
    // Rotate the sphere's +Y onto the segment direction, then move each half.
    let rotation = glam::Quat::from_rotation_arc(Vec3::Y, dir);
    for p in &mut mesh.positions {
        let side = p.y;
        let q = rotation * *p;
        *p = if side >= 0.0 { q + b } else { q + a };
    }
    mesh
}

/// The largest distance between a face of `mesh` and the sphere of
/// `radius` around `center` it approximates (m), assuming every vertex lies
/// on that sphere: for a face with circumradius ρ the gap at its
/// circumcentre is `radius − sqrt(radius² − ρ²)` (≈ ρ²/(2·radius); ≈
/// e²/(6·radius) for an equilateral face of edge e).
pub fn max_chord_deviation(mesh: &TriMesh, radius: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for tri in &mesh.triangles {
        let [Some(a), Some(b), Some(c)] = tri.map(|i| mesh.positions.get(i as usize)) else {
            continue;
        };
        let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
        let (la, lb, lc) = ((b - c).length(), (c - a).length(), (a - b).length());
        let twice_area = (b - a).cross(c - a).length();
        if twice_area <= 0.0 {
            continue;
        }
        let rho = la * lb * lc / (2.0 * twice_area);
        let gap = radius - (radius * radius - rho * rho).max(0.0).sqrt();
        worst = worst.max(gap);
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_counts_and_radius() {
        let m = icosphere(Vec3::new(0.0, 1.0, 0.0), 0.5, 3);
        assert_eq!(m.triangles.len(), 20 * 64);
        assert_eq!(m.positions.len(), 10 * 64 + 2);
        m.validate().unwrap();
        for p in &m.positions {
            assert!(((*p - Vec3::new(0.0, 1.0, 0.0)).length() - 0.5).abs() < 1e-6);
        }
        // Outward winding: every face normal points away from the centre.
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.dot(a - Vec3::new(0.0, 1.0, 0.0)) > 0.0);
        }
        // Closed: area close to the sphere's 4πr² (within the chord error).
        let sphere_area = 4.0 * std::f64::consts::PI * 0.25;
        assert!((m.area() - sphere_area).abs() / sphere_area < 0.01);
    }

    #[test]
    fn chord_deviation_matches_brute_force_sampling_and_shrinks_quadratically() {
        // Brute force: the deepest point of every face over a dense barycentric
        // grid (the circumcentre is inside these acute faces).
        let m = icosphere(Vec3::ZERO, 0.3, 2);
        let mut deepest: f64 = 0.0;
        let steps = 60;
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize].as_dvec3());
            for i in 0..=steps {
                for j in 0..=(steps - i) {
                    let (l1, l2) = (i as f64 / steps as f64, j as f64 / steps as f64);
                    let p = a + (b - a) * l1 + (c - a) * l2;
                    deepest = deepest.max(0.3 - p.length());
                }
            }
        }
        let dev = max_chord_deviation(&m, 0.3);
        assert!(
            dev >= deepest - 1e-7 && dev < deepest * 1.01,
            "{dev} vs {deepest}"
        );
        // Halving the edges quarters the gap (e²/r scaling).
        let d4 = max_chord_deviation(&icosphere(Vec3::ZERO, 0.3, 4), 0.3);
        let d5 = max_chord_deviation(&icosphere(Vec3::ZERO, 0.3, 5), 0.3);
        assert!((d4 / d5 - 4.0).abs() < 0.1, "{d4} / {d5}");
    }
}
