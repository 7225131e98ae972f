//! A body mesh checked for the template's topology ([`BodyMesh`]: the
//! template's [`BODY_VERTEX_COUNT`] skin vertices, all finite, world m) and
//! the landmark look-ups on it by body vertex index: a vertex landmark's
//! position, a joint proxy's midpoint. Girths and the full measurement set
//! both take their landmarks through it.

use super::MeasureError;
use super::landmarks::{BODY_VERTEX_COUNT, Proxy};
use crate::geom::TriMesh;
use glam::DVec3;

/// A body mesh checked for the template's vertex count and finite
/// positions; landmark look-ups by body vertex index.
#[derive(Debug, Clone, Copy)]
pub struct BodyMesh<'a> {
    /// The mesh (m).
    pub mesh: &'a TriMesh,
}

impl<'a> BodyMesh<'a> {
    /// Checks `mesh`: [`BODY_VERTEX_COUNT`] positions, all finite. Errors
    /// name `what` (the measurement) and the field.
    pub fn new(mesh: &'a TriMesh, what: &'static str) -> Result<BodyMesh<'a>, MeasureError> {
        if mesh.positions.len() != BODY_VERTEX_COUNT {
            return Err(MeasureError::Template {
                what,
                message: format!(
                    "mesh positions: got {} vertices, expected the template's {BODY_VERTEX_COUNT} body vertices",
                    mesh.positions.len()
                ),
            });
        }
        if let Some((i, p)) = mesh
            .positions
            .iter()
            .enumerate()
            .find(|(_, p)| !p.is_finite())
        {
            return Err(MeasureError::Template {
                what,
                message: format!("mesh positions[{i}] = {p:?}: expected finite coordinates (m)"),
            });
        }
        Ok(BodyMesh { mesh })
    }

    /// Position of body vertex `i` (m).
    pub fn vertex(&self, i: u32, what: &'static str) -> Result<DVec3, MeasureError> {
        self.mesh
            .positions
            .get(i as usize)
            .map(|p| p.as_dvec3())
            .ok_or_else(|| MeasureError::Template {
                what,
                message: format!("landmark vertex {i} is out of range"),
            })
    }

    /// The midpoint of a joint proxy's two vertices (m).
    pub fn proxy(&self, p: Proxy, what: &'static str) -> Result<DVec3, MeasureError> {
        Ok(0.5 * (self.vertex(p[0], what)? + self.vertex(p[1], what)?))
    }
}
