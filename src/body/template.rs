//! The body template: MakeHuman's `base.obj` in metres, with the `body`
//! group (the skin) as a triangle mesh and the helper groups (`joint-*`
//! cubes, tights, eyes…) kept by name.
//!
//! Frames and units: metres (the file's decimetres × 0.1), +Y up, the
//! customer facing +Z; the file is centred near the origin (the unshaped
//! body spans y ≈ -0.817 … +0.849 m), so a shaped body is put on the booth
//! floor with [`Template::ground`].
//!
//! Two vertex numberings exist: *full* indices into all 19158 vertices of
//! `base.obj` (what targets, joint cubes and skin weights use) and *body*
//! indices into the skin's vertices only. In `base.obj` the body vertices
//! are exactly full indices 0..13379, but the maps are kept explicitly
//! ([`Template::body_to_full`], [`Template::full_to_body`]).
use super::assets::{Assets, BodyError};
use crate::geom::TriMesh;
use crate::io::obj::{ObjData, read_obj};
use glam::Vec3;
use std::collections::HashMap;

/// The name of the skin group in `base.obj`.
pub const BODY_GROUP: &str = "body";

/// The MakeHuman base mesh as a body template (metres, +Y up).
#[derive(Debug, Clone, PartialEq)]
pub struct Template {
    full_positions: Vec<Vec3>,
    body_triangles: Vec<[u32; 3]>,
    body_to_full: Vec<u32>,
    full_to_body: Vec<Option<u32>>,
    groups: HashMap<String, Vec<u32>>,
}

impl Template {
    /// Reads `3dobjs/base.obj` from the asset folder.
    pub fn load(assets: &Assets) -> Result<Template, BodyError> {
        let obj = read_obj(&assets.base_obj())?;
        Template::from_obj(obj)
    }

    /// Builds the template from a parsed base mesh (decimetres): positions
    /// scaled to metres, the `body` group's triangles re-indexed to body
    /// vertices. Fails when there is no non-empty `body` group.
    pub fn from_obj(obj: ObjData) -> Result<Template, BodyError> {
        let full_positions: Vec<Vec3> = obj
            .positions
            .iter()
            .map(|p| *p * super::target::DM_TO_M)
            .collect();
        let body = obj
            .group(BODY_GROUP)
            .filter(|g| g.triangle_count() > 0)
            .ok_or_else(|| {
                BodyError::invalid(format!(
                    "the base mesh has no group `{BODY_GROUP}` with faces (groups: {})",
                    obj.groups.len()
                ))
            })?;
        let body_to_full = body.vertices.clone();
        let mut full_to_body = vec![None; full_positions.len()];
        for (b, &f) in body_to_full.iter().enumerate() {
            // `vertices` are valid indices (io::obj checks faces).
            if let Some(slot) = full_to_body.get_mut(f as usize) {
                *slot = Some(b as u32);
            }
        }
        let mut body_triangles = Vec::with_capacity(body.triangle_count());
        for range in &body.triangle_ranges {
            for tri in obj.triangles.get(range.clone()).unwrap_or(&[]) {
                let mut out = [0u32; 3];
                for (o, &f) in out.iter_mut().zip(tri) {
                    *o = full_to_body
                        .get(f as usize)
                        .copied()
                        .flatten()
                        .ok_or_else(|| {
                            BodyError::invalid(format!(
                                "body triangle uses vertex {f}, which is not in the body group"
                            ))
                        })?;
                }
                body_triangles.push(out);
            }
        }
        let groups = obj
            .groups
            .iter()
            .map(|g| (g.name.clone(), g.vertices.clone()))
            .collect();
        Ok(Template {
            full_positions,
            body_triangles,
            body_to_full,
            full_to_body,
            groups,
        })
    }

    /// All vertices of the base mesh (metres), full indices.
    pub fn full_positions(&self) -> &[Vec3] {
        &self.full_positions
    }

    /// Number of vertices of the full mesh (19158).
    pub fn full_vertex_count(&self) -> usize {
        self.full_positions.len()
    }

    /// Number of skin vertices (13380).
    pub fn body_vertex_count(&self) -> usize {
        self.body_to_full.len()
    }

    /// The skin triangles, body indices, counter-clockwise seen from outside.
    pub fn body_triangles(&self) -> &[[u32; 3]] {
        &self.body_triangles
    }

    /// For each body vertex, its full index (sorted ascending).
    pub fn body_to_full(&self) -> &[u32] {
        &self.body_to_full
    }

    /// For each full vertex, its body index, or `None` for helper vertices.
    pub fn full_to_body(&self) -> &[Option<u32>] {
        &self.full_to_body
    }

    /// The sorted full indices of the vertices of the group `name` (e.g.
    /// `joint-l-knee`), or `None` if there is no such group.
    pub fn group_vertices(&self, name: &str) -> Option<&[u32]> {
        self.groups.get(name).map(Vec::as_slice)
    }

    /// The group names, sorted.
    pub fn group_names(&self) -> Vec<&str> {
        let mut v: Vec<&str> = self.groups.keys().map(String::as_str).collect();
        v.sort_unstable();
        v
    }

    /// The skin of a (shaped) full mesh: its body vertices and the body
    /// triangles. `full_positions` must have [`Template::full_vertex_count`]
    /// entries.
    pub fn body_mesh(&self, full_positions: &[Vec3]) -> Result<TriMesh, BodyError> {
        self.check_len(full_positions.len())?;
        let positions = self
            .body_to_full
            .iter()
            .map(|&f| full_positions[f as usize])
            .collect();
        Ok(TriMesh::new(positions, self.body_triangles.clone()))
    }

    /// The unshaped skin (metres, not grounded).
    pub fn base_body_mesh(&self) -> TriMesh {
        let positions = self
            .body_to_full
            .iter()
            .filter_map(|&f| self.full_positions.get(f as usize).copied())
            .collect();
        TriMesh::new(positions, self.body_triangles.clone())
    }

    /// Lowest and highest y of the body vertices of a full mesh (metres).
    pub fn body_y_range(&self, full_positions: &[Vec3]) -> Result<(f32, f32), BodyError> {
        self.check_len(full_positions.len())?;
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for &f in &self.body_to_full {
            let y = full_positions[f as usize].y;
            lo = lo.min(y);
            hi = hi.max(y);
        }
        Ok((lo, hi))
    }

    /// Stature: the vertical extent of the skin (metres), sole to crown.
    pub fn stature(&self, full_positions: &[Vec3]) -> Result<f32, BodyError> {
        let (lo, hi) = self.body_y_range(full_positions)?;
        Ok(hi - lo)
    }

    /// Puts a full mesh on the booth floor: translates all its vertices
    /// (helpers included, so joint cubes move with the skin) along y so the
    /// lowest body vertex is at y = 0. Returns the shift added (metres).
    pub fn ground(&self, full_positions: &mut [Vec3]) -> Result<f32, BodyError> {
        let (lo, _) = self.body_y_range(full_positions)?;
        for p in full_positions.iter_mut() {
            p.y -= lo;
        }
        Ok(-lo)
    }

    fn check_len(&self, got: usize) -> Result<(), BodyError> {
        if got == self.full_positions.len() {
            Ok(())
        } else {
            Err(BodyError::invalid(format!(
                "full mesh positions: got {got} vertices, the template has {}",
                self.full_positions.len()
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::obj::parse_obj;

    /// Two quads: `body` uses vertices 1..=4 only (vertex 0 is a helper),
    /// `joint-x` uses 0, 1, 2.
    fn tiny() -> Template {
        let obj = parse_obj(
            "v 9 9 9\nv 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\ng body\nf 2 3 4 5\ng joint-x\nf 1 2 3\n",
            "tiny.obj",
        )
        .unwrap();
        Template::from_obj(obj).unwrap()
    }

    #[test]
    fn body_group_is_reindexed_and_scaled_to_metres() {
        let t = tiny();
        assert_eq!(t.full_vertex_count(), 5);
        assert_eq!(t.body_vertex_count(), 4);
        assert_eq!(t.body_to_full(), &[1, 2, 3, 4]);
        assert_eq!(
            t.full_to_body(),
            &[None, Some(0), Some(1), Some(2), Some(3)]
        );
        assert_eq!(t.body_triangles(), &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(t.full_positions()[2], Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(t.group_vertices("joint-x"), Some(&[0u32, 1, 2][..]));
        assert_eq!(t.group_vertices("nope"), None);
        let m = t.base_body_mesh();
        assert_eq!(m.positions[2], Vec3::new(1.0, 1.0, 0.0));
    }

    #[test]
    fn ground_uses_body_vertices_and_moves_helpers_too() {
        let t = tiny();
        let mut p = t.full_positions().to_vec();
        for q in &mut p {
            q.y -= 0.5;
        }
        let shift = t.ground(&mut p).unwrap();
        assert!((shift - 0.5).abs() < 1e-6);
        assert!(p[1].y.abs() < 1e-6);
        assert!((p[0].y - 0.9).abs() < 1e-6); // the helper moved by the same shift
        assert!((t.stature(&p).unwrap() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn wrong_length_and_missing_body_group_are_errors() {
        let t = tiny();
        let msg = t.body_mesh(&[Vec3::ZERO]).unwrap_err().to_string();
        assert!(msg.contains("got 1 vertices") && msg.contains("5"), "{msg}");
        let obj = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\ng skin\nf 1 2 3\n", "x.obj").unwrap();
        let msg = Template::from_obj(obj).unwrap_err().to_string();
        assert!(msg.contains("`body`"), "{msg}");
    }
}
