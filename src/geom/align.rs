//! Closed-form rigid alignment of corresponding point sets (Kabsch /
//! Umeyama without scale): the rotation `R` and translation `t` minimising
//! `Σ_i |R·a_i + t − b_i|²`.
//!
//! With centroids `ā`, `b̄` and the cross-covariance `H = Σ (a_i − ā)(b_i − b̄)ᵀ
//! = U Σ Vᵀ`, the optimum is `R = V · diag(1, 1, d) · Uᵀ` with
//! `d = sign(det(V Uᵀ))` (no reflection) and `t = b̄ − R ā`. Sums in f64.

use super::RigidTransform;
use super::convert::na_to_dmat3;
use glam::{DVec3, Vec3};
use nalgebra::{Matrix3, Vector3};

/// The rigid transform taking `source[i]` closest to `target[i]` in the least
/// squares sense (module docs). `None` when the slices differ in length, hold
/// fewer than three points, contain a non-finite coordinate, or the SVD does
/// not converge.
pub fn rigid_fit(source: &[Vec3], target: &[Vec3]) -> Option<RigidTransform> {
    if source.len() != target.len() || source.len() < 3 {
        return None;
    }
    let n = source.len() as f64;
    let mut ca = DVec3::ZERO;
    let mut cb = DVec3::ZERO;
    for (a, b) in source.iter().zip(target) {
        if !a.is_finite() || !b.is_finite() {
            return None;
        }
        ca += a.as_dvec3();
        cb += b.as_dvec3();
    }
    ca /= n;
    cb /= n;
    let mut h = Matrix3::<f64>::zeros();
    for (a, b) in source.iter().zip(target) {
        let da = a.as_dvec3() - ca;
        let db = b.as_dvec3() - cb;
        h += Vector3::new(da.x, da.y, da.z) * Vector3::new(db.x, db.y, db.z).transpose();
    }
    let svd = h.try_svd(true, true, 4.0 * f64::EPSILON, 1000)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = na_to_dmat3(&r);
    let translation = cb - rotation * ca;
    Some(RigidTransform::new(rotation, translation))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_rigid_motion_exactly() {
        let pts: Vec<Vec3> = (0..50)
            .map(|i| {
                let t = i as f32 * 0.37;
                Vec3::new(t.sin(), (1.3 * t).cos(), 0.1 * t)
            })
            .collect();
        let truth = RigidTransform::from_axis_angle(
            DVec3::new(0.3, 1.0, -0.2).normalize(),
            0.7,
            DVec3::new(0.1, -0.4, 2.0),
        );
        let moved: Vec<Vec3> = pts.iter().map(|&p| truth.apply_point(p)).collect();
        let fit = rigid_fit(&pts, &moved).unwrap();
        let (angle, shift) = fit.difference(&truth);
        assert!(angle < 1e-6 && shift < 1e-6, "{angle} rad, {shift} m");
    }

    #[test]
    fn refuses_what_it_cannot_fit() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        assert!(rigid_fit(&p, &p[..2]).is_none());
        assert!(rigid_fit(&p[..2], &p[..2]).is_none());
        assert!(rigid_fit(&[Vec3::NAN, Vec3::X, Vec3::Y], &p).is_none());
        // A mirror image is fitted by a rotation, never a reflection.
        let q = [Vec3::ZERO, Vec3::X, Vec3::NEG_Y, Vec3::Z];
        let p4 = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        let fit = rigid_fit(&p4, &q).unwrap();
        assert!((fit.rotation.determinant() - 1.0).abs() < 1e-9);
    }
}
