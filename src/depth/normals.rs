//! Normals from the depth grid (DESIGN.md §5, "Depth to points").
//!
//! For each point `p` at pixel `(u, v)` the tangents are differences of its
//! back-projected grid neighbours: along rows `t_u = p(u+1) − p(u−1)`
//! (central), or the one-sided `p(u+1) − p` / `p − p(u−1)` when one
//! neighbour is a hole; likewise `t_v` along columns. The normal is
//! `t_u × t_v` normalised and flipped to face the camera (`n·p < 0` in the
//! camera frame). A point with no neighbour along rows or along columns, or
//! whose cross product is degenerate, has no normal: it is dropped and
//! counted.

use super::BackprojectedView;
use super::filters::{neighbours4, pixel_lookup, retain_view};
use glam::DVec3;

/// Gives every point of `view` its grid normal (camera frame, unit, facing
/// the camera) in `points_camera.normals`, dropping the points that have
/// none. Returns how many were dropped.
pub fn estimate_grid_normals(view: &mut BackprojectedView) -> usize {
    let grid = pixel_lookup(view);
    let pos = |i: u32| view.points_camera.positions[i as usize].as_dvec3();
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
            let [l, r, up, down] = neighbours4(&grid, view.width, view.height, k);
            let n = tangent(p, l, r)?.cross(tangent(p, up, down)?);
            let len = n.length();
            if !(len.is_finite() && len > 1e-12 * p.length_squared().max(1e-12)) {
                return None;
            }
            let n = n / len;
            Some(if n.dot(p) > 0.0 { -n } else { n }.as_vec3())
        })
        .collect();
    let keep: Vec<bool> = normals.iter().map(Option::is_some).collect();
    view.points_camera.normals = Some(normals.into_iter().flatten().collect());
    // The normals already hold only the kept points; retain the rest.
    let kept_normals = view.points_camera.normals.take();
    let dropped = retain_view(view, &keep);
    view.points_camera.normals = kept_normals;
    dropped
}
