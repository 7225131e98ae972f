//! Point filters of one view (DESIGN.md §5, "Depth to points").
//!
//! - **Flying pixels** ([`remove_flying_pixels`]): at a depth edge a sensor
//!   mixes the two surfaces and reports depths in between. A pixel is
//!   dropped when the depth of any of its 4-neighbours (left, right, up,
//!   down) that has a point differs from its own depth `z` by more than
//!   `max_relative_jump · z` ([`DEFAULT_MAX_RELATIVE_JUMP`] = 0.03, i.e.
//!   3 cm at 1 m). The decision uses the depths as they were before any pixel
//!   is dropped, so both sides of an edge lose their edge pixel. Neighbours
//!   without a point (holes, out of range) are ignored. A plane keeps its
//!   pixels unless it is seen at more than ≈ 86.4° incidence
//!   (`tan θ > 0.03·fx` for fx = 525 px).
//! - **Silhouette** ([`near_silhouette`]): points within a few pixels of
//!   their surface's outline in their own image (against empty background
//!   or in front of a farther surface), where the sensor's lateral jitter
//!   and the mixed returns displace the surface one way only.
//! - The depth range `[depth_min, depth_max]` is already applied by
//!   [`super::backproject()`].
//! - **Booth volume** ([`crop_to_volume`]): world-frame points outside the
//!   rig's axis-aligned volume (bounds inclusive) are dropped.

use super::BackprojectedView;
use crate::calib::BoothVolume;
use crate::geom::PointCloud;

/// Default flying-pixel threshold: 3 % of the pixel's depth.
pub const DEFAULT_MAX_RELATIVE_JUMP: f64 = 0.03;

/// Keeps the points whose `keep` entry is true (positions and every
/// attribute present). Returns how many were removed. `keep` must have one
/// entry per point; missing entries count as removed.
pub fn retain_cloud(cloud: &mut PointCloud, keep: &[bool]) -> usize {
    fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
        let mut i = 0;
        v.retain(|_| {
            let k = keep.get(i).copied().unwrap_or(false);
            i += 1;
            k
        });
    }
    let before = cloud.positions.len();
    filter(&mut cloud.positions, keep);
    if let Some(n) = &mut cloud.normals {
        filter(n, keep);
    }
    if let Some(c) = &mut cloud.colors {
        filter(c, keep);
    }
    if let Some(c) = &mut cloud.camera_ids {
        filter(c, keep);
    }
    before - cloud.positions.len()
}

/// [`retain_cloud`] on a view: keeps its pixel indices in step.
pub fn retain_view(view: &mut BackprojectedView, keep: &[bool]) -> usize {
    let mut i = 0;
    view.pixel_index.retain(|_| {
        let k = keep.get(i).copied().unwrap_or(false);
        i += 1;
        k
    });
    retain_cloud(&mut view.points_camera, keep)
}

/// For each pixel of the view's grid, the index of its point, or `None`.
pub fn pixel_lookup(view: &BackprojectedView) -> Vec<Option<u32>> {
    let n = view.width as usize * view.height as usize;
    let mut grid = vec![None; n];
    for (i, &k) in view.pixel_index.iter().enumerate() {
        if let Some(slot) = grid.get_mut(k as usize) {
            *slot = Some(i as u32);
        }
    }
    grid
}

/// The point indices of the 4-neighbours (left, right, up, down) of pixel
/// `k` that have a point (`None` where there is none or at the border).
pub(crate) fn neighbours4(
    grid: &[Option<u32>],
    width: u32,
    height: u32,
    k: u32,
) -> [Option<u32>; 4] {
    let (u, v) = (k % width, k / width);
    let at = |uu: u32, vv: u32| grid.get((vv * width + uu) as usize).copied().flatten();
    [
        if u > 0 { at(u - 1, v) } else { None },
        if u + 1 < width { at(u + 1, v) } else { None },
        if v > 0 { at(u, v - 1) } else { None },
        if v + 1 < height { at(u, v + 1) } else { None },
    ]
}

/// Drops flying pixels (module docs); returns how many were dropped.
pub fn remove_flying_pixels(view: &mut BackprojectedView, max_relative_jump: f64) -> usize {
    remove_flying_pixels_with(view, max_relative_jump, 1)
}

/// [`remove_flying_pixels`] where a pixel is flying when at least
/// `min_jumps` of its present 4-neighbours (all of them, where fewer are
/// present) differ in depth by more than `max_relative_jump`·z; 1 is
/// [`remove_flying_pixels`], 0 is treated as 1. A pixel without neighbours
/// is kept.
pub fn remove_flying_pixels_with(
    view: &mut BackprojectedView,
    max_relative_jump: f64,
    min_jumps: u32,
) -> usize {
    let grid = pixel_lookup(view);
    let z = |i: u32| view.points_camera.positions[i as usize].z as f64;
    let keep: Vec<bool> = view
        .pixel_index
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let zi = z(i as u32);
            let (mut present, mut jumps) = (0usize, 0usize);
            for &j in neighbours4(&grid, view.width, view.height, k)
                .iter()
                .flatten()
            {
                present += 1;
                jumps += usize::from((z(j) - zi).abs() > max_relative_jump * zi);
            }
            present == 0 || jumps < (min_jumps.max(1) as usize).min(present)
        })
        .collect();
    retain_view(view, &keep)
}

/// Per point of the view, whether it lies within `trim_px` pixels
/// (Chebyshev distance, ≥ 1) of its surface's silhouette in its own image: a
/// pixel at distance ≤ `trim_px + 1` is background (inside the image, it
/// and its 8 neighbours have no point, so isolated holes such as random
/// missing pixels do not count), or a pixel at distance ≤ `trim_px` has a
/// point farther than `z·(1 + max_relative_jump)` (the surface behind an
/// occluding edge).
/// With `trim_px = 1` the outermost pixel of a body against empty
/// background is flagged. `trim_px = 0` flags nothing.
pub fn near_silhouette(
    view: &BackprojectedView,
    trim_px: u32,
    max_relative_jump: f64,
) -> Vec<bool> {
    if trim_px == 0 {
        return vec![false; view.len()];
    }
    let grid = pixel_lookup(view);
    let (w, h) = (view.width as i64, view.height as i64);
    let has = |u: i64, v: i64| -> Option<u32> {
        if u < 0 || v < 0 || u >= w || v >= h {
            return None;
        }
        grid.get((v * w + u) as usize).copied().flatten()
    };
    // Outside the image is neither background nor surface: the border of
    // the frame is no silhouette.
    let background = |u: i64, v: i64| -> bool {
        u >= 0
            && v >= 0
            && u < w
            && v < h
            && (-1..=1).all(|dv| (-1..=1).all(|du| has(u + du, v + dv).is_none()))
    };
    let z = |i: u32| f64::from(view.points_camera.positions[i as usize].z);
    let r = i64::from(trim_px) + 1;
    view.pixel_index
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let (u, v) = (i64::from(k) % w.max(1), i64::from(k) / w.max(1));
            let far = z(i as u32) * (1.0 + max_relative_jump);
            (-r..=r).any(|dv| {
                (-r..=r).any(|du| match has(u + du, v + dv) {
                    Some(j) => du.abs().max(dv.abs()) < r && z(j) > far,
                    None => background(u + du, v + dv),
                })
            })
        })
        .collect()
}

/// Drops world-frame points outside `volume` (inclusive bounds); returns how
/// many were dropped.
pub fn crop_to_volume(cloud_world: &mut PointCloud, volume: &BoothVolume) -> usize {
    let keep: Vec<bool> = cloud_world
        .positions
        .iter()
        .map(|p| {
            let p = p.as_dvec3().to_array();
            (0..3).all(|a| p[a] >= volume.min[a] && p[a] <= volume.max[a])
        })
        .collect();
    retain_cloud(cloud_world, &keep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// A 20×20 image with a point (depth `square(u, v)`, m) where it is
    /// `Some`.
    fn view(square: impl Fn(u32, u32) -> Option<f32>) -> BackprojectedView {
        BackprojectedView::from_pixels(20, 20, |u, v| {
            square(u, v).map(|z| Vec3::new(u as f32 * 0.003, v as f32 * 0.003, z))
        })
    }

    /// Trimming 1 px flags exactly the square's outer ring (36 of 100
    /// points) — an isolated hole does not count as background — and 2 px
    /// the two outer rings (64); 0 flags nothing. A farther surface next to
    /// the square flags the square's edge in front of it, not the farther
    /// surface.
    #[test]
    fn near_silhouette_flags_the_outline_not_isolated_holes() {
        let inside = |u: u32, v: u32| (5..15).contains(&u) && (5..15).contains(&v);
        let square = view(|u, v| (inside(u, v) && (u, v) != (9, 9)).then_some(1.0));
        assert_eq!(square.len(), 99);
        let count = |k| {
            near_silhouette(&square, k, 0.03)
                .iter()
                .filter(|&&e| e)
                .count()
        };
        assert_eq!(count(0), 0);
        assert_eq!(count(1), 36);
        assert_eq!(count(2), 64);
        // A wall at 2 m filling the rest of the image: the square's outer
        // ring is in front of it (flagged), the wall is not.
        let walled = view(|u, v| Some(if inside(u, v) { 1.0 } else { 2.0 }));
        let flags = near_silhouette(&walled, 1, 0.03);
        let (mut square_flagged, mut wall_flagged) = (0, 0);
        for (k, f) in walled.pixel_index.iter().zip(&flags) {
            if *f {
                if inside(k % 20, k / 20) {
                    square_flagged += 1;
                } else {
                    wall_flagged += 1;
                }
            }
        }
        assert_eq!((square_flagged, wall_flagged), (36, 0));
    }
}
