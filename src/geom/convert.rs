//! The one place where glam and nalgebra types meet.
//!
//! glam (f32 SIMD) carries per-point data; nalgebra carries small fixed-size
//! maths (SVD of 3×3 covariances, 6×6 solves). nalgebra's `convert-glam033`
//! feature supplies the `From` impls; these functions name the conversions
//! the rest of the crate uses, so a glam upgrade touches this file only.

use super::RigidTransform;
use glam::{DMat3, DVec3, Vec3};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// glam f32 vector → nalgebra f64 vector.
pub fn vec3_to_na(v: Vec3) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// glam f64 vector → nalgebra vector.
pub fn dvec3_to_na(v: DVec3) -> Vector3<f64> {
    Vector3::from(v)
}

/// nalgebra vector → glam f64 vector.
pub fn na_to_dvec3(v: &Vector3<f64>) -> DVec3 {
    DVec3::from(*v)
}

/// nalgebra point → glam f32 vector.
pub fn na_point_to_vec3(p: &Point3<f64>) -> Vec3 {
    Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

/// glam 3×3 → nalgebra 3×3.
pub fn dmat3_to_na(m: DMat3) -> Matrix3<f64> {
    Matrix3::from(m)
}

/// nalgebra 3×3 → glam 3×3.
pub fn na_to_dmat3(m: &Matrix3<f64>) -> DMat3 {
    DMat3::from(*m)
}

/// Rigid transform → nalgebra isometry. The rotation is re-orthonormalised
/// through a quaternion (exact for a valid rotation).
pub fn rigid_to_isometry(t: &RigidTransform) -> Isometry3<f64> {
    let rot = Rotation3::from_matrix_unchecked(dmat3_to_na(t.rotation));
    Isometry3::from_parts(
        Translation3::from(dvec3_to_na(t.translation)),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// nalgebra isometry → rigid transform.
pub fn isometry_to_rigid(iso: &Isometry3<f64>) -> RigidTransform {
    RigidTransform::new(
        na_to_dmat3(iso.rotation.to_rotation_matrix().matrix()),
        na_to_dvec3(&iso.translation.vector),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isometry_round_trip() {
        let t = RigidTransform::from_axis_angle(
            DVec3::new(0.2, 1.0, -0.3),
            1.1,
            DVec3::new(1.0, 2.0, 3.0),
        );
        let iso = rigid_to_isometry(&t);
        let p = DVec3::new(0.5, -0.25, 2.0);
        let a = t.apply_point_f64(p);
        let b = iso.transform_point(&Point3::from(dvec3_to_na(p)));
        assert!((a - DVec3::new(b.x, b.y, b.z)).length() < 1e-12);
        let back = isometry_to_rigid(&iso);
        assert!(back.rotation.abs_diff_eq(t.rotation, 1e-12));
        assert_eq!(
            vec3_to_na(Vec3::new(1.0, 2.0, 3.0)),
            Vector3::new(1.0, 2.0, 3.0)
        );
    }
}
