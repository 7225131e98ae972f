//! Instance skeletons (paper §2.4, Fig. 4): the skeleton of any mesh of the
//! template's topology, whatever its pose.
//!
//! **Joints** come from the [`JointRegressor`] (fixed affine combinations of
//! body vertices). **Bone frames** (bone → world, the inverse of the paper's
//! `M_j`): origin at the head, `+Y` along head → tail, and the roll fixed by
//! the mesh itself. Bone j has a *roll reference*, a fixed combination of
//! its own skin vertices,
//!
//! `d_j = Σ_k c_jk (v_k − h_j)`,  `c_jk = w_jk² · ((v⁰_k − h⁰_j) · X⁰_j) / Σ_k |…|`
//!
//! (`w_jk` the skin weight of vertex k on bone j, `v⁰`, `h⁰` the template's
//! vertices and regressed head, `X⁰_j` the rig's rest X axis of the bone on
//! the template). The weights `c` make `d` a second-moment direction that
//! leans towards `X⁰` and is dominated by the vertices moving rigidly with
//! the bone (`w²`). The frame's X axis is `d_j` made perpendicular to Y and
//! turned about Y by a fixed angle `φ_j`, chosen once so that on
//! calibration rest bodies the frame's X is on average (circular mean) the
//! rig's rest X projected perpendicular to the regressed Y; `Z = X × Y`.
//!
//! **Canonical structure.** Each bone has a fixed rest rotation in its
//! parent's frame (for the root, its rotation in the world): the mean over
//! the calibration rest bodies (or the template) of the embedded frames'
//! relative rotation `F_parentᵀ F_j` — the rig's rest pose as the embedding
//! sees it (the rig's own rest rotations would differ by the embedding's
//! frame offsets, large on short bones);
//! each instance has its own *bone offsets*: the head of every bone in its
//! parent's frame (`(0, L_parent, 0)` for a bone whose head is its parent's
//! tail, the bone length). FK (`forward`): `P_root = (Q_root R_root,
//! root_head)`, `P_j = P_parent · (Q_j R_j, o_j)`. The canonical pose is
//! every `R_j` the identity with the root head at the template's: the
//! rest pose of the calibration bodies with the instance's own bone lengths.

use super::encoding_error::{EncodingError, check_finite_positions, check_len};
use crate::body::regressor::JointRegressor;
use crate::body::rig::RigFile;
use crate::body::skeleton::Skeleton;
use crate::body::weights::SkinWeights;
use crate::geom::RigidTransform;
use glam::{DMat3, DQuat, DVec3, Vec3};
use serde::{Deserialize, Serialize};

/// Everything needed to embed the skeleton in any body mesh and to rebuild
/// it in a pose: serialisable (a model file stores it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkeletonEmbedding {
    /// Bone names in rig order.
    pub bone_names: Vec<String>,
    /// Parent of each bone (smaller index), `None` for the root (bone 0).
    pub parents: Vec<Option<u32>>,
    /// The joint regressor (fitted for this rig on the body vertices).
    pub regressor: JointRegressor,
    /// Roll reference of each bone: `(body vertex, c)` (module docs).
    pub roll_refs: Vec<Vec<(u32, f64)>>,
    /// Roll offset `φ_j` (rad) about +Y from the reference direction to X.
    pub roll_offsets: Vec<f64>,
    /// Canonical rest rotation of each bone in its parent's frame (root: in
    /// the world): the embedded frames' mean relative rotation on the
    /// calibration rest bodies (module docs).
    pub canonical_bone_to_parent: Vec<DQuat>,
    /// Root head of the canonical pose, world (m): the template's.
    pub canonical_root_head: DVec3,
}

/// The skeleton of one mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceSkeleton {
    /// Regressed joints, world (m), in regressor order.
    pub joints: Vec<DVec3>,
    /// Head of each bone, world (m).
    pub heads: Vec<DVec3>,
    /// Tail of each bone, world (m).
    pub tails: Vec<DVec3>,
    /// Bone → world frame of each bone (module docs).
    pub bone_to_world: Vec<RigidTransform>,
}

/// A pose relative to the canonical structure: what FK needs besides the
/// bone offsets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstancePose {
    /// Rotation of each bone relative to its canonical rest rotation in its
    /// parent's frame (identity = canonical), indexed like the bones.
    pub local_rotations: Vec<DQuat>,
    /// Root bone's head, world (m).
    pub root_head: DVec3,
}

impl SkeletonEmbedding {
    /// Builds the embedding of `rig` from its fitted `regressor`, its skin
    /// weights on the body vertices, the rig's skeleton on the template
    /// (`template_skeleton`, [`Skeleton::from_rig`] of the base mesh) and
    /// the template's body vertices (world, m). The roll offsets `φ` are
    /// calibrated on `calibration`: rest bodies (body vertices) with their
    /// rig skeletons ([`Skeleton::from_rig`] of the shaped mesh), e.g. a few
    /// bodies of a training population; empty = the template alone. (The
    /// raw base mesh is outside the population the joint regressor is
    /// fitted on: its regressed joints are up to 2 cm off the rig's, so it
    /// calibrates short bones poorly; `docs/model.md`.)
    pub fn new(
        rig: &RigFile,
        regressor: JointRegressor,
        weights: &SkinWeights,
        template_skeleton: &Skeleton,
        template_body: &[Vec3],
        calibration: &[(&[Vec3], &Skeleton)],
    ) -> Result<SkeletonEmbedding, EncodingError> {
        let n = rig.bones.len();
        check_len("template skeleton bones", n, template_skeleton.len())?;
        check_len("skin weight bones", n, weights.bone_count())?;
        check_len(
            "template body vertices (skin weights)",
            weights.vertex_count(),
            template_body.len(),
        )?;
        let bone_names: Vec<String> = rig.bones.iter().map(|b| b.name.clone()).collect();
        if bone_names != regressor.bones {
            return Err(EncodingError::BadData {
                source_name: rig.source.clone(),
                field: "regressor.bones".into(),
                reason: "the regressor was fitted for other bones".into(),
            });
        }
        let parents: Vec<Option<u32>> = rig
            .bones
            .iter()
            .map(|b| b.parent.map(|p| p as u32))
            .collect();
        let joints0: Vec<DVec3> = regressor
            .regress(template_body)?
            .into_iter()
            .map(|p| p.as_dvec3())
            .collect();
        let mut roll_refs = Vec::with_capacity(n);
        let mut roll_offsets = Vec::with_capacity(n);
        for (j, bone) in template_skeleton.bones.iter().enumerate() {
            let head0 = pick(&joints0, regressor.head_of(j), &bone.name)?;
            let x0 = bone.bone_to_world.rotation.x_axis;
            let mut refs: Vec<(u32, f64)> = Vec::new();
            for (k, v) in template_body.iter().enumerate() {
                let w = weights.weight(k, j);
                if w > 0.0 {
                    refs.push((k as u32, w * w * (v.as_dvec3() - head0).dot(x0)));
                }
            }
            let norm: f64 = refs.iter().map(|r| r.1.abs()).sum();
            if norm.is_nan() || norm <= 0.0 {
                return Err(EncodingError::Fit {
                    what: format!("roll reference of bone `{}`", bone.name),
                    reason: "the bone has no skin vertices off its axis".into(),
                });
            }
            for r in &mut refs {
                r.1 /= norm;
            }
            roll_refs.push(refs);
            roll_offsets.push(0.0);
        }
        let mut emb = SkeletonEmbedding {
            bone_names,
            parents,
            regressor,
            roll_refs,
            roll_offsets,
            canonical_bone_to_parent: template_skeleton
                .rest_bone_to_parent
                .iter()
                .map(|t| DQuat::from_mat3(&t.rotation).normalize())
                .collect(),
            canonical_root_head: template_skeleton.bones[0].head,
        };
        // φ_j: turn the reference X onto the rig's rest X, averaged (as a
        // circular mean) over the calibration bodies, or the template alone.
        let template_pair = [(template_body, template_skeleton)];
        let bodies: &[(&[Vec3], &Skeleton)] = if calibration.is_empty() {
            &template_pair
        } else {
            calibration
        };
        let mut sums = vec![(0.0f64, 0.0f64); n];
        for (body, rig_skeleton) in bodies {
            check_len("calibration skeleton bones", n, rig_skeleton.len())?;
            let sk = emb.embed(body)?;
            for (j, bone) in rig_skeleton.bones.iter().enumerate() {
                let f = sk.bone_to_world[j].rotation;
                let y = f.y_axis;
                let x_ref = f.x_axis;
                let rest_x = bone.bone_to_world.rotation.x_axis;
                let rest_x = (rest_x - rest_x.dot(y) * y).normalize_or_zero();
                sums[j].0 += x_ref.cross(rest_x).dot(y);
                sums[j].1 += x_ref.dot(rest_x);
            }
        }
        for (phi, (s, c)) in emb.roll_offsets.iter_mut().zip(sums) {
            *phi = s.atan2(c);
        }
        // The canonical rest rotations: the embedded frames' own relative
        // rotations on the same rest bodies (their mean), so that the
        // canonical pose is the rest pose as the embedding sees it. The
        // rig's rest rotations differ from them by the embedding's frame
        // offsets, up to 135° on the short bones (toes, hands, finger
        // bases: `docs/model.md`), which would turn those parts in every
        // canonical mesh and in every pose that keeps them at the canonical
        // rotation (the fit's frozen bones).
        // The mean pose relative to the rig's rotations, composed onto them,
        // is the chordal mean of the relative rotations themselves (left
        // multiplication by a unit quaternion preserves it).
        let rest_bodies: Vec<&[Vec3]> = bodies.iter().map(|(body, _)| *body).collect();
        let mean = emb.mean_pose(&rest_bodies).map_err(|(_, e)| e)?;
        for (canonical, m) in emb.canonical_bone_to_parent.iter_mut().zip(mean) {
            *canonical = (*canonical * m).normalize();
        }
        Ok(emb)
    }

    /// Number of bones.
    pub fn bone_count(&self) -> usize {
        self.bone_names.len()
    }

    /// Number of body vertices of the meshes it applies to.
    pub fn body_vertex_count(&self) -> usize {
        self.regressor.body_vertex_count as usize
    }

    /// Checks the internal consistency of (deserialised) data; `source`
    /// names it in errors: one entry per bone in every per-bone list,
    /// parents before children, vertex indices in range, finite numbers,
    /// head and tail joints for every bone.
    pub fn validate(&self, source: &str) -> Result<(), EncodingError> {
        let n = self.bone_count();
        let bad = |field: String, reason: String| EncodingError::BadData {
            source_name: source.to_string(),
            field,
            reason,
        };
        for (field, len) in [
            ("parents", self.parents.len()),
            ("roll_refs", self.roll_refs.len()),
            ("roll_offsets", self.roll_offsets.len()),
            (
                "canonical_bone_to_parent",
                self.canonical_bone_to_parent.len(),
            ),
            ("regressor.bones", self.regressor.bones.len()),
            ("regressor.heads", self.regressor.heads.len()),
            ("regressor.tails", self.regressor.tails.len()),
        ] {
            if len != n {
                return Err(bad(
                    field.into(),
                    format!("{len} entries, expected one per bone ({n})"),
                ));
            }
        }
        for (j, p) in self.parents.iter().enumerate() {
            match p {
                None if j != 0 => {
                    return Err(bad(
                        format!("parents[{j}]"),
                        "only bone 0 may be the root".into(),
                    ));
                }
                Some(_) if j == 0 => {
                    return Err(bad("parents[0]".into(), "bone 0 must be the root".into()));
                }
                Some(p) if *p as usize >= j => {
                    return Err(bad(
                        format!("parents[{j}]"),
                        format!("parent {p} is not before the bone"),
                    ));
                }
                _ => {}
            }
        }
        let nv = self.body_vertex_count();
        for (j, refs) in self.roll_refs.iter().enumerate() {
            if refs.is_empty() {
                return Err(bad(format!("roll_refs[{j}]"), "empty".into()));
            }
            if let Some(&(v, c)) = refs
                .iter()
                .find(|(v, c)| *v as usize >= nv || !c.is_finite())
            {
                return Err(bad(
                    format!("roll_refs[{j}]"),
                    format!(
                        "entry ({v}, {c}): expected a vertex below {nv} and a finite coefficient"
                    ),
                ));
            }
        }
        if !self.roll_offsets.iter().all(|x| x.is_finite())
            || !self
                .canonical_bone_to_parent
                .iter()
                .all(|q| q.is_finite() && q.length() > 0.5)
            || !self.canonical_root_head.is_finite()
        {
            return Err(bad(
                "roll_offsets / canonical_bone_to_parent / canonical_root_head".into(),
                "expected finite angles, unit quaternions and a finite point".into(),
            ));
        }
        let nj = self.regressor.joints.len();
        if self
            .regressor
            .heads
            .iter()
            .chain(&self.regressor.tails)
            .any(|&j| j as usize >= nj)
        {
            return Err(bad(
                "regressor.heads / tails".into(),
                format!("joint index out of range ({nj} joints)"),
            ));
        }
        Ok(())
    }

    /// The skeleton of a mesh: regressed joints, frames with the mesh's own
    /// roll (module docs). `body_positions`: the body vertices, world (m),
    /// any pose. Errors: wrong count, NaN, a degenerate bone.
    pub fn embed(&self, body_positions: &[Vec3]) -> Result<InstanceSkeleton, EncodingError> {
        check_len(
            "body positions",
            self.body_vertex_count(),
            body_positions.len(),
        )?;
        check_finite_positions(body_positions)?;
        let joints: Vec<DVec3> = self
            .regressor
            .regress(body_positions)?
            .into_iter()
            .map(|p| p.as_dvec3())
            .collect();
        let n = self.bone_count();
        let mut heads = Vec::with_capacity(n);
        let mut tails = Vec::with_capacity(n);
        let mut frames = Vec::with_capacity(n);
        for j in 0..n {
            let name = &self.bone_names[j];
            let h = pick(&joints, self.regressor.head_of(j), name)?;
            let t = pick(&joints, self.regressor.tail_of(j), name)?;
            let axis = t - h;
            let len = axis.length();
            if len.is_nan() || len <= 1e-9 {
                return Err(EncodingError::DegenerateFrame {
                    bone: name.clone(),
                    reason: format!("head and tail coincide (length {len:.3e} m)"),
                });
            }
            let y = axis / len;
            let mut d = DVec3::ZERO;
            for &(k, c) in &self.roll_refs[j] {
                if let Some(v) = body_positions.get(k as usize) {
                    d += c * (v.as_dvec3() - h);
                }
            }
            let perp = d - d.dot(y) * y;
            let plen = perp.length();
            if plen.is_nan() || plen <= 1e-12 {
                return Err(EncodingError::DegenerateFrame {
                    bone: name.clone(),
                    reason: "the roll reference is parallel to the bone".into(),
                });
            }
            let xr = perp / plen;
            let phi = self.roll_offsets[j];
            let x = xr * phi.cos() + y.cross(xr) * phi.sin();
            let z = x.cross(y);
            heads.push(h);
            tails.push(t);
            frames.push(RigidTransform::new(DMat3::from_cols(x, y, z), h));
        }
        Ok(InstanceSkeleton {
            joints,
            heads,
            tails,
            bone_to_world: frames,
        })
    }

    /// The bone offsets of a skeleton: each bone's head in its parent's
    /// frame (m); zero for the root.
    pub fn offsets_of(&self, skeleton: &InstanceSkeleton) -> Vec<DVec3> {
        (0..self.bone_count())
            .map(|j| match self.parent(j) {
                Some(p) => skeleton.bone_to_world[p]
                    .inverse()
                    .apply_point_f64(skeleton.heads[j]),
                None => DVec3::ZERO,
            })
            .collect()
    }

    /// The pose of a skeleton relative to the canonical structure:
    /// `R_j = Q_jᵀ · (P_parent⁻¹ P_j).rot` (root: `Q_rootᵀ · P_root.rot`),
    /// root head = the root frame's origin. [`SkeletonEmbedding::forward`]
    /// of it with [`SkeletonEmbedding::offsets_of`] gives the frames back.
    pub fn pose_of(&self, skeleton: &InstanceSkeleton) -> InstancePose {
        let f = &skeleton.bone_to_world;
        let local_rotations = (0..self.bone_count())
            .map(|j| {
                let rel = match self.parent(j) {
                    Some(p) => f[p].rotation.transpose() * f[j].rotation,
                    None => f[j].rotation,
                };
                (self.canonical_bone_to_parent[j].inverse() * DQuat::from_mat3(&rel)).normalize()
            })
            .collect();
        InstancePose {
            local_rotations,
            root_head: f.first().map_or(DVec3::ZERO, |r| r.translation),
        }
    }

    /// The mean pose of `instances` (body vertices, world m, any pose):
    /// per bone the chordal mean of its local rotation
    /// ([`SkeletonEmbedding::pose_of`] of each embedded skeleton), i.e. the
    /// normalised sum of the unit quaternions taken in one hemisphere.
    /// Errors: the index of the first instance that cannot be embedded.
    pub fn mean_pose<M: AsRef<[Vec3]> + Sync>(
        &self,
        instances: &[M],
    ) -> Result<Vec<DQuat>, (usize, EncodingError)> {
        use rayon::prelude::*;
        let poses = instances
            .par_iter()
            .enumerate()
            .map(|(index, mesh)| {
                self.embed(mesh.as_ref())
                    .map(|sk| self.pose_of(&sk).local_rotations)
                    .map_err(|e| (index, e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut sums = vec![DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0); self.bone_count()];
        for pose in &poses {
            for (sum, q) in sums.iter_mut().zip(pose) {
                // q and −q are one rotation: add in the running sum's hemisphere.
                *sum = if sum.dot(*q) < 0.0 {
                    *sum - *q
                } else {
                    *sum + *q
                };
            }
        }
        Ok(sums
            .into_iter()
            .map(|q| {
                if q.length() > 1e-12 {
                    q.normalize()
                } else {
                    DQuat::IDENTITY
                }
            })
            .collect())
    }

    /// The canonical pose: identity local rotations, the template's root
    /// head.
    pub fn canonical_pose(&self) -> InstancePose {
        InstancePose {
            local_rotations: vec![DQuat::IDENTITY; self.bone_count()],
            root_head: self.canonical_root_head,
        }
    }

    /// Forward kinematics (module docs): bone → world frames of the bones
    /// with these `offsets` (each head in its parent's frame, m) in `pose`.
    /// Errors on counts that differ from the bone count or a non-finite
    /// rotation.
    pub fn forward(
        &self,
        offsets: &[DVec3],
        pose: &InstancePose,
    ) -> Result<Vec<RigidTransform>, EncodingError> {
        let n = self.bone_count();
        check_len("bone offsets", n, offsets.len())?;
        check_len("pose local rotations", n, pose.local_rotations.len())?;
        if let Some(index) = pose
            .local_rotations
            .iter()
            .position(|q| !q.is_finite() || q.length() < 1e-12)
        {
            return Err(EncodingError::NonFinite {
                what: "pose local rotations",
                index,
            });
        }
        let mut frames: Vec<RigidTransform> = Vec::with_capacity(n);
        for (j, offset) in offsets.iter().enumerate() {
            let q = self.canonical_bone_to_parent[j] * pose.local_rotations[j].normalize();
            let local = DMat3::from_quat(q.normalize());
            let frame = match self.parent(j) {
                Some(p) => {
                    let parent = frames[p];
                    RigidTransform::new(parent.rotation * local, parent.apply_point_f64(*offset))
                }
                None => RigidTransform::new(local, pose.root_head),
            };
            frames.push(frame);
        }
        Ok(frames)
    }

    /// Local rotations of `posed` relative to the rest skeleton `rest`, in
    /// the rig's convention ([`crate::body::skeleton::Pose`]): `R_j =
    /// (F⁰_p⁻¹ F⁰_j).rotᵀ · (F_p⁻¹ F_j).rot`, root `F⁰_root.rotᵀ F_root.rot`.
    pub fn local_rotations_between(
        &self,
        rest: &InstanceSkeleton,
        posed: &InstanceSkeleton,
    ) -> Vec<DQuat> {
        let (a, b) = (&rest.bone_to_world, &posed.bone_to_world);
        (0..self.bone_count())
            .map(|j| {
                let (r0, r1) = match self.parent(j) {
                    Some(p) => (
                        a[p].rotation.transpose() * a[j].rotation,
                        b[p].rotation.transpose() * b[j].rotation,
                    ),
                    None => (a[j].rotation, b[j].rotation),
                };
                DQuat::from_mat3(&(r0.transpose() * r1)).normalize()
            })
            .collect()
    }

    /// Parent of bone `j`.
    pub fn parent(&self, j: usize) -> Option<usize> {
        self.parents.get(j).copied().flatten().map(|p| p as usize)
    }
}

fn pick(joints: &[DVec3], index: Option<usize>, bone: &str) -> Result<DVec3, EncodingError> {
    index
        .and_then(|i| joints.get(i).copied())
        .ok_or_else(|| EncodingError::BadData {
            source_name: "embedding".into(),
            field: "regressor.heads / tails".into(),
            reason: format!("bone `{bone}`: no joint for its head or tail"),
        })
}
