//! Normals from the depth grid (DESIGN.md §5, "Depth to points").
//!
//! For each point `p` at pixel `(u, v)` the tangents are differences of its
//! back-projected grid neighbours: along rows `t_u = p(u+a) − p(u−b)`
//! (central), or the one-sided `p(u+a) − p` / `p − p(u−b)` when one side has
//! none; likewise `t_v` along columns. The neighbour on each side is the
//! first pixel with a point within `reach` pixels (`a, b ∈ 1..=reach`), taken
//! only if its depth differs from `p`'s depth `z` by at most
//! `max_relative_jump · z · step` (a depth edge, not a hole: the search does
//! not look past a rejected pixel). The normal is `t_u × t_v` normalised and
//! flipped to face the camera (`n·p < 0` in the camera frame). A point with no
//! neighbour along rows or along columns, or whose cross product is
//! degenerate, has no normal: it is dropped and counted.
//!
//! `process_view` uses `reach` [`DEFAULT_NORMAL_REACH_PX`] = 1: the
//! 4-neighbours only, so a point whose two row neighbours (or two column
//! neighbours) are both holes is dropped: with 30 % random missing pixels
//! ≈ 20 % of the demo's points (measured). Looking 2 or 3 px across holes
//! keeps ≈ 98 % of those but made the multi-view merge worse on every case
//! measured (docs/registration.md, "Grid normals across holes"), probably
//! because in the sensor's own data the points without 4-neighbours are the
//! sparse, noisy ones (grazing dropout, silhouette fringe): the rule acts as
//! a quality filter.

use super::BackprojectedView;
use super::filters::{pixel_lookup, retain_view};
use glam::DVec3;

/// Default `reach` of [`estimate_grid_normals_within`] in `process_view`
/// (pixels): the 4-neighbours only (module docs).
pub const DEFAULT_NORMAL_REACH_PX: u32 = 1;

/// Gives every point of `view` its grid normal from its 4-neighbours only
/// (`reach` 1, no depth test: the flying-pixel filter has already made
/// neighbours agree), dropping the points that have none. Returns how many
/// were dropped.
pub fn estimate_grid_normals(view: &mut BackprojectedView) -> usize {
    estimate_grid_normals_within(view, 1, f64::INFINITY)
}

/// Gives every point of `view` its grid normal (camera frame, unit, facing
/// the camera) in `points_camera.normals`, from the nearest grid neighbours
/// within `reach` pixels whose depth agrees within `max_relative_jump · z`
/// per pixel of step (module docs), dropping the points that have none.
/// `reach` 0 counts as 1. Returns how many were dropped.
pub fn estimate_grid_normals_within(
    view: &mut BackprojectedView,
    reach: u32,
    max_relative_jump: f64,
) -> usize {
    let grid = pixel_lookup(view);
    let (w, h) = (i64::from(view.width), i64::from(view.height));
    let reach = i64::from(reach.max(1));
    let pos = |i: u32| view.points_camera.positions[i as usize].as_dvec3();
    // The first point from pixel (u, v) in direction (du, dv) within reach,
    // if its depth agrees with `z`.
    let along = |u: i64, v: i64, z: f64, du: i64, dv: i64| -> Option<u32> {
        for step in 1..=reach {
            let (uu, vv) = (u + du * step, v + dv * step);
            if uu < 0 || vv < 0 || uu >= w || vv >= h {
                return None;
            }
            if let Some(j) = grid[(vv * w + uu) as usize] {
                let ok = (pos(j).z - z).abs() <= max_relative_jump * z * step as f64;
                return ok.then_some(j);
            }
        }
        None
    };
    let tangent = |p: DVec3, a: Option<u32>, b: Option<u32>| match (a, b) {
        (Some(a), Some(b)) => Some(pos(b) - pos(a)),
        (None, Some(b)) => Some(pos(b) - p),
        (Some(a), None) => Some(p - pos(a)),
        (None, None) => None,
    };
    let normals: Vec<Option<glam::Vec3>> = view
        .pixel_index
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let p = pos(i as u32);
            let (u, v) = (i64::from(k) % w.max(1), i64::from(k) / w.max(1));
            let t_u = tangent(p, along(u, v, p.z, -1, 0), along(u, v, p.z, 1, 0))?;
            let t_v = tangent(p, along(u, v, p.z, 0, -1), along(u, v, p.z, 0, 1))?;
            let n = t_u.cross(t_v);
            let len = n.length();
            if !(len.is_finite() && len > 1e-12 * p.length_squared().max(1e-12)) {
                return None;
            }
            let n = n / len;
            Some(if n.dot(p) > 0.0 { -n } else { n }.as_vec3())
        })
        .collect();
    let keep: Vec<bool> = normals.iter().map(Option::is_some).collect();
    let kept_normals: Vec<glam::Vec3> = normals.into_iter().flatten().collect();
    let dropped = retain_view(view, &keep);
    view.points_camera.normals = Some(kept_normals);
    dropped
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// A 12×12 view of the plane `z = 1 + 0.2·x` (camera frame, pinhole with
    /// f = 100 px, centre (6, 6)), with a point where `keep(u, v)`.
    fn tilted_plane(keep: impl Fn(u32, u32) -> bool) -> BackprojectedView {
        BackprojectedView::from_pixels(12, 12, |u, v| {
            keep(u, v).then(|| {
                let (x, y) = ((u as f64 - 6.0) / 100.0, (v as f64 - 6.0) / 100.0);
                // z = 1 + 0.2·X with X = x·z: z = 1 / (1 − 0.2·x).
                let z = 1.0 / (1.0 - 0.2 * x);
                Vec3::new((x * z) as f32, (y * z) as f32, z as f32)
            })
        })
    }

    /// Every other column missing: the 4-neighbour rule drops every point
    /// (no row neighbour), reach 2 keeps them all with the plane's normal
    /// (0.2, 0, −1)/|·| facing the camera to within 0.01°.
    #[test]
    fn reach_two_bridges_one_pixel_holes() {
        let striped = || tilted_plane(|u, _| u % 2 == 0);
        let mut near = striped();
        assert_eq!(estimate_grid_normals(&mut near), 72);
        assert_eq!(near.len(), 0);
        let mut far = striped();
        assert_eq!(estimate_grid_normals_within(&mut far, 2, 0.03), 0);
        assert_eq!(far.len(), 72);
        let truth = DVec3::new(0.2, 0.0, -1.0).normalize();
        for n in far.points_camera.normals.as_ref().unwrap() {
            let n = n.as_dvec3();
            // atan2(|n × t|, n·t): acos of a dot product near 1 would turn
            // the f32 rounding of the normal into ≈ 0.02°.
            let angle = n.cross(truth).length().atan2(n.dot(truth)).to_degrees();
            assert!(angle < 0.01, "{angle}°");
        }
    }

    /// A neighbour across a hole whose depth differs by more than
    /// `max_relative_jump · z · step` is a depth edge, not the same surface:
    /// the lone column between two holes next to a 10 cm step keeps no row
    /// neighbour and is dropped; with a 20 % threshold it is kept.
    #[test]
    fn reach_rejects_a_depth_edge_across_the_hole() {
        let with_step = || {
            let mut view = tilted_plane(|u, _| u != 3 && u != 5);
            for (p, &k) in view
                .points_camera
                .positions
                .iter_mut()
                .zip(&view.pixel_index)
            {
                if k % 12 != 4 {
                    p.z += 0.1;
                }
            }
            view
        };
        let mut strict = with_step();
        assert_eq!(estimate_grid_normals_within(&mut strict, 2, 0.03), 12);
        assert!(strict.pixel_index.iter().all(|k| k % 12 != 4));
        let mut loose = with_step();
        assert_eq!(estimate_grid_normals_within(&mut loose, 2, 0.2), 0);
    }
}
