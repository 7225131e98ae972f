//! One view's cloud as the joint refinement uses it (world frame, m, with
//! normals): radius and plane outliers left out, normals re-estimated from
//! each point's neighbourhood (the principal axis of least spread, or a
//! quadric height field) and optionally the points moved onto that
//! denoised surface, then points whose normal is more than
//! `max_incidence_deg` from the ray to their own camera dropped. The merged
//! cloud keeps the points as measured; only the refinement sees these.

use super::{MultiviewOptions, View};
use crate::geom::PointCloud;
use crate::register::neighbourhood::{Moments, map_neighbourhoods, neighbourhood_moments};
use rayon::prelude::*;
use std::borrow::Cow;

/// The views as the refinement uses them ([`refinement_cloud`] of each,
/// in parallel); borrowed unchanged when neither `normal_radius > 0` nor
/// `max_incidence_deg < 90`.
pub(super) fn prepare_views<'a>(views: &'a [View], options: &MultiviewOptions) -> Cow<'a, [View]> {
    if !(options.normal_radius > 0.0 || options.max_incidence_deg < 90.0) {
        return Cow::Borrowed(views);
    }
    Cow::Owned(
        views
            .par_iter()
            .map(|v| View {
                points_world: refinement_cloud(
                    &v.points_world,
                    v.camera_to_world.translation,
                    options,
                ),
                ..v.clone()
            })
            .collect(),
    )
}

/// One view's cloud (world frame, m, with normals) as the refinement uses
/// it: when `normal_radius > 0`, outliers left out ([`outliers`],
/// `outlier_*` options) and neighbourhood normals (and, with `denoise`, the
/// denoised surface: plane or `quadric`) computed on what is left; then
/// points facing away from `camera_centre` (world, m) by more than
/// `max_incidence_deg` dropped. Public for diagnostics (how far the
/// refinement's surface lies from the truth, tests/merge.rs).
pub fn refinement_cloud(
    cloud: &PointCloud,
    camera_centre: glam::DVec3,
    options: &MultiviewOptions,
) -> PointCloud {
    let surface = if options.normal_radius > 0.0 {
        let flagged = outliers(
            cloud,
            options.normal_radius,
            options.outlier_min_neighbours,
            options.outlier_plane_sigma,
        );
        let cleaned = if flagged.iter().any(|&f| f) {
            let mut kept = cloud.clone();
            let keep: Vec<bool> = flagged.iter().map(|f| !f).collect();
            crate::depth::retain_cloud(&mut kept, &keep);
            Cow::Owned(kept)
        } else {
            Cow::Borrowed(cloud)
        };
        with_neighbourhood_normals(
            &cleaned,
            options.normal_radius,
            options.denoise,
            options.quadric,
        )
    } else {
        cloud.clone()
    };
    facing_camera(surface, camera_centre, options.max_incidence_deg)
}

/// The points of `cloud` (m, world, with normals) whose normal is within
/// `max_deg` of the ray to `centre` (the camera centre, m, world); all of
/// them when `max_deg ≥ 90` or the cloud has no normals.
fn facing_camera(cloud: PointCloud, centre: glam::DVec3, max_deg: f64) -> PointCloud {
    let Some(normals) = cloud.normals.as_deref() else {
        return cloud;
    };
    if max_deg >= 90.0 {
        return cloud;
    }
    let cos = max_deg.to_radians().cos();
    let keep: Vec<bool> = cloud
        .positions
        .iter()
        .zip(normals)
        .map(|(p, n)| {
            let ray = centre - p.as_dvec3();
            let len = ray.length() * n.as_dvec3().length();
            len > 0.0 && n.as_dvec3().dot(ray).abs() >= cos * len
        })
        .collect();
    let pick = |v: &[Vec3Like]| -> Vec<Vec3Like> {
        v.iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(x, _)| *x)
            .collect()
    };
    PointCloud {
        positions: pick(&cloud.positions),
        normals: Some(pick(normals)),
        colors: cloud.colors.as_ref().map(|c| {
            c.iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(x, _)| *x)
                .collect()
        }),
        camera_ids: cloud.camera_ids.as_ref().map(|c| {
            c.iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(x, _)| *x)
                .collect()
        }),
    }
}

type Vec3Like = glam::Vec3;

/// Fewest neighbours (the point included) a neighbourhood normal needs;
/// points with fewer keep their input normal.
const MIN_NORMAL_NEIGHBOURS: usize = 6;

/// Smallest σ of the plane outlier test (m): 0.1 mm, far below any depth
/// sensor's noise and far above f32 rounding.
const MIN_PLANE_SIGMA_M: f64 = 1e-4;

/// The plane fitted to a neighbourhood (moments taken about `p`, m): unit
/// normal (eigenvector of the smallest eigenvalue of the scatter), the
/// neighbourhood mean (m) and that smallest eigenvalue (Σ of squared
/// distances to the plane, m²). `None` below [`MIN_NORMAL_NEIGHBOURS`]
/// points or for a line, a single point or a non-finite result.
fn fit_plane(m: &Moments, p: glam::DVec3) -> Option<(glam::DVec3, glam::DVec3, f64)> {
    if m.count < MIN_NORMAL_NEIGHBOURS {
        return None;
    }
    let eigen = nalgebra::SymmetricEigen::new(m.scatter());
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eigen.eigenvalues[i].total_cmp(&eigen.eigenvalues[j]));
    // A line or a single point has no plane.
    if eigen.eigenvalues[order[1]].is_nan() || eigen.eigenvalues[order[1]] <= 0.0 {
        return None;
    }
    let e = eigen.eigenvectors.column(order[0]);
    let n = glam::DVec3::new(e[0], e[1], e[2]);
    let len = n.length();
    if !(len.is_finite() && len > 0.0) {
        return None;
    }
    Some((n / len, m.mean(p), eigen.eigenvalues[order[0]].max(0.0)))
}

/// `cloud` (m, with unit normals) with every normal replaced by the
/// eigenvector of the smallest eigenvalue of the covariance of the points
/// within `radius` (m), flipped to agree with the input normal (which faces
/// the camera); with `project`, every point moved onto that plane through
/// the neighbourhood mean. With `quadric`, normal and (with `project`)
/// point come from the quadric height field fitted around each point
/// ([`crate::register::surface`]) instead, where it exists (else the
/// plane's normal and the measured point). Points with fewer than [`MIN_NORMAL_NEIGHBOURS`]
/// neighbours, non-finite points and degenerate neighbourhoods keep their
/// input normal and position. A cloud without normals is returned
/// unchanged. Neighbourhoods from [`neighbourhood_moments`] (exactly the
/// points a kd-tree radius query returns).
pub(crate) fn with_neighbourhood_normals(
    cloud: &PointCloud,
    radius: f64,
    project: bool,
    quadric: bool,
) -> PointCloud {
    let Some(input) = cloud.normals.as_deref() else {
        return cloud.clone();
    };
    let moments = neighbourhood_moments(&cloud.positions, radius);
    let planes: Vec<Option<(glam::DVec3, glam::DVec3)>> = cloud
        .positions
        .par_iter()
        .zip(input)
        .zip(&moments)
        .map(|((p, n_in), m)| {
            let (n, mean, _) = m.as_ref().and_then(|m| fit_plane(m, p.as_dvec3()))?;
            Some((if n.dot(n_in.as_dvec3()) < 0.0 { -n } else { n }, mean))
        })
        .collect();
    let fitted: Vec<(glam::Vec3, glam::Vec3)> = if quadric {
        let fits = map_neighbourhoods(&cloud.positions, radius, |i, p, neighbours| {
            let (n, _) = planes[i]?;
            crate::register::surface::fit_quadric(p.as_dvec3(), n, neighbours, radius)
        });
        cloud
            .positions
            .iter()
            .zip(input)
            .zip(planes.iter().zip(fits))
            .map(|((p, n_in), (plane, fit))| match (plane, fit.flatten()) {
                (_, Some(f)) => (
                    if project { f.point.as_vec3() } else { *p },
                    f.normal.as_vec3(),
                ),
                (Some((n, _)), None) => (*p, n.as_vec3()),
                (None, None) => (*p, *n_in),
            })
            .collect()
    } else {
        cloud
            .positions
            .iter()
            .zip(input)
            .zip(&planes)
            .map(|((p, n_in), plane)| match plane {
                Some((n, mean)) => {
                    let pd = p.as_dvec3();
                    let moved = if project {
                        (pd - *n * n.dot(pd - *mean)).as_vec3()
                    } else {
                        *p
                    };
                    (moved, n.as_vec3())
                }
                None => (*p, *n_in),
            })
            .collect()
    };
    PointCloud {
        positions: fitted.iter().map(|f| f.0).collect(),
        normals: Some(fitted.iter().map(|f| f.1).collect()),
        ..cloud.clone()
    }
}

/// Which points of `cloud` (m) are outliers for the refinement: fewer than
/// `min_neighbours` points (itself included) within `radius` (m) — radius
/// outlier removal, as Open3D's `remove_radius_outlier` — or, when
/// `plane_sigma > 0`, farther from their neighbourhood's fitted plane than
/// `plane_sigma · σ` with `σ² = λ_min / n` the mean squared distance of the
/// neighbourhood to that plane (at least [`MIN_PLANE_SIGMA_M`], so an exact
/// plane's rounding flags nothing). Non-finite points are not flagged (no view
/// of them is used anyway). 0 disables either test.
pub(crate) fn outliers(
    cloud: &PointCloud,
    radius: f64,
    min_neighbours: usize,
    plane_sigma: f64,
) -> Vec<bool> {
    if min_neighbours == 0 && plane_sigma <= 0.0 {
        return vec![false; cloud.len()];
    }
    let moments = neighbourhood_moments(&cloud.positions, radius);
    cloud
        .positions
        .par_iter()
        .zip(&moments)
        .map(|(p, m)| {
            let Some(m) = m else {
                return false;
            };
            if m.count < min_neighbours {
                return true;
            }
            if plane_sigma > 0.0 {
                let pd = p.as_dvec3();
                if let Some((n, mean, lambda)) = fit_plane(m, pd) {
                    let sigma = (lambda / m.count as f64).sqrt().max(MIN_PLANE_SIGMA_M);
                    return n.dot(pd - mean).abs() > plane_sigma * sigma;
                }
            }
            false
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec3, Vec3};

    /// A noisy-normal grid on the plane z = 1 (normals tilted by up to
    /// ±0.3 rad, facing −z): the neighbourhood normals are (0, 0, −1) to
    /// 1e-6, with the input orientation kept.
    #[test]
    fn neighbourhood_normals_recover_a_plane_and_keep_orientation() {
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                positions.push(Vec3::new(i as f32 * 0.005, j as f32 * 0.005, 1.0));
                let t = ((i * 7 + j * 3) % 11) as f32 / 10.0 - 0.5;
                normals.push(Vec3::new(0.6 * t, -0.4 * t, -1.0).normalize());
            }
        }
        let cloud = PointCloud {
            positions,
            normals: Some(normals),
            ..Default::default()
        };
        let out = with_neighbourhood_normals(&cloud, 0.012, false, false);
        let n = out.normals.as_ref().unwrap();
        assert_eq!(n.len(), 400);
        for v in n {
            assert!(
                (v.as_dvec3() - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-6,
                "{v}"
            );
        }
        // Too small a radius (no neighbour besides the point): input kept.
        let same = with_neighbourhood_normals(&cloud, 0.001, false, false);
        assert_eq!(same.normals, cloud.normals);
    }

    /// A grid on z = 1 with ±2 mm of alternating noise along z: denoised,
    /// every interior point lies within 0.3 mm of the plane (its
    /// neighbourhood's fitted plane), while without `project` the noise stays.
    #[test]
    fn denoise_projects_points_onto_their_neighbourhood_plane() {
        let mut positions = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                let noise = if (i + j) % 2 == 0 { 0.002 } else { -0.002 };
                positions.push(Vec3::new(i as f32 * 0.005, j as f32 * 0.005, 1.0 + noise));
            }
        }
        let cloud = PointCloud {
            normals: Some(vec![Vec3::new(0.0, 0.0, -1.0); positions.len()]),
            positions,
            ..Default::default()
        };
        let radius = 0.025;
        let denoised = with_neighbourhood_normals(&cloud, radius, true, false);
        let kept = with_neighbourhood_normals(&cloud, radius, false, false);
        let interior = |p: &Vec3| {
            p.x > radius as f32
                && p.x < 0.145 - radius as f32
                && p.y > radius as f32
                && p.y < 0.145 - radius as f32
        };
        let mut checked = 0;
        for (d, k) in denoised.positions.iter().zip(&kept.positions) {
            if interior(k) {
                assert!((d.z - 1.0).abs() < 3e-4, "{d}");
                assert!(((k.z - 1.0).abs() - 0.002).abs() < 1e-6);
                assert!((d.x - k.x).abs() < 1e-4 && (d.y - k.y).abs() < 1e-4);
                checked += 1;
            }
        }
        assert_eq!(checked, 18 * 18);
    }

    /// A 40×40 grid (5 mm) on z = 1 with ±1 mm of alternating noise, three
    /// isolated points 20 cm away and one point 1.5 cm off the plane in the
    /// grid's middle: 8 neighbours within 2.5 cm flag exactly the isolated
    /// three, the 3σ plane test adds the off-plane one, and no grid point
    /// is flagged either way; both tests off flag nothing.
    #[test]
    fn outliers_flags_isolated_and_off_plane_points_only() {
        let mut positions = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let noise = if (i + j) % 2 == 0 { 0.001 } else { -0.001 };
                positions.push(Vec3::new(i as f32 * 0.005, j as f32 * 0.005, 1.0 + noise));
            }
        }
        let grid = positions.len();
        positions.push(Vec3::new(0.1, 0.1, 1.2));
        positions.push(Vec3::new(-0.2, 0.1, 1.0));
        positions.push(Vec3::new(0.1, 0.5, 0.9));
        positions.push(Vec3::new(0.1025, 0.1025, 1.015));
        let cloud = PointCloud {
            normals: Some(vec![Vec3::new(0.0, 0.0, -1.0); positions.len()]),
            positions,
            ..Default::default()
        };
        let flagged = |min, sigma| -> Vec<usize> {
            outliers(&cloud, 0.025, min, sigma)
                .iter()
                .enumerate()
                .filter(|(_, f)| **f)
                .map(|(i, _)| i)
                .collect()
        };
        assert_eq!(flagged(8, 0.0), vec![grid, grid + 1, grid + 2]);
        assert_eq!(flagged(8, 3.0), vec![grid, grid + 1, grid + 2, grid + 3]);
        assert!(flagged(0, 0.0).is_empty());
    }

    /// Points whose normal is 30° / 80° from the ray to the camera: a 65°
    /// limit keeps the first only, 90° keeps both.
    #[test]
    fn facing_camera_drops_grazing_points() {
        let tilt = |deg: f64| {
            let r = deg.to_radians();
            Vec3::new(r.sin() as f32, 0.0, -r.cos() as f32)
        };
        let cloud = PointCloud {
            positions: vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, 1.0)],
            normals: Some(vec![tilt(30.0), tilt(80.0)]),
            camera_ids: Some(vec![4, 5]),
            ..Default::default()
        };
        let kept = facing_camera(cloud.clone(), DVec3::ZERO, 65.0);
        assert_eq!(kept.len(), 1);
        assert_eq!(kept.camera_ids, Some(vec![4]));
        assert_eq!(facing_camera(cloud, DVec3::ZERO, 90.0).len(), 2);
    }
}
