//! Waist and hip girths of a rest-pose body of the template's topology
//! (version 1 of `docs/measurements.md`), after ANSUR II (Gordon et al.
//! 2014, NATICK/TR-15/007):
//!
//! - **Waist circumference (omphalion)**: the girth of the torso in the
//!   horizontal plane through the omphalion (the centre of the navel).
//!   The landmark is a vertex of the template, [`OMPHALION_VERTEX`]: the
//!   bottom of the navel pit on the front midline (see
//!   [`find_omphalion`], which derives it from `base.obj`).
//! - **Buttock circumference**: the girth of the torso in the horizontal
//!   plane at the level of the maximum posterior protrusion of the
//!   buttocks, found by a search of horizontal slices from
//!   [`HIP_SEARCH_ABOVE_CROTCH`] above the crotch (the lowest midline skin
//!   vertex, [`CROTCH_VERTEX`]) up to halfway between the hip joints (the
//!   mean of the `joint-l-upper-leg` and `joint-r-upper-leg` cubes) and the
//!   omphalion, every [`HIP_SEARCH_STEP`]: the slice whose torso loop
//!   reaches furthest back (smallest z: the body faces +Z). (The range
//!   goes above the hip joints because on MakeHuman's female bodies the
//!   protrusion peaks 1-2 cm above the hip joint centres.)
//!
//! The torso loop of a slice is the closed loop around the point above the
//! torso: x and z halfway between the omphalion and the lower-back midline
//! vertex (`landmarks::WAIST_BACK`; version 1 used the `joint-pelvis` cube),
//! [`super::slice::loop_around`]), so hands and arms cut by the same plane
//! are separate loops and left out. The girth is the loop's convex-hull
//! perimeter (a tape bridges the concavities: the spine groove, the
//! cleft between the buttocks).
//!
//! Units: metres; the mesh's frame, +Y up, facing +Z (the template's).

use super::MeasureError;
use super::body_mesh::BodyMesh;
use super::landmarks;
pub use super::landmarks::{CROTCH_VERTEX, OMPHALION_VERTEX};
use super::slice::{Plane, SliceLoop, hull_perimeter, loop_around, slice_mesh};
use crate::body::template::Template;
use crate::geom::TriMesh;
use glam::{DVec3, Vec3};

/// The hip search starts this far above the crotch (m): right above it the
/// slice is a thin bridge between the thighs.
pub const HIP_SEARCH_ABOVE_CROTCH: f64 = 0.01;

/// Step of the hip search (m).
pub const HIP_SEARCH_STEP: f64 = 0.002;

/// A girth measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct Girth {
    /// The horizontal plane (y = height of the measurement, m).
    pub plane: Plane,
    /// The torso loop of the slice.
    pub torso: SliceLoop,
    /// The convex-hull perimeter of the loop (m).
    pub girth: f64,
    /// Closed loops of the same slice that are not the torso (arms, hands).
    pub other_loops: usize,
}

fn check(template: &Template, full: &[Vec3], what: &'static str) -> Result<(), MeasureError> {
    if full.len() != template.full_vertex_count() {
        return Err(MeasureError::Template {
            what,
            message: format!(
                "got {} positions, expected the template's {} full-mesh vertices",
                full.len(),
                template.full_vertex_count()
            ),
        });
    }
    Ok(())
}

/// The torso loop of the horizontal slice of `skin` at `height` (module
/// docs), with its girth.
pub(crate) fn torso_girth(
    skin: &TriMesh,
    height: f64,
    pelvis: DVec3,
    what: &'static str,
) -> Result<Girth, MeasureError> {
    let plane = Plane::horizontal(height)?;
    let mut loops = slice_mesh(skin, &plane)?;
    loops.retain(|l| l.closed && l.points.len() >= 3);
    let centre = DVec3::new(pelvis.x, height, pelvis.z);
    let i = loop_around(&loops, &plane, centre).ok_or(MeasureError::NoLoop { what, height })?;
    let other_loops = loops.len() - 1;
    let torso = loops.swap_remove(i);
    let girth = hull_perimeter(&torso, &plane);
    Ok(Girth {
        plane,
        torso,
        girth,
        other_loops,
    })
}

/// The height range (m) of the buttock-level search (module docs), from
/// the heights of the crotch vertex, the hip joints and the omphalion:
/// `(crotch + HIP_SEARCH_ABOVE_CROTCH, (hips + omphalion) / 2)`.
pub fn buttock_search_range(crotch_y: f64, hips_y: f64, omphalion_y: f64) -> (f64, f64) {
    (
        crotch_y + HIP_SEARCH_ABOVE_CROTCH,
        0.5 * (hips_y + omphalion_y),
    )
}

/// The body (skin) mesh of `full` after [`check`]; errors name `what`.
fn skin_mesh(
    template: &Template,
    full: &[Vec3],
    what: &'static str,
) -> Result<TriMesh, MeasureError> {
    check(template, full, what)?;
    template
        .body_mesh(full)
        .map_err(|e| MeasureError::Template {
            what,
            message: e.to_string(),
        })
}

/// Waist circumference (omphalion) of a rest-pose body (module docs);
/// `full` = the shaped full-mesh positions (m). The same as
/// [`waist_girth_of_body`] on the template's skin of `full`.
pub fn waist_girth(template: &Template, full: &[Vec3]) -> Result<Girth, MeasureError> {
    const WHAT: &str = "waist circumference (omphalion)";
    let skin = skin_mesh(template, full, WHAT)?;
    waist_girth_of_body(&skin)
}

/// Buttock circumference of a rest-pose body (module docs); `full` = the
/// shaped full-mesh positions (m). The same as [`buttock_girth_of_body`]
/// on the template's skin of `full`.
pub fn buttock_girth(template: &Template, full: &[Vec3]) -> Result<Girth, MeasureError> {
    const WHAT: &str = "buttock circumference";
    let skin = skin_mesh(template, full, WHAT)?;
    buttock_girth_of_body(&skin)
}

/// The point inside the torso at height `y` that picks the torso loop: x
/// and z halfway between the omphalion and the lower-back midline vertex
/// ([`landmarks::WAIST_BACK`]).
pub(crate) fn torso_centre(body: &BodyMesh<'_>, what: &'static str) -> Result<DVec3, MeasureError> {
    let front = body.vertex(OMPHALION_VERTEX, what)?;
    let back = body.vertex(landmarks::WAIST_BACK, what)?;
    Ok(0.5 * (front + back))
}

/// The torso girth of `body` in the horizontal plane at `height` (m).
pub(crate) fn torso_girth_at(
    body: &BodyMesh<'_>,
    height: f64,
    what: &'static str,
) -> Result<Girth, MeasureError> {
    let centre = torso_centre(body, what)?;
    torso_girth(body.mesh, height, centre, what)
}

/// Waist circumference (omphalion) of a rest-pose body mesh of the
/// template's topology (body vertices only, `landmarks::BODY_VERTEX_COUNT`;
/// m, +Y up, facing +Z): no assets needed.
pub fn waist_girth_of_body(mesh: &TriMesh) -> Result<Girth, MeasureError> {
    const WHAT: &str = "waist circumference (omphalion)";
    let body = BodyMesh::new(mesh, WHAT)?;
    let navel = body.vertex(OMPHALION_VERTEX, WHAT)?;
    torso_girth_at(&body, navel.y, WHAT)
}

/// The height (m) of the hip joints on a body mesh: the mean height of the
/// left and right [`landmarks::HIP`] proxies (each the midpoint of the
/// front and back skin vertices straight in front of / behind the joint).
pub fn hip_joint_height(body: &BodyMesh<'_>, what: &'static str) -> Result<f64, MeasureError> {
    let r = body.proxy(landmarks::HIP[0], what)?;
    let l = body.proxy(landmarks::HIP[1], what)?;
    Ok(0.5 * (r.y + l.y))
}

/// Buttock circumference of a rest-pose body mesh of the template's
/// topology (as [`waist_girth_of_body`]): no assets needed.
pub fn buttock_girth_of_body(mesh: &TriMesh) -> Result<Girth, MeasureError> {
    const WHAT: &str = "buttock circumference";
    let body = BodyMesh::new(mesh, WHAT)?;
    let crotch = body.vertex(CROTCH_VERTEX, WHAT)?;
    let hips_y = hip_joint_height(&body, WHAT)?;
    let navel = body.vertex(OMPHALION_VERTEX, WHAT)?;
    let (lo, hi) = buttock_search_range(crotch.y, hips_y, navel.y);
    if hi <= lo {
        return Err(MeasureError::Template {
            what: WHAT,
            message: format!(
                "the hip joints (y = {:.4} m) and the navel (y = {:.4} m) are not above the crotch (y = {:.4} m) + {HIP_SEARCH_ABOVE_CROTCH} m",
                hips_y, navel.y, crotch.y
            ),
        });
    }
    let centre = torso_centre(&body, WHAT)?;
    let steps = ((hi - lo) / HIP_SEARCH_STEP).ceil() as usize;
    let mut best: Option<(f64, Girth)> = None;
    for s in 0..=steps {
        let y = (lo + s as f64 * HIP_SEARCH_STEP).min(hi);
        let g = torso_girth(body.mesh, y, centre, WHAT)?;
        let back = g
            .torso
            .points
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        if best.as_ref().is_none_or(|b| back < b.0) {
            best = Some((back, g));
        }
    }
    best.map(|b| b.1).ok_or(MeasureError::NoLoop {
        what: WHAT,
        height: lo,
    })
}

/// Derives the omphalion of the template from its geometry: among the
/// front-midline skin vertices (x = 0 within 1e-6 m, z > 0) between the hip
/// joints' height and the `joint-spine-2` cube, the one at the bottom of
/// the deepest dip of the profile z(y) (a vertex further back than both its
/// neighbours along y, by the larger margin). `None` if there is no dip.
/// Used to check [`OMPHALION_VERTEX`].
pub fn find_omphalion(template: &Template) -> Option<u32> {
    let full = template.full_positions();
    let mean_y = |g: &str| -> Option<f32> {
        let v = template.group_vertices(g)?;
        let s: f32 = v
            .iter()
            .filter_map(|&i| full.get(i as usize))
            .map(|p| p.y)
            .sum();
        Some(s / v.len().max(1) as f32)
    };
    let lo = 0.5 * (mean_y("joint-l-upper-leg")? + mean_y("joint-r-upper-leg")?);
    let hi = mean_y("joint-spine-2")?;
    let mut mid: Vec<u32> = template
        .body_to_full()
        .iter()
        .copied()
        .filter(|&f| {
            full.get(f as usize)
                .is_some_and(|p| p.x.abs() < 1e-6 && p.z > 0.0 && p.y > lo && p.y < hi)
        })
        .collect();
    mid.sort_by(|&a, &b| full[a as usize].y.total_cmp(&full[b as usize].y));
    mid.windows(3)
        .filter_map(|w| {
            let z = |i: usize| full[w[i] as usize].z;
            let depth = (z(0) - z(1)).min(z(2) - z(1));
            (depth > 0.0).then_some((depth, w[1]))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|d| d.1)
}

/// The crotch of the template: the lowest midline skin vertex (x = 0
/// within 1e-6 m; the feet are off the midline). Used to check
/// [`CROTCH_VERTEX`].
pub fn find_crotch(template: &Template) -> Option<u32> {
    let full = template.full_positions();
    template
        .body_to_full()
        .iter()
        .copied()
        .filter(|&f| full.get(f as usize).is_some_and(|p| p.x.abs() < 1e-6))
        .min_by(|&a, &b| full[a as usize].y.total_cmp(&full[b as usize].y))
}
