use super::{Aabb, GeomError, RigidTransform};
use glam::Vec3;

/// An indexed triangle mesh in metres, counter-clockwise triangles seen from
/// outside (outward normals by the right-hand rule).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions (m).
    pub positions: Vec<Vec3>,
    /// Optional per-vertex unit normals.
    pub normals: Option<Vec<Vec3>>,
    /// Optional per-vertex RGB colours.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// A mesh from positions and triangles, without attributes.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        TriMesh {
            positions,
            triangles,
            ..Default::default()
        }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Checks attribute lengths, finite coordinates and triangle indices.
    pub fn validate(&self) -> Result<(), GeomError> {
        let n = self.positions.len();
        for (attribute, len) in [
            ("normals", self.normals.as_ref().map(Vec::len)),
            ("colors", self.colors.as_ref().map(Vec::len)),
        ] {
            if let Some(got) = len.filter(|&l| l != n) {
                return Err(GeomError::AttributeLength {
                    attribute,
                    got,
                    expected: n,
                });
            }
        }
        if let Some((count, first)) = super::non_finite(&self.positions) {
            return Err(GeomError::NonFinite { count, first });
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(GeomError::IndexOutOfRange {
                    triangle: t,
                    index,
                    vertex_count: n,
                });
            }
        }
        Ok(())
    }

    /// Bounding box of the vertices.
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(&self.positions)
    }

    /// Area-weighted vertex normals (the sum of the adjacent triangles'
    /// cross products, normalised). Vertices on no triangle get zero.
    /// Indices must be valid ([`TriMesh::validate`]); invalid ones are skipped.
    pub fn vertex_normals(&self) -> Vec<Vec3> {
        let mut acc = vec![Vec3::ZERO; self.positions.len()];
        for tri in &self.triangles {
            let [a, b, c] = tri.map(|i| i as usize);
            let (Some(pa), Some(pb), Some(pc)) = (
                self.positions.get(a),
                self.positions.get(b),
                self.positions.get(c),
            ) else {
                continue;
            };
            let n = (*pb - *pa).cross(*pc - *pa);
            acc[a] += n;
            acc[b] += n;
            acc[c] += n;
        }
        acc.into_iter().map(|n| n.normalize_or_zero()).collect()
    }

    /// Total surface area (m²).
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| self.positions.get(i as usize).copied());
                Some((b? - a?).cross(c? - a?).length() as f64 * 0.5)
            })
            .sum()
    }

    /// Signed volume enclosed by the triangles (m³), by the divergence
    /// theorem: `Σ a·(b × c) / 6` over the triangles, accumulated in f64.
    /// Positive for a closed mesh with outward (counter-clockwise seen from
    /// outside) triangles; meaningless for an open one. Invalid indices are
    /// skipped.
    pub fn enclosed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| self.positions.get(i as usize).map(|p| p.as_dvec3()));
                Some(a?.dot(b?.cross(c?)) / 6.0)
            })
            .sum()
    }

    /// Applies a rigid transform to positions and normals, in place.
    pub fn transform(&mut self, t: &RigidTransform) {
        for p in &mut self.positions {
            *p = t.apply_point(*p);
        }
        if let Some(normals) = &mut self.normals {
            for n in normals {
                *n = t.apply_vector(*n);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> TriMesh {
        TriMesh::new(
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn normals_and_area_of_a_unit_square() {
        let m = square();
        m.validate().unwrap();
        assert!((m.area() - 1.0).abs() < 1e-9);
        for n in m.vertex_normals() {
            assert!((n - Vec3::Z).length() < 1e-6);
        }
    }

    #[test]
    fn volume_of_a_unit_cube_is_one_wherever_it_stands() {
        // 8 corners, 12 outward triangles.
        let p: Vec<Vec3> = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
            .collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3], // z = 0, facing −Z
            [4, 5, 6],
            [5, 7, 6], // z = 1
            [0, 1, 4],
            [1, 5, 4], // y = 0
            [2, 6, 3],
            [3, 6, 7], // y = 1
            [0, 4, 2],
            [2, 4, 6], // x = 0
            [1, 3, 5],
            [3, 7, 5], // x = 1
        ];
        let mut cube = TriMesh::new(p, t);
        assert!((cube.enclosed_volume() - 1.0).abs() < 1e-12);
        for v in &mut cube.positions {
            *v += Vec3::new(3.0, -2.0, 5.0);
        }
        assert!((cube.enclosed_volume() - 1.0).abs() < 1e-6);
        cube.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert!((cube.enclosed_volume() + 1.0).abs() < 1e-6);
    }

    #[test]
    fn out_of_range_index_is_named() {
        let mut m = square();
        m.triangles.push([0, 1, 9]);
        assert_eq!(
            m.validate(),
            Err(GeomError::IndexOutOfRange {
                triangle: 2,
                index: 9,
                vertex_count: 4
            })
        );
    }
}
