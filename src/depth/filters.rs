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
    let grid = pixel_lookup(view);
    let z = |i: u32| view.points_camera.positions[i as usize].z as f64;
    let keep: Vec<bool> = view
        .pixel_index
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let zi = z(i as u32);
            neighbours4(&grid, view.width, view.height, k)
                .iter()
                .flatten()
                .all(|&j| (z(j) - zi).abs() <= max_relative_jump * zi)
        })
        .collect();
    retain_view(view, &keep)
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
