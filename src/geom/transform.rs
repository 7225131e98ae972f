use super::GeomError;
use glam::{DMat3, DMat4, DVec3, Vec3};

/// Tolerance for orthonormality and det = +1 checks of rotation matrices.
pub const RIGID_TOLERANCE: f64 = 1e-6;

/// A rigid transform `p' = R·p + t` (R a proper rotation), in f64.
///
/// Names say the direction: `camera_to_world` maps camera-frame points into
/// the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// Rotation, orthonormal with det +1.
    pub rotation: DMat3,
    /// Translation (m).
    pub translation: DVec3,
}

impl Default for RigidTransform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl RigidTransform {
    /// The identity.
    pub const IDENTITY: RigidTransform = RigidTransform {
        rotation: DMat3::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// From a rotation and translation. The rotation is not checked; use
    /// [`RigidTransform::from_rows`] for outside data.
    pub fn new(rotation: DMat3, translation: DVec3) -> Self {
        RigidTransform {
            rotation,
            translation,
        }
    }

    /// From an axis (need not be unit) and angle (rad), plus translation.
    pub fn from_axis_angle(axis: DVec3, angle: f64, translation: DVec3) -> Self {
        RigidTransform::new(DMat3::from_axis_angle(axis.normalize(), angle), translation)
    }

    /// From a row-major 4×4 matrix (as rig files store it), checking that it
    /// is rigid: finite, last row `0 0 0 1`, `RᵀR = I` within
    /// [`RIGID_TOLERANCE`] (max abs entry error) and `det R = +1` within the
    /// same tolerance.
    pub fn from_rows(m: &[[f64; 4]; 4]) -> Result<Self, GeomError> {
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(GeomError::NotRigid {
                reason: "contains NaN or infinite entries".into(),
            });
        }
        let last = m[3];
        if last != [0.0, 0.0, 0.0, 1.0] {
            return Err(GeomError::NotRigid {
                reason: format!("last row is {last:?}, expected [0, 0, 0, 1]"),
            });
        }
        let r = DMat3::from_cols(
            DVec3::new(m[0][0], m[1][0], m[2][0]),
            DVec3::new(m[0][1], m[1][1], m[2][1]),
            DVec3::new(m[0][2], m[1][2], m[2][2]),
        );
        let err = orthonormality_error(&r);
        if err > RIGID_TOLERANCE {
            return Err(GeomError::NotRigid {
                reason: format!(
                    "rotation is not orthonormal: max |RᵀR − I| = {err:.3e} > {RIGID_TOLERANCE:e}"
                ),
            });
        }
        let det = r.determinant();
        if (det - 1.0).abs() > RIGID_TOLERANCE {
            return Err(GeomError::NotRigid {
                reason: format!("rotation determinant is {det:.6}, expected +1 (a reflection?)"),
            });
        }
        Ok(RigidTransform::new(
            r,
            DVec3::new(m[0][3], m[1][3], m[2][3]),
        ))
    }

    /// Row-major 4×4 matrix.
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        let r = self.rotation;
        let t = self.translation;
        [
            [r.x_axis.x, r.y_axis.x, r.z_axis.x, t.x],
            [r.x_axis.y, r.y_axis.y, r.z_axis.y, t.y],
            [r.x_axis.z, r.y_axis.z, r.z_axis.z, t.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// As a glam 4×4 (column-major) matrix.
    pub fn to_mat4(&self) -> DMat4 {
        DMat4::from_mat3_translation(self.rotation, self.translation)
    }

    /// The inverse `p = Rᵀ(p' − t)`.
    pub fn inverse(&self) -> Self {
        let rt = self.rotation.transpose();
        RigidTransform::new(rt, -(rt * self.translation))
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &RigidTransform) -> Self {
        RigidTransform::new(
            self.rotation * other.rotation,
            self.rotation * other.translation + self.translation,
        )
    }

    /// Transforms a point (f64).
    pub fn apply_point_f64(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Transforms a point (f32 in, f32 out; computed in f64).
    pub fn apply_point(&self, p: Vec3) -> Vec3 {
        self.apply_point_f64(p.as_dvec3()).as_vec3()
    }

    /// Rotates a direction (no translation).
    pub fn apply_vector(&self, v: Vec3) -> Vec3 {
        (self.rotation * v.as_dvec3()).as_vec3()
    }

    /// Rotation angle of `R` in radians, in [0, π].
    pub fn rotation_angle(&self) -> f64 {
        let c = ((self.rotation.x_axis.x + self.rotation.y_axis.y + self.rotation.z_axis.z - 1.0)
            * 0.5)
            .clamp(-1.0, 1.0);
        c.acos()
    }

    /// The difference to another transform: rotation angle (rad) and
    /// translation distance (m) of `self⁻¹ ∘ other`.
    pub fn difference(&self, other: &RigidTransform) -> (f64, f64) {
        let d = self.inverse().compose(other);
        (
            d.rotation_angle(),
            (self.translation - other.translation).length(),
        )
    }
}

/// Max absolute entry of `RᵀR − I`.
pub fn orthonormality_error(r: &DMat3) -> f64 {
    let e = r.transpose() * *r - DMat3::IDENTITY;
    e.to_cols_array().iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_inverse() {
        let t = RigidTransform::from_axis_angle(
            DVec3::new(1.0, 2.0, 3.0),
            0.7,
            DVec3::new(0.1, -0.2, 1.5),
        );
        let back = RigidTransform::from_rows(&t.to_rows()).unwrap();
        assert!((back.rotation - t.rotation).abs_diff_eq(DMat3::ZERO, 1e-15));
        let id = t.compose(&t.inverse());
        assert!(id.rotation.abs_diff_eq(DMat3::IDENTITY, 1e-12));
        assert!(id.translation.length() < 1e-12);
        let p = DVec3::new(0.3, 0.4, 0.5);
        assert!((t.inverse().apply_point_f64(t.apply_point_f64(p)) - p).length() < 1e-12);
        assert!((t.rotation_angle() - 0.7).abs() < 1e-12);
    }

    #[test]
    fn reflection_and_shear_are_refused() {
        let mut m = RigidTransform::IDENTITY.to_rows();
        m[0][0] = -1.0;
        let err = RigidTransform::from_rows(&m).unwrap_err().to_string();
        assert!(err.contains("determinant is -1"), "{err}");
        let mut m = RigidTransform::IDENTITY.to_rows();
        m[0][1] = 0.01;
        let err = RigidTransform::from_rows(&m).unwrap_err().to_string();
        assert!(err.contains("not orthonormal"), "{err}");
        let mut m = RigidTransform::IDENTITY.to_rows();
        m[3][0] = 1.0;
        assert!(RigidTransform::from_rows(&m).is_err());
    }
}
