//! Plane-to-plane (generalized) ICP residuals with per-point covariances
//! (the idea of Segal, Haehnel & Thrun 2009, "Generalized-ICP"), for the
//! multi-view merge.
//!
//! Every point carries a covariance (m², world frame of its view's input
//! pose): its neighbourhood's plane (`σ_t²` along the plane, `ε²` along the
//! normal) plus the depth sensor's noise ([`DepthNoise`]: `σ_axial(z)²`
//! along the camera ray, disparity quantisation `step²/12` along it too,
//! and `σ_lateral² = (jitter_px·z/f)²` across it). A correspondence x ↔ y
//! (x = Δ_a·p, y = Δ_b·q) contributes `dᵀ W d` with `d = x − y` and
//! `W = (C_y + R C_x Rᵀ)⁻¹` (R the rotation taking p's covariance to q's
//! frame); for a left update ξ_a its Jacobian is `J = [−[x]×, I]` (3×6) and
//! exactly `−J` for ξ_b (the cost is unchanged by a common motion, the
//! covariances moving with it), so the pair's `Σ w JᵀWJ`, `Σ w JᵀWd` stack
//! into the joint system exactly like point-to-plane's.

use super::Kernel;
use super::icp::{IcpTarget, NormalEquations};
use crate::calib::{Camera, SensorModel};
use crate::geom::RigidTransform;
use glam::{DMat3, DVec3, Vec3};
use rayon::prelude::*;

/// Source points per parallel work item (fixed: same sums whatever the
/// thread count).
const CHUNK: usize = 1024;

/// A depth camera's noise, enough to give each of its points a covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// The sensor model (axial noise, disparity, lateral jitter are used).
    pub sensor: SensorModelNoise,
    /// Horizontal focal length (px).
    pub fx: f64,
}

/// The parts of [`SensorModel`] that make noise (m, px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModelNoise {
    /// σ(z) = a + b·(z − z0)² (m): constant term a (m).
    pub axial_a: f64,
    /// Quadratic coefficient b (1/m).
    pub axial_b: f64,
    /// Reference depth z0 (m).
    pub axial_z0: f64,
    /// Projector-camera baseline (m) times sub-pixel steps, if the depth is
    /// disparity-quantised: a step is `z²/(fx·baseline·subpixel)`.
    pub disparity_baseline_subpixel: Option<f64>,
    /// Lateral jitter σ (px).
    pub lateral_jitter_px: f64,
}

impl DepthNoise {
    /// The noise of `camera` (its sensor model and fx).
    pub fn of_camera(camera: &Camera) -> DepthNoise {
        DepthNoise::new(&camera.sensor, camera.fx)
    }

    /// The noise of a sensor model with focal length `fx` (px).
    pub fn new(sensor: &SensorModel, fx: f64) -> DepthNoise {
        DepthNoise {
            sensor: SensorModelNoise {
                axial_a: sensor.axial_noise.a,
                axial_b: sensor.axial_noise.b,
                axial_z0: sensor.axial_noise.z0,
                disparity_baseline_subpixel: sensor
                    .disparity
                    .map(|d| d.baseline * d.subpixel)
                    .filter(|v| v.is_finite() && *v > 0.0),
                lateral_jitter_px: sensor.lateral_jitter_px,
            },
            fx,
        }
    }

    /// Variances (m²) along and across the ray of a point at depth `z_m`
    /// (m, along the optical axis): `(axial, lateral)`. Non-finite or
    /// negative inputs give 0.
    pub fn variances(&self, z_m: f64) -> (f64, f64) {
        let s = &self.sensor;
        let sigma = s.axial_a + s.axial_b * (z_m - s.axial_z0).powi(2);
        let mut axial = sigma * sigma;
        let fx_ok = self.fx.is_finite() && self.fx > 0.0;
        if let (Some(bs), true) = (s.disparity_baseline_subpixel, fx_ok) {
            let step = z_m * z_m / (self.fx * bs);
            axial += step * step / 12.0;
        }
        let lateral = if fx_ok {
            (s.lateral_jitter_px * z_m / self.fx).powi(2)
        } else {
            0.0
        };
        let clean = |v: f64| if v.is_finite() && v > 0.0 { v } else { 0.0 };
        (clean(axial), clean(lateral))
    }

    /// The sensor covariance (m², world) of `point` (m, world) seen by a
    /// camera at pose `camera_to_world`.
    pub fn covariance(&self, point: DVec3, camera_to_world: &RigidTransform) -> DMat3 {
        let ray = point - camera_to_world.translation;
        let z = (camera_to_world.rotation.transpose() * ray).z;
        let len = ray.length();
        if !(len.is_finite() && len > 0.0) {
            return DMat3::ZERO;
        }
        let u = ray / len;
        let (axial, lateral) = self.variances(z);
        let uut = outer(u, u);
        uut * axial + (DMat3::IDENTITY - uut) * lateral
    }
}

/// `a bᵀ`.
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// Settings of the plane part of a point's covariance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlaneCovariance {
    /// σ_t (m) along the neighbourhood plane: large lets a point slide
    /// along its plane (point-to-plane-like), small makes it a point.
    pub tangent_m: f64,
    /// ε (m) along the plane normal (the surface's own thickness).
    pub normal_m: f64,
}

/// Per point (m², world of the view's input pose): the plane covariance
/// `σ_t²(I − nnᵀ) + ε²nnᵀ` of its unit normal plus, if the view has a
/// noise model, its sensor covariance. A point without a finite normal
/// gets an isotropic `σ_t²` (it constrains little).
pub fn point_covariances(
    positions: &[Vec3],
    normals: &[Vec3],
    camera_to_world: &RigidTransform,
    noise: Option<&DepthNoise>,
    plane: &PlaneCovariance,
) -> Vec<DMat3> {
    let t2 = plane.tangent_m * plane.tangent_m;
    let e2 = plane.normal_m * plane.normal_m;
    positions
        .par_iter()
        .zip(normals)
        .map(|(p, n)| {
            let n = n.as_dvec3();
            let len = n.length();
            let base = if len.is_finite() && len > 0.0 {
                let n = n / len;
                let nnt = outer(n, n);
                (DMat3::IDENTITY - nnt) * t2 + nnt * e2
            } else {
                DMat3::IDENTITY * t2
            };
            match noise {
                Some(noise) if p.is_finite() => {
                    base + noise.covariance(p.as_dvec3(), camera_to_world)
                }
                _ => base,
            }
        })
        .collect()
}

/// One plane-to-plane correspondence pass of view a's points onto view b's
/// tree (see the module docs). `source_to_tree` maps a's stored points
/// into b's stored frame (`Δ_b⁻¹Δ_a`), `tree_to_world` is `Δ_b`. Pairs
/// farther than `max_distance` (m), or whose normals differ by more than the
/// angle of `cos_max_angle`, are rejected; the kernel weighs the residual
/// along the mean of both normals (m), so its `k` keeps its point-to-plane
/// meaning.
#[allow(clippy::too_many_arguments)]
pub(crate) fn plane_to_plane_equations(
    positions: &[Vec3],
    normals: &[Vec3],
    covariances: &[DMat3],
    stride: usize,
    target: &IcpTarget<'_>,
    target_covariances: &[DMat3],
    source_to_tree: &RigidTransform,
    tree_to_world: &RigidTransform,
    max_distance: f64,
    cos_max_angle: Option<f64>,
    kernel: &Kernel,
) -> NormalEquations {
    let stride = stride.max(1);
    let count = positions.len().div_ceil(stride);
    let s2t = source_to_tree.rotation;
    let t2w = tree_to_world.rotation;
    let parts: Vec<NormalEquations> = (0..count.div_ceil(CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let mut acc = NormalEquations::default();
            let end = ((chunk + 1) * CHUNK).min(count);
            for k in chunk * CHUNK..end {
                let i = k * stride;
                acc.considered += 1;
                let p = positions[i];
                if !p.is_finite() {
                    continue;
                }
                let q = source_to_tree.apply_point_f64(p.as_dvec3());
                let Some((j, d_sq)) = target.nearest_within(q, max_distance) else {
                    continue;
                };
                let (Some(n_t), Some(c_t)) = (target.normal(j), target_covariances.get(j)) else {
                    continue;
                };
                let ns = s2t * normals[i].as_dvec3();
                let ns_len = ns.length();
                if !(ns_len.is_finite() && ns_len > 0.0) {
                    continue;
                }
                let ns = ns / ns_len;
                if let Some(cos) = cos_max_angle
                    && ns.dot(n_t) < cos
                {
                    continue;
                }
                let y_tree = target.position(j);
                let c_x = s2t * covariances[i] * s2t.transpose();
                let sum = c_x + *c_t;
                if sum.determinant().abs() <= f64::MIN_POSITIVE {
                    continue;
                }
                let w_tree = sum.inverse();
                let w_world = t2w * w_tree * t2w.transpose();
                let x = tree_to_world.apply_point_f64(q);
                let y = tree_to_world.apply_point_f64(y_tree);
                let d = x - y;
                let mean_n = (ns + n_t).normalize_or_zero();
                let r = (t2w * mean_n).dot(d);
                let w = kernel.weight(r);
                if !(w > 0.0 && w.is_finite()) {
                    acc.inliers += 1;
                    acc.sum_dist_sq += d_sq;
                    continue;
                }
                add_3d(&mut acc, x, &w_world, d, w);
                acc.inliers += 1;
                acc.sum_dist_sq += d_sq;
            }
            acc
        })
        .collect();
    parts
        .iter()
        .fold(NormalEquations::default(), |a, b| a.merge(b))
}

/// Adds `w·JᵀWJ` and `w·JᵀWd` for `J = [−[x]×, I]` (d(ξ) ≈ d + ω×x + v).
#[allow(clippy::needless_range_loop)]
fn add_3d(acc: &mut NormalEquations, x: DVec3, w_mat: &DMat3, d: DVec3, w: f64) {
    // Rows of J (3×6): J·ξ = −[x]× ω + v = ω × x + v.
    let jrows: [[f64; 6]; 3] = [
        [0.0, x.z, -x.y, 1.0, 0.0, 0.0],
        [-x.z, 0.0, x.x, 0.0, 1.0, 0.0],
        [x.y, -x.x, 0.0, 0.0, 0.0, 1.0],
    ];
    let m = w_mat.to_cols_array_2d(); // m[col][row]
    // A = W J (3×6).
    let mut a = [[0.0; 6]; 3];
    for r in 0..3 {
        for c in 0..6 {
            a[r][c] = (0..3).map(|k| m[k][r] * jrows[k][c]).sum();
        }
    }
    let wd = *w_mat * d;
    let wd = [wd.x, wd.y, wd.z];
    for i in 0..6 {
        for j in 0..6 {
            acc.jtj[i][j] += w * (0..3).map(|k| jrows[k][i] * a[k][j]).sum::<f64>();
        }
        acc.jtr[i] += w * (0..3).map(|k| jrows[k][i] * wd[k]).sum::<f64>();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Jacobian matches a finite difference of `dᵀWd/2`'s gradient: the
    /// accumulated `JᵀWd` equals the derivative of the cost under a small
    /// left update of x.
    #[test]
    fn gradient_matches_finite_difference() {
        let x = DVec3::new(0.3, -0.7, 1.4);
        let y = DVec3::new(0.31, -0.69, 1.41);
        let w = DMat3::from_cols(
            DVec3::new(4.0, 0.5, 0.2),
            DVec3::new(0.5, 3.0, -0.1),
            DVec3::new(0.2, -0.1, 2.0),
        );
        let mut acc = NormalEquations::default();
        add_3d(&mut acc, x, &w, x - y, 1.0);
        let cost = |xi: &[f64; 6]| {
            let moved = super::super::icp::exp_update(xi).apply_point_f64(x);
            let d = moved - y;
            0.5 * d.dot(w * d)
        };
        for i in 0..6 {
            let h = 1e-7;
            let mut plus = [0.0; 6];
            plus[i] = h;
            let mut minus = [0.0; 6];
            minus[i] = -h;
            let fd = (cost(&plus) - cost(&minus)) / (2.0 * h);
            assert!(
                (fd - acc.jtr[i]).abs() < 1e-7,
                "{i}: {fd} vs {}",
                acc.jtr[i]
            );
        }
        // JᵀWJ is symmetric.
        for i in 0..6 {
            for j in 0..6 {
                assert!((acc.jtj[i][j] - acc.jtj[j][i]).abs() < 1e-12);
            }
        }
    }

    /// A Kinect-like sensor at 1.5 m: axial σ = a + b(z−z0)², the disparity
    /// step z²/(fx·B·s) adds step²/12, lateral = (0.5 px · z / fx)².
    #[test]
    fn sensor_variances_follow_the_model() {
        let noise = DepthNoise {
            sensor: SensorModelNoise {
                axial_a: 0.0012,
                axial_b: 0.0019,
                axial_z0: 0.4,
                disparity_baseline_subpixel: Some(0.075 * 8.0),
                lateral_jitter_px: 0.5,
            },
            fx: 525.0,
        };
        let (axial, lateral) = noise.variances(1.5);
        let sigma = 0.0012 + 0.0019 * 1.1f64.powi(2);
        let step = 2.25 / (525.0 * 0.6);
        assert!((axial - (sigma * sigma + step * step / 12.0)).abs() < 1e-15);
        assert!((lateral - (0.5 * 1.5 / 525.0f64).powi(2)).abs() < 1e-15);
        // Along the ray the covariance is the axial variance, across it the
        // lateral one.
        let pose = RigidTransform::IDENTITY;
        let c = noise.covariance(DVec3::new(0.0, 0.0, 1.5), &pose);
        assert!((c.z_axis.z - axial).abs() < 1e-15);
        assert!((c.x_axis.x - lateral).abs() < 1e-15);
        assert!(c.x_axis.z.abs() < 1e-18);
    }
}
