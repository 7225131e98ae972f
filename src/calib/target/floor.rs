//! The floor as one camera sees it, in its own frame: the plane that fixes
//! the gauge of `calib target` (height and tilt) and reports each camera's
//! floor height and tilt.
//!
//! **Search.** The points are placed in the world by the rig's (recorded,
//! possibly wrong by a few degrees and centimetres) `camera_to_world`;
//! seeded RANSAC over three-point planes among the points within
//! [`FloorSearch::max_height_offset`] of the rig's floor height accepts a
//! plane whose normal is within [`FloorSearch::max_tilt_deg`] of +Y and
//! scores it by the points within [`FloorSearch::band_m`] (at most
//! [`FloorSearch::sample`] of them, evenly strided, so the cost does not
//! grow with the image).
//!
//! **Refinement** in the camera frame, on the points whose ray meets the
//! current plane nearer than [`FloorSearch::max_depth_m`] and within the
//! band (or 4.685σ) of it, gathered again at each of eight steps, the Tukey scale shrinking from
//! the band to 4.685σ (decided on
//! the plane's depth along the exact pixel ray: a cut on the measured depth
//! keeps the points whose noise brought them nearer, which biased the high
//! booth6 cameras' floor by 2 mm). The sensor's error is along
//! the ray, in depth: an orthogonal plane fit (smallest eigenvector of the
//! scatter) is then biased — the noise's component along the plane tilts
//! it, by 0.05-0.07° on the high booth6 cameras, which see the floor from
//! 2.3 m at 56° incidence, a 2-3 mm error in the floor height below them.
//! Instead, the plane `m·p = 1` is fitted in *inverse depth*, which is
//! linear on a plane: with the exact pixel ray `r = p/z = (x̄, ȳ, 1)`,
//! `1/z = m·r`, weighted least squares with `σ(1/z) = σ_z/z²` and Tukey
//! weights on the depth residual `z − 1/(m·r)` over σ_z (the depth noise
//! of the incidence, [`RangeNoise::depth_variance`]). Far floor points are
//! left out: a structured-light camera's disparity steps grow as z² (≈ 29
//! mm at 3 m at 640×480).
//!
//! Output: `n·p = d` in the camera frame with `n` pointing from the floor
//! towards the camera (so `d < 0` and `−d` is the camera's height above the
//! floor along the normal).

use super::points::{RangeNoise, ViewPoints};
use crate::geom::RigidTransform;
use glam::DVec3;
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of the floor search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorSearch {
    /// RANSAC draws (default 120).
    pub iterations: usize,
    /// Largest tilt of an acceptable plane from +Y under the rig's pose
    /// (degrees, default 10: a rig off by 3° is well inside).
    pub max_tilt_deg: f64,
    /// Largest offset of a candidate point, and of the plane below the
    /// camera, from the rig's floor height (m, default 0.3).
    pub max_height_offset: f64,
    /// Half-width of the RANSAC inlier band (m, default 0.025).
    pub band_m: f64,
    /// Points scored per RANSAC draw at most (default 3000).
    pub sample: usize,
    /// Farthest floor point used in the refinement (m along z, default 3.0).
    pub max_depth_m: f64,
    /// Fewest inliers of a floor (default 500).
    pub min_inliers: usize,
    /// Pixels this close to the image border are left out of the
    /// refinement (default 2): a sensor's lateral jitter samples them from
    /// one side only, which tilted the low-resolution floors.
    pub border_px: u32,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for FloorSearch {
    fn default() -> Self {
        FloorSearch {
            iterations: 120,
            max_tilt_deg: 10.0,
            max_height_offset: 0.3,
            band_m: 0.025,
            sample: 3000,
            max_depth_m: 3.0,
            min_inliers: 500,
            border_px: 2,
            seed: 0,
        }
    }
}

/// A floor plane seen by one camera, in its frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorObservation {
    /// Unit normal, camera frame, pointing from the floor towards the camera.
    pub normal: DVec3,
    /// `d` of `normal·p = d` (m; negative: the camera is above the floor).
    pub offset: f64,
    /// Points that carried the refinement (non-zero weight).
    pub inliers: usize,
    /// RMS of their distances to the plane (m).
    pub rms_m: f64,
    /// Median depth of those points (m): where the camera sees its floor.
    pub median_depth_m: f64,
}

impl FloorObservation {
    /// The plane in the world under `camera_to_world`: its unit normal and
    /// `offset` with `normal·x = offset`.
    pub fn in_world(&self, camera_to_world: &RigidTransform) -> (DVec3, f64) {
        let n = camera_to_world.rotation * self.normal;
        (n, self.offset + n.dot(camera_to_world.translation))
    }

    /// Height (world y, m) of the floor below the camera centre and its tilt
    /// from +Y (degrees), under `camera_to_world`.
    pub fn height_and_tilt(&self, camera_to_world: &RigidTransform) -> (f64, f64) {
        let (n, offset) = self.in_world(camera_to_world);
        let c = camera_to_world.translation;
        // The point of the plane straight below the camera: (c.x, y, c.z).
        let y = if n.y.abs() > 1e-9 {
            (offset - n.x * c.x - n.z * c.z) / n.y
        } else {
            f64::NAN
        };
        (y, n.y.clamp(-1.0, 1.0).acos().to_degrees())
    }
}

/// Finds the floor in `view` (module docs). `camera_to_world` is the rig's
/// pose of the camera, `floor_height` the rig's floor (m). Also returns,
/// per point, whether it lies on the floor (within 3σ or the band).
pub fn find_floor(
    view: &ViewPoints,
    noise: &RangeNoise,
    camera_to_world: &RigidTransform,
    floor_height: f64,
    search: &FloorSearch,
) -> (Option<FloorObservation>, Vec<bool>) {
    let mut on_floor = vec![false; view.points.len()];
    let world: Vec<DVec3> = view
        .points
        .iter()
        .map(|&p| camera_to_world.apply_point_f64(p))
        .collect();
    let candidates: Vec<usize> = (0..world.len())
        .filter(|&i| {
            view.supported[i] && (world[i].y - floor_height).abs() <= search.max_height_offset
        })
        .collect();
    if candidates.len() < search.min_inliers.max(3) {
        return (None, on_floor);
    }
    let stride = candidates.len().div_ceil(search.sample.max(1));
    let scored: Vec<DVec3> = candidates
        .iter()
        .step_by(stride)
        .map(|&i| world[i])
        .collect();
    let cos_max = search.max_tilt_deg.to_radians().cos();
    let below = camera_to_world.translation;
    let mut rng = ChaCha8Rng::seed_from_u64(search.seed);
    let mut best: Option<(DVec3, f64, usize)> = None;
    for _ in 0..search.iterations {
        let pick = |rng: &mut ChaCha8Rng| world[candidates[rng.random_range(0..candidates.len())]];
        let (a, b, c) = (pick(&mut rng), pick(&mut rng), pick(&mut rng));
        let n = (b - a).cross(c - a);
        let len = n.length();
        if !(len.is_finite() && len > 1e-9) {
            continue;
        }
        let n = if n.y < 0.0 { -n / len } else { n / len };
        if n.y < cos_max {
            continue;
        }
        let offset = n.dot(a);
        // Height of the plane below the camera.
        let y = (offset - n.x * below.x - n.z * below.z) / n.y;
        if (y - floor_height).abs() > search.max_height_offset {
            continue;
        }
        let count = scored
            .iter()
            .filter(|p| (n.dot(**p) - offset).abs() <= search.band_m)
            .count();
        if best.is_none_or(|(_, _, k)| count > k) {
            best = Some((n, offset, count));
        }
    }
    let Some((n_world, offset_world, _)) = best else {
        return (None, on_floor);
    };
    // To the camera frame: n_c = Rᵀ n, d_c = d − n·t.
    let inverse = camera_to_world.inverse();
    let mut n = inverse.rotation * n_world;
    let mut d = offset_world - n_world.dot(camera_to_world.translation);
    // Orient the normal towards the camera (origin): n·0 − d > 0.
    if d > 0.0 {
        n = -n;
        d = -d;
    }
    // σ of a depth z (m) on the plane with normal n, seen along ray r.
    let sigma = |z: f64, r: DVec3, n: DVec3| {
        let cos = n.dot(r.normalize()).abs().max(0.05);
        let tan = (1.0 - cos * cos).max(0.0).sqrt() / cos;
        noise.depth_variance(z, tan).sqrt()
    };
    // Inverse depth is linear on a plane: with the ray r = p/z = (x̄, ȳ, 1)
    // of a point of the plane m·p = 1 (m = n/d), 1/z = m·r. Which points
    // count, and their σ, are decided on the plane's depth along the exact
    // ray, never on the measured depth: a cut on the measured depth keeps
    // the points whose noise brought them nearer (a 2 mm bias).
    let mut m = n / d;
    let mut used = 0;
    let mut rms = 0.0;
    let mut depths: Vec<f64> = Vec::new();
    let b = search.border_px;
    let inside = |(u, v): (u32, u32)| u >= b && v >= b && u + b < view.width && v + b < view.height;
    for step in 0..8 {
        // The Tukey scale shrinks from the band to the noise: the RANSAC
        // plane can be a centimetre off at the far end.
        let shrink = search.band_m / f64::from(1u32 << step.min(16));
        let plane_n = m.normalize_or(n);
        let mut ata = Matrix3::<f64>::zeros();
        let mut atb = Vector3::<f64>::zeros();
        let (mut sq, mut count) = (0.0, 0usize);
        depths.clear();
        for (p, &px) in view.points.iter().zip(&view.pixels) {
            if p.z <= 0.0 || !inside(px) {
                continue;
            }
            let r = *p / p.z;
            let inv = m.dot(r);
            if !(inv.is_finite() && inv > 0.0) {
                continue;
            }
            let z_plane = 1.0 / inv;
            if z_plane > search.max_depth_m {
                continue;
            }
            let res = p.z - z_plane;
            let s = sigma(z_plane, r, plane_n);
            let c = shrink.max(4.685 * s);
            if res.abs() > search.band_m.max(c) {
                continue;
            }
            let t = res / c;
            if t.abs() >= 1.0 {
                continue;
            }
            // Weight of the inverse-depth equation: σ(1/z) = σ_z / z².
            let w = (1.0 - t * t).powi(2) * z_plane.powi(4) / (s * s);
            let rv = Vector3::new(r.x, r.y, r.z);
            ata += rv * rv.transpose() * w;
            atb += rv * (w / p.z);
            let perp = res * plane_n.dot(r.normalize()).abs();
            sq += perp * perp;
            count += 1;
            depths.push(z_plane);
        }
        if count < search.min_inliers {
            return (None, on_floor);
        }
        let Some(sol) = ata.cholesky().map(|c| c.solve(&atb)) else {
            return (None, on_floor);
        };
        m = DVec3::new(sol[0], sol[1], sol[2]);
        used = count;
        rms = (sq / count as f64).sqrt();
    }
    // m·p = 1 ⇔ n'·p = 1/|m| with n' = m/|m| pointing away from the camera.
    let len = m.length();
    if !(len.is_finite() && len > 0.0) {
        return (None, on_floor);
    }
    let n = -m / len;
    let d = -1.0 / len;
    for (i, flag) in on_floor.iter_mut().enumerate() {
        let p = view.points[i];
        let r = (n.dot(p) - d).abs();
        *flag = p.z > 0.0 && r <= search.band_m.max(3.0 * sigma(p.z, p / p.z, n));
    }
    (
        Some(FloorObservation {
            normal: n,
            offset: d,
            inliers: used,
            rms_m: rms,
            median_depth_m: {
                depths.sort_unstable_by(f64::total_cmp);
                depths.get(depths.len() / 2).copied().unwrap_or(0.0)
            },
        }),
        on_floor,
    )
}
