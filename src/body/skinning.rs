//! Linear blend skinning (LBS) and dual-quaternion skinning (DQS).
//!
//! Inputs: rest positions (world, m), [`SkinWeights`] and one skinning
//! transform `G_j` per bone (world rest → world posed, from
//! [`crate::body::skeleton::Skeleton::pose`]).
//!
//! - LBS: `v' = Σ_j w_j G_j v = (Σ_j w_j R_j) v + Σ_j w_j t_j`.
//! - DQS (Kavan et al. 2007): each `G_j` as a unit dual quaternion
//!   `q_j = r_j + ε·½(t_j)r_j`; `b = Σ_j w_j s_j q_j` with `s_j = ±1` so that
//!   every `r_j` lies in the hemisphere of the vertex's dominant (heaviest)
//!   bone's `r` (antipodality: `q` and `−q` are the same motion, blending
//!   them would cancel); `b` is normalised by `|b_r|` and applied as a rigid
//!   motion. Volume-preserving where LBS collapses (the candy-wrapper twist).
//!
//! Computed in f64 and returned as f32: per vertex ≤ 12 influences, so f64
//! costs little next to the memory traffic, and the blended result at rest is
//! exact to rounding of the weights (far below 1e-6 m), which the fitter's
//! finite-difference checks rely on. Parallel over vertices with rayon.
//!
//! Normals: LBS normals are the blended 3×3 applied to the rest normal and
//! renormalised (exact for a rigid blend; the inverse-transpose of a
//! non-rigid blend differs by second-order terms, ignored as is usual); DQS
//! normals are rotated by the blended rotation.

use super::skeleton::SkeletonError;
use super::weights::SkinWeights;
use crate::geom::RigidTransform;
use glam::{DMat3, DQuat, DVec3, Vec3};
use rayon::prelude::*;

/// Vertices per rayon task (below this, splitting costs more than it gains).
const MIN_CHUNK: usize = 1024;

/// A unit dual quaternion `real + ε·dual` representing a rigid motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DualQuat {
    /// Rotation quaternion (unit).
    pub real: DQuat,
    /// `½ · (t, 0) · real`, `t` the translation (m).
    pub dual: DQuat,
}

impl DualQuat {
    /// From a rigid transform (its rotation must be a proper rotation).
    pub fn from_rigid(t: &RigidTransform) -> DualQuat {
        let real = DQuat::from_mat3(&t.rotation).normalize();
        let tq = DQuat::from_xyzw(t.translation.x, t.translation.y, t.translation.z, 0.0);
        DualQuat {
            real,
            dual: (tq * real) * 0.5,
        }
    }

    /// Applies the motion of a (not necessarily unit) dual quaternion,
    /// normalised by `|real|`, to a point; returns the point and the
    /// normalised rotation. `real` must not be zero.
    fn apply_normalised(&self, p: DVec3) -> (DVec3, DQuat) {
        let inv = 1.0 / self.real.length();
        let c0 = self.real * inv;
        let ce = self.dual * inv;
        let v0 = DVec3::new(c0.x, c0.y, c0.z);
        let ve = DVec3::new(ce.x, ce.y, ce.z);
        let rotated = p + 2.0 * v0.cross(v0.cross(p) + c0.w * p);
        let translation = 2.0 * (c0.w * ve - ce.w * v0 + v0.cross(ve));
        (rotated + translation, c0)
    }
}

fn check_counts(
    rest_positions: usize,
    normals: Option<usize>,
    weights: &SkinWeights,
    transforms: usize,
) -> Result<(), SkeletonError> {
    if rest_positions != weights.vertex_count() {
        return Err(SkeletonError::CountMismatch {
            what: "rest positions (one per weighted vertex)",
            expected: weights.vertex_count(),
            found: rest_positions,
        });
    }
    if let Some(n) = normals
        && n != rest_positions
    {
        return Err(SkeletonError::CountMismatch {
            what: "rest normals (one per vertex)",
            expected: rest_positions,
            found: n,
        });
    }
    if transforms != weights.bone_count() {
        return Err(SkeletonError::CountMismatch {
            what: "skinning transforms (one per bone)",
            expected: weights.bone_count(),
            found: transforms,
        });
    }
    Ok(())
}

/// The blended LBS affine map of vertex `i`: (Σ w R, Σ w t).
fn lbs_blend(weights: &SkinWeights, transforms: &[RigidTransform], i: usize) -> (DMat3, DVec3) {
    let mut m = DMat3::ZERO;
    let mut t = DVec3::ZERO;
    for inf in weights.vertex(i) {
        let g = &transforms[inf.bone as usize];
        m += g.rotation * inf.weight;
        t += g.translation * inf.weight;
    }
    (m, t)
}

/// The blended (unnormalised) dual quaternion of vertex `i`, signs chosen
/// in the hemisphere of the dominant (first, heaviest) influence.
fn dqs_blend(weights: &SkinWeights, dquats: &[DualQuat], i: usize) -> DualQuat {
    let infl = weights.vertex(i);
    let pivot = infl
        .first()
        .map_or(DQuat::IDENTITY, |inf| dquats[inf.bone as usize].real);
    let mut real = DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    let mut dual = real;
    for inf in infl {
        let q = &dquats[inf.bone as usize];
        let w = if q.real.dot(pivot) < 0.0 {
            -inf.weight
        } else {
            inf.weight
        };
        real += q.real * w;
        dual += q.dual * w;
    }
    DualQuat { real, dual }
}

/// Linear blend skinning of `rest_positions` (world, m; one per weighted
/// vertex) by the per-bone skinning transforms; returns posed positions.
pub fn lbs(
    rest_positions: &[Vec3],
    weights: &SkinWeights,
    transforms: &[RigidTransform],
) -> Result<Vec<Vec3>, SkeletonError> {
    check_counts(rest_positions.len(), None, weights, transforms.len())?;
    Ok(rest_positions
        .par_iter()
        .with_min_len(MIN_CHUNK)
        .enumerate()
        .map(|(i, p)| {
            let (m, t) = lbs_blend(weights, transforms, i);
            (m * p.as_dvec3() + t).as_vec3()
        })
        .collect())
}

/// LBS of positions and unit normals; returns (positions, normals).
pub fn lbs_with_normals(
    rest_positions: &[Vec3],
    rest_normals: &[Vec3],
    weights: &SkinWeights,
    transforms: &[RigidTransform],
) -> Result<(Vec<Vec3>, Vec<Vec3>), SkeletonError> {
    check_counts(
        rest_positions.len(),
        Some(rest_normals.len()),
        weights,
        transforms.len(),
    )?;
    Ok(rest_positions
        .par_iter()
        .zip(rest_normals.par_iter())
        .with_min_len(MIN_CHUNK)
        .enumerate()
        .map(|(i, (p, n))| {
            let (m, t) = lbs_blend(weights, transforms, i);
            let normal = (m * n.as_dvec3()).normalize_or_zero();
            ((m * p.as_dvec3() + t).as_vec3(), normal.as_vec3())
        })
        .unzip())
}

/// Dual-quaternion skinning of `rest_positions` (world, m; one per weighted
/// vertex); returns posed positions.
pub fn dqs(
    rest_positions: &[Vec3],
    weights: &SkinWeights,
    transforms: &[RigidTransform],
) -> Result<Vec<Vec3>, SkeletonError> {
    check_counts(rest_positions.len(), None, weights, transforms.len())?;
    let dquats: Vec<DualQuat> = transforms.iter().map(DualQuat::from_rigid).collect();
    Ok(rest_positions
        .par_iter()
        .with_min_len(MIN_CHUNK)
        .enumerate()
        .map(|(i, p)| {
            let b = dqs_blend(weights, &dquats, i);
            b.apply_normalised(p.as_dvec3()).0.as_vec3()
        })
        .collect())
}

/// DQS of positions and unit normals; returns (positions, normals).
pub fn dqs_with_normals(
    rest_positions: &[Vec3],
    rest_normals: &[Vec3],
    weights: &SkinWeights,
    transforms: &[RigidTransform],
) -> Result<(Vec<Vec3>, Vec<Vec3>), SkeletonError> {
    check_counts(
        rest_positions.len(),
        Some(rest_normals.len()),
        weights,
        transforms.len(),
    )?;
    let dquats: Vec<DualQuat> = transforms.iter().map(DualQuat::from_rigid).collect();
    Ok(rest_positions
        .par_iter()
        .zip(rest_normals.par_iter())
        .with_min_len(MIN_CHUNK)
        .enumerate()
        .map(|(i, (p, n))| {
            let b = dqs_blend(weights, &dquats, i);
            let (q, rot) = b.apply_normalised(p.as_dvec3());
            (q.as_vec3(), (rot * n.as_dvec3()).as_vec3())
        })
        .unzip())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rigid(axis: DVec3, angle: f64, t: DVec3) -> RigidTransform {
        RigidTransform::from_axis_angle(axis, angle, t)
    }

    #[test]
    fn dual_quat_applies_the_rigid_motion() {
        let g = rigid(DVec3::new(0.2, -1.0, 0.4), 2.9, DVec3::new(0.3, -0.1, 1.2));
        let q = DualQuat::from_rigid(&g);
        let p = DVec3::new(0.5, 0.25, -0.75);
        let (moved, _) = q.apply_normalised(p);
        assert!((moved - g.apply_point_f64(p)).length() < 1e-12);
        // −q is the same motion.
        let neg = DualQuat {
            real: -q.real,
            dual: -q.dual,
        };
        assert!((neg.apply_normalised(p).0 - g.apply_point_f64(p)).length() < 1e-12);
    }

    #[test]
    fn single_bone_lbs_equals_dqs_equals_transform() {
        let g = vec![
            RigidTransform::IDENTITY,
            rigid(DVec3::X, 1.3, DVec3::new(0.0, 0.5, 0.0)),
        ];
        let w = SkinWeights::from_lists(vec![vec![(1, 1.0)], vec![(0, 1.0)]], 2).unwrap();
        let rest = [Vec3::new(0.1, 0.2, 0.3), Vec3::new(-0.4, 0.0, 1.0)];
        let a = lbs(&rest, &w, &g).unwrap();
        let b = dqs(&rest, &w, &g).unwrap();
        for i in 0..2 {
            assert!((a[i] - b[i]).length() < 1e-6, "{} vs {}", a[i], b[i]);
        }
        assert!((a[0] - g[1].apply_point(rest[0])).length() < 1e-6);
        assert_eq!(a[1], rest[1]);
    }

    #[test]
    fn antipodal_quaternions_do_not_cancel() {
        // Two bones with the same motion, one stored as −q (from_mat3 may
        // return either sign): a 50/50 blend must not cancel.
        let g = rigid(DVec3::Z, 0.4, DVec3::ZERO);
        let q = DualQuat::from_rigid(&g);
        let dq = [
            q,
            DualQuat {
                real: -q.real,
                dual: -q.dual,
            },
        ];
        let w = SkinWeights::from_lists(vec![vec![(0, 0.5), (1, 0.5)]], 2).unwrap();
        let b = dqs_blend(&w, &dq, 0);
        assert!((b.real.length() - 1.0).abs() < 1e-12, "{}", b.real.length());
        let p = DVec3::new(1.0, 0.0, 0.0);
        assert!((b.apply_normalised(p).0 - g.apply_point_f64(p)).length() < 1e-12);
    }

    #[test]
    fn blend_of_two_rotations_lbs_shrinks_dqs_keeps_radius() {
        // A vertex at radius 1 from the Z axis, half on a bone twisted 90°
        // about Z and half on an unmoved bone: LBS lands at radius cos 45°,
        // DQS at radius 1 rotated by 45°.
        let g = vec![
            RigidTransform::IDENTITY,
            rigid(DVec3::Z, std::f64::consts::FRAC_PI_2, DVec3::ZERO),
        ];
        let w = SkinWeights::from_lists(vec![vec![(0, 0.5), (1, 0.5)]], 2).unwrap();
        let rest = [Vec3::new(1.0, 0.0, 0.0)];
        let a = lbs(&rest, &w, &g).unwrap()[0];
        let b = dqs(&rest, &w, &g).unwrap()[0];
        assert!((a.length() - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        let s = std::f32::consts::FRAC_1_SQRT_2;
        assert!((b - Vec3::new(s, s, 0.0)).length() < 1e-6, "{b}");
        let (_, nl) = lbs_with_normals(&rest, &[Vec3::X], &w, &g).unwrap();
        let (_, nd) = dqs_with_normals(&rest, &[Vec3::X], &w, &g).unwrap();
        assert!((nl[0] - Vec3::new(s, s, 0.0)).length() < 1e-6);
        assert!((nd[0] - Vec3::new(s, s, 0.0)).length() < 1e-6);
    }

    #[test]
    fn counts_are_checked() {
        let w = SkinWeights::from_lists(vec![vec![(0, 1.0)]], 1).unwrap();
        let err = lbs(&[Vec3::ZERO; 2], &w, &[RigidTransform::IDENTITY])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("rest positions") && err.contains("expected 1, found 2"),
            "{err}"
        );
        let err = dqs(&[Vec3::ZERO], &w, &[]).unwrap_err().to_string();
        assert!(err.contains("skinning transforms"), "{err}");
        let err = dqs_with_normals(&[Vec3::ZERO], &[], &w, &[RigidTransform::IDENTITY])
            .unwrap_err()
            .to_string();
        assert!(err.contains("rest normals"), "{err}");
    }
}
