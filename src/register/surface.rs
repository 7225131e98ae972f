//! Local quadric surface fits: the multi-view refinement's denoised surface
//! and normals when `MultiviewOptions::quadric` is set
//! (docs/registration.md, "The denoised surface's own bias").
//!
//! Around a point `p` (m) with a first normal estimate `n` (the PCA normal
//! of its neighbourhood), take the orthonormal frame `(e₁, e₂, n)` with its
//! origin at `p` and, for every neighbour `q` within the radius `r`, the
//! local coordinates `s = (q − p)·e₁ / r`, `t = (q − p)·e₂ / r` (unitless,
//! |s|, |t| ≤ 1) and height `w = (q − p)·n` (m). Least squares fits the
//! height field
//!
//! `w(s, t) = a s² + b s t + c t² + d s + e t + f`
//!
//! (normal equations `A x = b`, `A = Σ φ φᵀ`, `b = Σ φ w`,
//! `φ = [s², st, t², s, t, 1]`, Cholesky). The surface point is
//! `p + f n` and its normal `normalize(n − (d / r) e₁ − (e / r) e₂)`.
//!
//! Why not the plane: projecting `p` onto its neighbourhood's PCA plane
//! through the neighbourhood mean moves it by the mean height of the patch
//! above the tangent plane at `p`: on a surface of curvature κ that is
//! κ r² / 4 for a full disk around `p`, but a different amount where the
//! neighbourhood is cut off on one side (a view's silhouette, a hole), and
//! the PCA normal there is the patch's mean normal rather than `p`'s. The
//! overlap strips between the booth's views lie at one view's silhouette
//! and in the other's interior, so the plane moves the same surface by
//! different amounts in the two views: exact depth images merged with the
//! plane end 4.8 mm from the truth, without denoising 0.6 mm. The quadric's
//! value and slope at `p` are exact on any locally quadratic surface, for
//! any shape of neighbourhood that determines them.
//!
//! The price is variance: evaluating the fit at the edge of a one-sided
//! neighbourhood is an extrapolation. `var(f) = σ² (A⁻¹)₅₅` for a height
//! noise σ; where `(A⁻¹)₅₅ > 1` (the fitted height is noisier than the
//! measured point itself) no fit is returned and the caller keeps the
//! measurement.

use glam::{DVec3, Vec3};

/// Fewer neighbours than this (the point included) give no fit: six
/// unknowns, and twice that many points before the fit averages anything.
pub(crate) const MIN_QUADRIC_NEIGHBOURS: usize = 12;

/// A quadric fit's result at the point it was fitted around.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct QuadricFit {
    /// The fitted surface point `p + f n` (m).
    pub point: DVec3,
    /// The fitted surface's unit normal at that point, on `n`'s side.
    pub normal: DVec3,
}

/// The degree-2 height-field fit around `p` (module docs): `n` a unit
/// normal estimate, `neighbours` the points within `radius` (m) of `p`
/// (`p` itself may be among them). `None` with fewer than
/// [`MIN_QUADRIC_NEIGHBOURS`], a singular system, a fitted height noisier
/// than the point (`(A⁻¹)₅₅ > 1`), or non-finite input.
pub(crate) fn fit_quadric(
    p: DVec3,
    n: DVec3,
    neighbours: &[Vec3],
    radius: f64,
) -> Option<QuadricFit> {
    let usable = neighbours.len() >= MIN_QUADRIC_NEIGHBOURS
        && radius.is_finite()
        && radius > 0.0
        && p.is_finite()
        && n.is_finite();
    if !usable {
        return None;
    }
    let n = n.try_normalize()?;
    let (e1, e2) = n.any_orthonormal_pair();
    let inv_r = 1.0 / radius;
    let mut a = nalgebra::Matrix6::<f64>::zeros();
    let mut b = nalgebra::Vector6::<f64>::zeros();
    for q in neighbours {
        let d = q.as_dvec3() - p;
        let (s, t, w) = (d.dot(e1) * inv_r, d.dot(e2) * inv_r, d.dot(n));
        let phi = nalgebra::Vector6::new(s * s, s * t, t * t, s, t, 1.0);
        a += phi * phi.transpose();
        b += phi * w;
    }
    let chol = nalgebra::Cholesky::new(a)?;
    let x = chol.solve(&b);
    let mut unit = nalgebra::Vector6::zeros();
    unit[5] = 1.0;
    let inflation = chol.solve(&unit)[5];
    let determined = inflation.is_finite()
        && inflation > 0.0
        && inflation <= 1.0
        && x.iter().all(|v| v.is_finite());
    if !determined {
        return None;
    }
    let normal = (n - e1 * (x[3] * inv_r) - e2 * (x[4] * inv_r)).try_normalize()?;
    Some(QuadricFit {
        point: p + n * x[5],
        normal,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Points of a sphere of radius `big_r` centred at the origin, on a
    /// grid of spacing `h` (m) over the cap z > 0 within `radius` of the
    /// pole, kept where `keep(x, y)`.
    fn cap(big_r: f64, radius: f64, h: f64, keep: impl Fn(f64, f64) -> bool) -> Vec<Vec3> {
        let mut out = Vec::new();
        let k = (radius / h).ceil() as i32;
        for i in -k..=k {
            for j in -k..=k {
                let (x, y) = (i as f64 * h, j as f64 * h);
                let z = (big_r * big_r - x * x - y * y).sqrt();
                let q = DVec3::new(x, y, z);
                if (q - DVec3::new(0.0, 0.0, big_r)).length() <= radius && keep(x, y) {
                    out.push(q.as_vec3());
                }
            }
        }
        out
    }

    /// On a sphere of radius 15 cm (a torso's curvature), a full and a
    /// half (silhouette-cut) 2.5 cm neighbourhood of the pole: the fitted
    /// point stays on the sphere within 0.01 mm and the normal within
    /// 0.05°, where the neighbourhood-mean plane moves the pole by the
    /// patch's mean height (0.5-1 mm, different in the two cases).
    #[test]
    fn quadric_is_exact_on_a_sphere_for_full_and_cut_neighbourhoods() {
        let (big_r, radius) = (0.15, 0.025);
        let pole = DVec3::new(0.0, 0.0, big_r);
        for (name, half) in [("full", false), ("half", true)] {
            let pts = cap(big_r, radius, 0.004, |x, _| !half || x >= 0.0);
            // A slightly wrong first normal (the PCA's of a cut patch).
            let n0 = DVec3::new(0.05, 0.02, 1.0).normalize();
            let fit = fit_quadric(pole, n0, &pts, radius).expect(name);
            let height = fit.point.length() - big_r;
            assert!(height.abs() < 1e-5, "{name}: off the sphere by {height} m");
            let angle = fit.normal.angle_between(DVec3::Z).to_degrees();
            assert!(angle < 0.05, "{name}: normal off by {angle}°");
            // What the plane through the mean would do.
            let mean = pts.iter().fold(DVec3::ZERO, |s, q| s + q.as_dvec3()) / pts.len() as f64;
            let plane_move = (mean - pole).z;
            assert!(
                plane_move < -4e-4,
                "{name}: plane moves the pole by {plane_move} m"
            );
        }
    }

    /// ±1 mm of uniform height noise on a flat 2.5 cm disk: the fitted
    /// height at the centre is within 0.5 mm, much closer than the noise,
    /// for 50 seeded trials (RMS < 0.3 mm; one point's RMS is 0.58 mm).
    #[test]
    fn quadric_averages_noise_on_a_plane() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let radius = 0.025;
        let mut sum_sq = 0.0;
        let trials = 50;
        for _ in 0..trials {
            let pts: Vec<Vec3> = cap(1e6, radius, 0.004, |_, _| true)
                .into_iter()
                .map(|q| {
                    Vec3::new(
                        q.x,
                        q.y,
                        (q.z as f64 - 1e6) as f32 + rng.random_range(-0.001..0.001),
                    )
                })
                .collect();
            let p = pts[pts.len() / 2].as_dvec3();
            let fit = fit_quadric(p, DVec3::Z, &pts, radius).expect("a fit");
            assert!(fit.point.z.abs() < 5e-4, "{}", fit.point.z);
            sum_sq += fit.point.z * fit.point.z;
        }
        let rms = (sum_sq / trials as f64).sqrt();
        assert!(rms < 3e-4, "RMS {rms} m");
    }

    /// Too few points, points on a line (singular), and non-finite input
    /// give no fit.
    #[test]
    fn degenerate_neighbourhoods_give_no_fit() {
        let few: Vec<Vec3> = (0..5)
            .map(|i| Vec3::new(i as f32 * 0.004, 0.0, 0.0))
            .collect();
        assert!(fit_quadric(DVec3::ZERO, DVec3::Z, &few, 0.025).is_none());
        let line: Vec<Vec3> = (0..20)
            .map(|i| Vec3::new(i as f32 * 0.001, 0.0, 0.0))
            .collect();
        assert!(fit_quadric(DVec3::ZERO, DVec3::Z, &line, 0.025).is_none());
        let disk = cap(1e6, 0.025, 0.004, |_, _| true)
            .into_iter()
            .map(|q| Vec3::new(q.x, q.y, 0.0))
            .collect::<Vec<_>>();
        assert!(fit_quadric(DVec3::ZERO, DVec3::Z, &disk, 0.025).is_some());
        assert!(fit_quadric(DVec3::NAN, DVec3::Z, &disk, 0.025).is_none());
        assert!(fit_quadric(DVec3::ZERO, DVec3::ZERO, &disk, 0.025).is_none());
        assert!(fit_quadric(DVec3::ZERO, DVec3::Z, &disk, 0.0).is_none());
    }
}
