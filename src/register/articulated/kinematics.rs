//! Forward kinematics and skinning of an [`ArticulatedPose`]: the per-bone
//! skinning transforms `G_k` and frames `M_k` (uniform scales inherited by
//! the subtree, length stretches along the bone's rest axis), the posed
//! joints, the linear-blend skinned vertices and normals (m, the rest world
//! frame); the pose as a skeleton [`Pose`] (local rotations `B_kᵀ Q_k B_k`);
//! and the start pose matching the target's height and bounding-box centre.

use super::{ArticulatedError, ArticulatedIcp, ArticulatedPose, Fk};
use crate::body::skeleton::Pose;
use glam::{DMat3, DQuat, DVec3, Vec3};
use rayon::prelude::*;

impl ArticulatedIcp {
    pub(super) fn forward_kinematics(&self, pose: &ArticulatedPose) -> Fk {
        let n = self.heads.len();
        let mut fk = Fk {
            lin: Vec::with_capacity(n),
            off: Vec::with_capacity(n),
            frame_lin: Vec::with_capacity(n),
            rot: Vec::with_capacity(n),
            joints: Vec::with_capacity(n),
        };
        // Translation of each frame M_k.
        let mut frame_off: Vec<DVec3> = Vec::with_capacity(n);
        for k in 0..n {
            let q = DMat3::from_quat(pose.rotations[k].normalize());
            let h = self.heads[k];
            let s = pose.log_scales[k].exp();
            // M_k = M_p · T(d + h) Q_k (s_k if uniform) T(−h), the head
            // shifted by d when the parent's scale is a length stretch.
            let (lp, cp, rp, d) = match self.parents[k] {
                Some(p) => {
                    let d = if self.length_bones[p] {
                        self.axes[p] * ((pose.log_scales[p].exp() - 1.0) * self.axial_offsets[k])
                    } else {
                        DVec3::ZERO
                    };
                    (fk.frame_lin[p], frame_off[p], fk.rot[p], d)
                }
                None => (
                    DMat3::IDENTITY,
                    pose.translation,
                    DMat3::IDENTITY,
                    DVec3::ZERO,
                ),
            };
            let joint = lp * (d + h) + cp;
            if self.length_bones[k] {
                // G_k = M_k · T(h) S_k T(−h).
                let m_lin = lp * q;
                let m_off = joint - m_lin * h;
                let a = self.axes[k];
                let stretch =
                    DMat3::IDENTITY + DMat3::from_cols(a * a.x, a * a.y, a * a.z) * (s - 1.0);
                fk.lin.push(m_lin * stretch);
                fk.off.push(m_lin * (h - stretch * h) + m_off);
                fk.frame_lin.push(m_lin);
                frame_off.push(m_off);
            } else {
                let m_lin = lp * q * s;
                let m_off = joint - m_lin * h;
                fk.lin.push(m_lin);
                fk.off.push(m_off);
                fk.frame_lin.push(m_lin);
                frame_off.push(m_off);
            }
            fk.rot.push(rp * q);
            fk.joints.push(joint);
        }
        fk
    }

    /// Skinned positions and unit normals of every vertex.
    pub(super) fn skin(&self, fk: &Fk) -> (Vec<DVec3>, Vec<DVec3>) {
        (0..self.rest.len())
            .into_par_iter()
            .with_min_len(1024)
            .map(|i| {
                let (mut m, mut t) = (DMat3::ZERO, DVec3::ZERO);
                for inf in self.weights.vertex(i) {
                    let b = inf.bone as usize;
                    m += fk.lin[b] * inf.weight;
                    t += fk.off[b] * inf.weight;
                }
                (
                    m * self.rest[i] + t,
                    (m * self.rest_normals[i]).normalize_or_zero(),
                )
            })
            .unzip()
    }

    /// The posed template vertices of `pose` (m).
    pub fn posed_vertices(&self, pose: &ArticulatedPose) -> Result<Vec<Vec3>, ArticulatedError> {
        self.check_pose(pose)?;
        let fk = self.forward_kinematics(pose);
        Ok(self.skin(&fk).0.iter().map(|p| p.as_vec3()).collect())
    }

    pub(super) fn check_pose(&self, pose: &ArticulatedPose) -> Result<(), ArticulatedError> {
        let n = self.heads.len();
        if pose.rotations.len() != n || pose.log_scales.len() != n {
            return Err(ArticulatedError::Count {
                what: "pose rotations and log-scales (one per bone)",
                expected: n,
                found: pose.rotations.len().min(pose.log_scales.len()),
            });
        }
        Ok(())
    }

    /// The pose as a [`Pose`] of the skeleton (local rotations
    /// `B_kᵀ Q_k B_k`, root translation `t`); scales are not part of a
    /// [`Pose`] and are dropped (exact when every log-scale is 0).
    pub fn skeleton_pose(&self, pose: &ArticulatedPose) -> Result<Pose, ArticulatedError> {
        self.check_pose(pose)?;
        Ok(Pose {
            local_rotations: pose
                .rotations
                .iter()
                .zip(&self.bone_rotations)
                .map(|(q, b)| {
                    let b = DQuat::from_mat3(b);
                    (b.inverse() * *q * b).normalize()
                })
                .collect(),
            root_translation: pose.translation,
        })
    }

    /// The start: the template translated and scaled (uniformly about the
    /// root joint) so its height and bounding-box centre match the target's
    /// (both upright, +Y up).
    pub fn initial_pose(&self, target: &[Vec3]) -> ArticulatedPose {
        let mut pose = ArticulatedPose::rest(self.heads.len());
        let bounds = |p: &mut dyn Iterator<Item = DVec3>| {
            p.filter(|q| q.is_finite()).fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(lo, hi), q| (lo.min(q), hi.max(q)),
            )
        };
        let (sl, sh) = bounds(&mut self.rest.iter().copied());
        let (tl, th) = bounds(&mut target.iter().map(|p| p.as_dvec3()));
        let scale = (th.y - tl.y) / (sh.y - sl.y);
        if !(scale.is_finite() && scale > 0.0) {
            return pose;
        }
        let h0 = self.heads[0];
        let (sc, tc) = ((sl + sh) * 0.5, (tl + th) * 0.5);
        pose.log_scales[0] = scale.ln();
        pose.translation = tc - h0 - scale * (sc - h0);
        pose
    }
}
