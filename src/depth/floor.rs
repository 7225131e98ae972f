//! Floor removal (DESIGN.md §5, "Depth to points"): a seeded RANSAC for the
//! plane near the rig's floor `y = floor.height` in the world frame.
//!
//! Each iteration draws three distinct points (ChaCha8, [`FloorOptions::seed`])
//! among the *candidates* — points with `|y − height| ≤ max_height_offset +
//! r·tan(max_normal_angle) + tolerance`, `r` the point's horizontal distance
//! from the world origin (a point further from the floor cannot lie on an
//! acceptable plane) — and forms their plane `n·x = offset` with `n.y ≥ 0`.
//! The plane is accepted only if `n` is within
//! [`FloorOptions::max_normal_angle_deg`] (10°) of +Y and its height at the
//! origin (`offset / n.y`) is within [`FloorOptions::max_height_offset`]
//! (0.1 m) of `floor.height`. Its inliers are the points with
//! `|n·x − offset| ≤ floor.tolerance`. The accepted plane with most inliers
//! is refined by least squares (the covariance's smallest eigenvector through
//! the inliers' centroid) twice, re-selecting the inliers each time, and is
//! kept only if the refined plane is still acceptable.

use crate::calib::Floor;
use crate::geom::PointCloud;
use glam::DVec3;
use nalgebra::{Matrix3, SymmetricEigen};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::filters::retain_cloud;

/// RANSAC settings of the floor search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorOptions {
    /// Number of RANSAC draws (default 256).
    pub iterations: usize,
    /// Largest angle between the plane normal and +Y (degrees, default 10).
    pub max_normal_angle_deg: f64,
    /// Largest difference between the plane's height at the origin and the
    /// rig's floor height (m, default 0.1).
    pub max_height_offset: f64,
    /// Seed of the ChaCha8 generator (default 0).
    pub seed: u64,
}

impl Default for FloorOptions {
    fn default() -> Self {
        FloorOptions {
            iterations: 256,
            max_normal_angle_deg: 10.0,
            max_height_offset: 0.1,
            seed: 0,
        }
    }
}

/// A plane `normal · x = offset` in the world frame (`normal` unit, with
/// `normal.y ≥ 0`; `offset` in m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal (world frame).
    pub normal: DVec3,
    /// Signed distance of the plane from the origin along `normal` (m).
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` from the plane (m, positive above).
    pub fn distance(&self, p: DVec3) -> f64 {
        self.normal.dot(p) - self.offset
    }

    /// Angle between the normal and +Y (degrees).
    pub fn tilt_deg(&self) -> f64 {
        self.normal.y.clamp(-1.0, 1.0).acos().to_degrees()
    }

    /// Height of the plane on the Y axis (m): `offset / normal.y`.
    pub fn height_at_origin(&self) -> f64 {
        self.offset / self.normal.y
    }
}

/// The floor found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorFit {
    /// The refined plane (world frame).
    pub plane: Plane,
    /// Points within `floor.tolerance` of it.
    pub inliers: usize,
}

fn acceptable(plane: &Plane, floor: &Floor, options: &FloorOptions) -> bool {
    plane.normal.y > 0.0
        && plane.tilt_deg() <= options.max_normal_angle_deg
        && (plane.height_at_origin() - floor.height).abs() <= options.max_height_offset
}

fn plane_through(a: DVec3, b: DVec3, c: DVec3) -> Option<Plane> {
    let n = (b - a).cross(c - a);
    let len = n.length();
    if !(len.is_finite() && len > 1e-12) {
        return None;
    }
    let n = if n.y < 0.0 { -n / len } else { n / len };
    Some(Plane {
        normal: n,
        offset: n.dot(a),
    })
}

fn least_squares_plane(points: &[DVec3]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let c = points.iter().fold(DVec3::ZERO, |s, &p| s + p) / points.len() as f64;
    let mut m = Matrix3::<f64>::zeros();
    for p in points {
        let d = *p - c;
        let d = nalgebra::Vector3::new(d.x, d.y, d.z);
        m += d * d.transpose();
    }
    let eig = SymmetricEigen::new(m);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(imin);
    let n = DVec3::new(v[0], v[1], v[2]).normalize_or_zero();
    if n == DVec3::ZERO {
        return None;
    }
    let n = if n.y < 0.0 { -n } else { n };
    Some(Plane {
        normal: n,
        offset: n.dot(c),
    })
}

/// Finds the floor among `cloud_world`'s points (module docs); `None` if no
/// acceptable plane was found.
pub fn find_floor(
    cloud_world: &PointCloud,
    floor: &Floor,
    options: &FloorOptions,
) -> Option<FloorFit> {
    let points: Vec<DVec3> = cloud_world.positions.iter().map(|p| p.as_dvec3()).collect();
    let tan = options.max_normal_angle_deg.to_radians().tan();
    let candidates: Vec<usize> = (0..points.len())
        .filter(|&i| {
            let p = points[i];
            let r = (p.x * p.x + p.z * p.z).sqrt();
            (p.y - floor.height).abs() <= options.max_height_offset + r * tan + floor.tolerance
        })
        .collect();
    if candidates.len() < 3 {
        return None;
    }
    // Every inlier of an acceptable plane (tilt θ ≤ max angle, height at
    // the origin h₀ within max_height_offset of the floor) is in `near`:
    // |n·p − offset| ≤ tol with n.y = cos θ gives
    // |p.y − h₀| ≤ tol / cos θ + r·tan θ. Counting there gives the same
    // counts as over every point, at a fraction of the cost.
    let cos = options.max_normal_angle_deg.to_radians().cos();
    let reach = if cos > 1e-6 {
        options.max_height_offset + floor.tolerance / cos + 1e-9
    } else {
        f64::INFINITY
    };
    let near: Vec<DVec3> = points
        .iter()
        .copied()
        .filter(|p| {
            let r = (p.x * p.x + p.z * p.z).sqrt();
            (p.y - floor.height).abs() <= reach + r * tan.abs()
        })
        .collect();
    let count_all = |plane: &Plane| {
        points
            .iter()
            .filter(|&&p| plane.distance(p).abs() <= floor.tolerance)
            .count()
    };
    let count = |plane: &Plane| {
        near.iter()
            .filter(|&&p| plane.distance(p).abs() <= floor.tolerance)
            .count()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..options.iterations {
        let n = candidates.len();
        let a = rng.random_range(0..n);
        let b = rng.random_range(0..n);
        let c = rng.random_range(0..n);
        if a == b || b == c || a == c {
            continue;
        }
        let Some(plane) = plane_through(
            points[candidates[a]],
            points[candidates[b]],
            points[candidates[c]],
        ) else {
            continue;
        };
        if !acceptable(&plane, floor, options) {
            continue;
        }
        let inliers = count(&plane);
        if best.is_none_or(|(_, k)| inliers > k) {
            best = Some((plane, inliers));
        }
    }
    let (mut plane, _) = best?;
    for _ in 0..2 {
        let inl: Vec<DVec3> = points
            .iter()
            .copied()
            .filter(|&p| plane.distance(p).abs() <= floor.tolerance)
            .collect();
        plane = least_squares_plane(&inl)?;
    }
    if !acceptable(&plane, floor, options) {
        return None;
    }
    Some(FloorFit {
        plane,
        inliers: count_all(&plane),
    })
}

/// Finds the floor ([`find_floor`]) and removes its inliers from
/// `cloud_world`; `None` (and nothing removed) if no floor was found.
pub fn remove_floor(
    cloud_world: &mut PointCloud,
    floor: &Floor,
    options: &FloorOptions,
) -> Option<FloorFit> {
    let fit = find_floor(cloud_world, floor, options)?;
    remove_plane_band(cloud_world, &fit.plane, floor.tolerance);
    Some(fit)
}

/// Removes the points within `tolerance` (m) of `plane` from `cloud_world`;
/// returns how many were removed.
pub fn remove_plane_band(cloud_world: &mut PointCloud, plane: &Plane, tolerance: f64) -> usize {
    let keep: Vec<bool> = cloud_world
        .positions
        .iter()
        .map(|p| plane.distance(p.as_dvec3()).abs() > tolerance)
        .collect();
    retain_cloud(cloud_world, &keep)
}
