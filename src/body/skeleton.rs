//! The skeleton: joint positions from a mesh, bone rest frames, and forward
//! kinematics.
//!
//! Frames: the world frame is the body's own frame as the template gives it
//! (metres, +Y up, the body facing +Z). Each bone has a rest frame
//! `bone_to_world` with its origin at the bone's head and its +Y axis along
//! head → tail, rolled as Blender rolls it (see [`blender_vec_roll_to_mat3`]
//! and `docs/skeleton.md`). Its inverse is the paper's `M_j` (world → bone j).

use super::rig::{JointRef, RigFile};
pub use super::skeleton_error::SkeletonError;
use crate::geom::RigidTransform;
use glam::{DMat3, DQuat, DVec3, Vec3};

/// Our world ↔ Blender coordinates. MakeHuman's OBJ is Y up; Blender's
/// importer maps `(x, y, z)_ours → (x, −z, y)_blender` (Z up, the body facing
/// −Y). This is the rotation matrix of that map (ours → Blender).
pub const OURS_TO_BLENDER: DMat3 = DMat3::from_cols(
    DVec3::new(1.0, 0.0, 0.0),
    DVec3::new(0.0, 0.0, 1.0),
    DVec3::new(0.0, -1.0, 0.0),
);

/// Converts a point or direction from our world frame to Blender's.
pub fn ours_to_blender(p: DVec3) -> DVec3 {
    OURS_TO_BLENDER * p
}

/// Converts a point or direction from Blender's world frame to ours.
pub fn blender_to_ours(p: DVec3) -> DVec3 {
    OURS_TO_BLENDER.transpose() * p
}

/// Blender's bone rest orientation (`vec_roll_to_mat3`), in Blender's own
/// (Z-up) coordinates: the columns are the bone's X, Y, Z axes.
///
/// `direction` is head → tail (need not be unit, must not be zero). The
/// matrix is `R(direction, roll) · B`, where `B` is the minimal rotation
/// taking the world Y axis onto the unit direction `n` (rotation about
/// `Y × n`; Rodrigues: `B = I + [k]× + [k]×² / (1 + n_y)`, `k = Y × n`), and
/// `R(n, roll)` rotates by `roll` about `n`. Near `n = −Y`, where `B` is
/// discontinuous, Blender snaps to the half-turn about Z, `diag(−1, −1, 1)`,
/// when `1 + n_y ≤ 6.1e-3` and `n_x² + n_z² ≤ (2.5e-4)²` (its thresholds);
/// so do we. Elsewhere `1 + n_y` is computed as `(n_x² + n_z²) / (1 − n_y)`
/// when small (no cancellation; Blender uses a series for the same value).
pub fn blender_vec_roll_to_mat3(direction: DVec3, roll: f64) -> DMat3 {
    const SAFE_THRESHOLD: f64 = 6.1e-3;
    const CRITICAL_THRESHOLD_SQ: f64 = 2.5e-4 * 2.5e-4;
    let n = direction.normalize();
    let (x, y, z) = (n.x, n.y, n.z);
    let off_axis_sq = x * x + z * z;
    let theta = 1.0 + y;
    let b = if theta > SAFE_THRESHOLD || off_axis_sq > CRITICAL_THRESHOLD_SQ {
        let theta = if theta <= SAFE_THRESHOLD {
            off_axis_sq / (1.0 - y)
        } else {
            theta
        };
        // Columns: images of X, Y, Z.
        DMat3::from_cols(
            DVec3::new(1.0 - x * x / theta, -x, -x * z / theta),
            DVec3::new(x, y, z),
            DVec3::new(-x * z / theta, -z, 1.0 - z * z / theta),
        )
    } else {
        DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0))
    };
    DMat3::from_axis_angle(n, roll) * b
}

/// One bone of a [`Skeleton`] at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct Bone {
    /// Name from the rig file.
    pub name: String,
    /// Parent index (smaller than this bone's), `None` for the root.
    pub parent: Option<usize>,
    /// Head joint, world (m).
    pub head: DVec3,
    /// Tail joint, world (m).
    pub tail: DVec3,
    /// |tail − head| (m).
    pub length: f64,
    /// Roll (rad, Blender convention).
    pub roll: f64,
    /// Rest frame, bone → world: origin at the head, +Y along head → tail.
    pub bone_to_world: RigidTransform,
}

/// A skeleton at rest, embedded in one mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Bones, parents before children; `bones[0]` is the root.
    pub bones: Vec<Bone>,
    /// Rest frame of each bone in its parent's rest frame,
    /// `rest_parent⁻¹ · rest_j` (for the root: `rest_root`).
    pub rest_bone_to_parent: Vec<RigidTransform>,
}

/// A pose: one local rotation per bone plus a root translation.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    /// Rotation of each bone in its own rest frame (about its head); the
    /// identity is the rest pose. Indexed like [`Skeleton::bones`].
    pub local_rotations: Vec<DQuat>,
    /// Translation added to the whole skeleton, world (m).
    pub root_translation: DVec3,
}

impl Pose {
    /// The rest pose of a skeleton of `bone_count` bones.
    pub fn rest(bone_count: usize) -> Pose {
        Pose {
            local_rotations: vec![DQuat::IDENTITY; bone_count],
            root_translation: DVec3::ZERO,
        }
    }
}

/// The result of forward kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct PosedSkeleton {
    /// Skinning transform of each bone, `G_j = posed_bone_to_world_j ·
    /// rest_bone_to_world_j⁻¹` (world rest → world posed); identity at rest.
    pub skinning: Vec<RigidTransform>,
    /// Posed bone → world frames.
    pub bone_to_world: Vec<RigidTransform>,
    /// Posed head joints, world (m).
    pub heads: Vec<DVec3>,
    /// Posed tail joints, world (m) (bone lengths are kept).
    pub tails: Vec<DVec3>,
}

impl Skeleton {
    /// Embeds a rig in a mesh.
    ///
    /// `full_positions`: every vertex of the full (shaped) mesh, world (m,
    /// +Y up; base.obj's decimetres × 0.1). `group_vertices(name)`: the
    /// vertex indices of a group of that mesh (`joint-*` cubes), or `None`.
    /// Joints: CUBE = mean of the group's vertices, MEAN = mean of the listed
    /// vertices, VERTEX = that vertex (computed in f64). Bone frames: the
    /// Blender frame `blender_vec_roll_to_mat3(C·(tail − head), roll)`
    /// expressed in our world, `Cᵀ · that` with `C` = [`OURS_TO_BLENDER`],
    /// origin at the head.
    pub fn from_rig<'g>(
        rig: &RigFile,
        full_positions: &[Vec3],
        group_vertices: impl Fn(&str) -> Option<&'g [u32]>,
    ) -> Result<Skeleton, SkeletonError> {
        let mut heads = Vec::with_capacity(rig.bones.len());
        let mut tails = Vec::with_capacity(rig.bones.len());
        for def in &rig.bones {
            let joint = |j: &JointRef, which: &str| {
                joint_position(
                    j,
                    full_positions,
                    &group_vertices,
                    &rig.source,
                    &def.name,
                    which,
                )
            };
            heads.push(joint(&def.head, "head")?);
            tails.push(joint(&def.tail, "tail")?);
        }
        Skeleton::from_joints(rig, &heads, &tails)
    }

    /// Builds the skeleton of a rig from given joint positions: `heads[j]`,
    /// `tails[j]` of bone `j` (world, m; indexed like [`RigFile::bones`]),
    /// however they were found (the rig's own joint definitions in
    /// [`Skeleton::from_rig`], a joint regressor elsewhere). Bone frames as
    /// in [`Skeleton::from_rig`]. Errors: counts that differ from the bone
    /// count, a zero-length (or NaN) bone.
    pub fn from_joints(
        rig: &RigFile,
        heads: &[DVec3],
        tails: &[DVec3],
    ) -> Result<Skeleton, SkeletonError> {
        for (what, got) in [("bone heads", heads.len()), ("bone tails", tails.len())] {
            if got != rig.bones.len() {
                return Err(SkeletonError::CountMismatch {
                    what,
                    expected: rig.bones.len(),
                    found: got,
                });
            }
        }
        let mut bones = Vec::with_capacity(rig.bones.len());
        for ((def, &head), &tail) in rig.bones.iter().zip(heads).zip(tails) {
            let length = (tail - head).length();
            if length.is_nan() || length <= 1e-9 {
                return Err(SkeletonError::ZeroLength {
                    file: rig.source.clone(),
                    bone: def.name.clone(),
                    length,
                });
            }
            let blender = blender_vec_roll_to_mat3(ours_to_blender(tail - head), def.roll);
            let rotation = OURS_TO_BLENDER.transpose() * blender;
            bones.push(Bone {
                name: def.name.clone(),
                parent: def.parent,
                head,
                tail,
                length,
                roll: def.roll,
                bone_to_world: RigidTransform::new(rotation, head),
            });
        }
        let rest_bone_to_parent = bones
            .iter()
            .map(|b| match b.parent {
                Some(p) => bones[p].bone_to_world.inverse().compose(&b.bone_to_world),
                None => b.bone_to_world,
            })
            .collect();
        Ok(Skeleton {
            bones,
            rest_bone_to_parent,
        })
    }

    /// Index of the bone with this name.
    pub fn bone_index(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }

    /// Bone names in index order.
    pub fn bone_names(&self) -> Vec<&str> {
        self.bones.iter().map(|b| b.name.as_str()).collect()
    }

    /// Number of bones.
    pub fn len(&self) -> usize {
        self.bones.len()
    }

    /// Whether the skeleton has no bones (never, for one built from a rig).
    pub fn is_empty(&self) -> bool {
        self.bones.is_empty()
    }

    /// Forward kinematics.
    ///
    /// With `B_j` = rest `bone_to_world_j`, `R_j` = the local rotation (about
    /// the head, in bone j's rest frame) and `T` = translation by
    /// `root_translation`:
    ///
    /// `P_root = T · B_root · R_root`,
    /// `P_j = P_parent · (B_parent⁻¹ · B_j) · R_j` (posed bone → world),
    /// `G_j = P_j · B_j⁻¹` (the skinning transform, world rest → world posed).
    ///
    /// Computed in the equivalent form `G_j = G_parent · (B_j · R_j · B_j⁻¹)`
    /// (`G_parent = T` for the root), where `B_j R_j B_j⁻¹` is the rotation
    /// `B_j.rot · R_j · B_j.rotᵀ` about the rest head; a local rotation that
    /// is exactly the identity contributes exactly the identity, so the rest
    /// pose gives exactly identity transforms. Rotations only: bone lengths
    /// are kept (each posed tail = `P_j · (0, length, 0)`).
    ///
    /// The quaternions are normalised before use. Error if the pose has not
    /// one rotation per bone.
    pub fn pose(&self, pose: &Pose) -> Result<PosedSkeleton, SkeletonError> {
        let n = self.bones.len();
        if pose.local_rotations.len() != n {
            return Err(SkeletonError::CountMismatch {
                what: "pose local rotations (one per bone)",
                expected: n,
                found: pose.local_rotations.len(),
            });
        }
        let root_shift = RigidTransform::new(DMat3::IDENTITY, pose.root_translation);
        let mut skinning: Vec<RigidTransform> = Vec::with_capacity(n);
        for (j, bone) in self.bones.iter().enumerate() {
            let parent_g = match bone.parent {
                Some(p) => skinning[p],
                None => root_shift,
            };
            let q = pose.local_rotations[j];
            let g = if q == DQuat::IDENTITY {
                parent_g
            } else {
                let b = bone.bone_to_world.rotation;
                let rot_world = b * DMat3::from_quat(q.normalize()) * b.transpose();
                let local = RigidTransform::new(rot_world, bone.head - rot_world * bone.head);
                parent_g.compose(&local)
            };
            skinning.push(g);
        }
        let bone_to_world: Vec<RigidTransform> = self
            .bones
            .iter()
            .zip(&skinning)
            .map(|(b, g)| g.compose(&b.bone_to_world))
            .collect();
        let heads = bone_to_world.iter().map(|p| p.translation).collect();
        let tails = bone_to_world
            .iter()
            .zip(&self.bones)
            .map(|(p, b)| p.apply_point_f64(DVec3::new(0.0, b.length, 0.0)))
            .collect();
        Ok(PosedSkeleton {
            skinning,
            bone_to_world,
            heads,
            tails,
        })
    }

    /// The skinning transforms `G_j` of [`Skeleton::pose`] only.
    pub fn pose_transforms(&self, pose: &Pose) -> Result<Vec<RigidTransform>, SkeletonError> {
        Ok(self.pose(pose)?.skinning)
    }
}

fn joint_position<'g>(
    joint: &JointRef,
    positions: &[Vec3],
    group_vertices: &impl Fn(&str) -> Option<&'g [u32]>,
    file: &str,
    bone: &str,
    which: &str,
) -> Result<DVec3, SkeletonError> {
    let (indices, field): (&[u32], &str) = match joint {
        JointRef::Cube(name) => match group_vertices(name) {
            Some(v) if !v.is_empty() => (v, "cube_name"),
            _ => {
                return Err(SkeletonError::MissingCube {
                    file: file.to_string(),
                    bone: bone.to_string(),
                    field: format!("{which}.cube_name"),
                    cube: name.clone(),
                });
            }
        },
        JointRef::Mean(v) => (v, "vertex_indices"),
        JointRef::Vertex(v) => (std::slice::from_ref(v), "vertex_index"),
    };
    let mut sum = DVec3::ZERO;
    for &i in indices {
        let p = positions
            .get(i as usize)
            .ok_or_else(|| SkeletonError::VertexOutOfRange {
                file: file.to_string(),
                bone: bone.to_string(),
                field: format!("{which}.{field}"),
                index: i,
                count: positions.len(),
            })?;
        sum += p.as_dvec3();
    }
    Ok(sum / indices.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::rig::RigFile;

    #[test]
    fn blender_frame_known_values() {
        // Bone along Blender's +Y, no roll: the identity.
        let m = blender_vec_roll_to_mat3(DVec3::new(0.0, 2.0, 0.0), 0.0);
        assert!(m.abs_diff_eq(DMat3::IDENTITY, 1e-15));
        // Bone pointing up (+Z): Blender gives X = +X, Y = +Z, Z = −Y.
        let m = blender_vec_roll_to_mat3(DVec3::Z, 0.0);
        assert!(m.x_axis.abs_diff_eq(DVec3::X, 1e-15));
        assert!(m.y_axis.abs_diff_eq(DVec3::Z, 1e-15));
        assert!(m.z_axis.abs_diff_eq(-DVec3::Y, 1e-15));
        // Roll +90° about +Z turns X onto +Y.
        let m = blender_vec_roll_to_mat3(DVec3::Z, std::f64::consts::FRAC_PI_2);
        assert!(m.x_axis.abs_diff_eq(DVec3::Y, 1e-15), "{m}");
        // Pointing down −Y: the half-turn about Z.
        let m = blender_vec_roll_to_mat3(-DVec3::Y, 0.0);
        assert!(m.abs_diff_eq(DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0)), 1e-15));
        // Within Blender's critical cone about −Y: snapped to the half-turn.
        let m = blender_vec_roll_to_mat3(DVec3::new(1e-7, -1.0, 0.0), 0.0);
        assert!(m.abs_diff_eq(DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0)), 1e-15));
        // Just outside it: the formula, a rotation taking Y onto n.
        let d = DVec3::new(1e-3, -1.0, 0.0);
        let m = blender_vec_roll_to_mat3(d, 0.0);
        assert!(crate::geom::orthonormality_error(&m) < 1e-12);
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        assert!(m.y_axis.abs_diff_eq(d.normalize(), 1e-12));
    }

    #[test]
    fn blender_frame_is_a_minimal_rotation_plus_roll() {
        for (d, roll) in [
            (DVec3::new(0.3, -0.2, 0.9), 0.4),
            (DVec3::new(-1.0, 0.1, -0.3), -2.5),
            (DVec3::new(0.0, -0.9, 0.1), 1.0),
        ] {
            let m = blender_vec_roll_to_mat3(d, roll);
            assert!(crate::geom::orthonormality_error(&m) < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            assert!(m.y_axis.abs_diff_eq(d.normalize(), 1e-12));
            // Without roll: the rotation axis is Y × n (minimal rotation).
            let b = blender_vec_roll_to_mat3(d, 0.0);
            let axis = DVec3::Y.cross(d).normalize();
            assert!((b * axis).abs_diff_eq(axis, 1e-12));
            // The roll turns X about n by `roll`.
            let angle = b.x_axis.angle_between(m.x_axis);
            assert!((angle - roll.abs()).abs() < 1e-9, "{angle} vs {roll}");
        }
    }

    #[test]
    fn ours_blender_round_trip() {
        let p = DVec3::new(0.1, 0.7, 0.2);
        assert_eq!(ours_to_blender(p), DVec3::new(0.1, -0.2, 0.7));
        assert!(blender_to_ours(ours_to_blender(p)).abs_diff_eq(p, 1e-15));
        assert!((OURS_TO_BLENDER.determinant() - 1.0).abs() < 1e-15);
    }

    fn two_bone_rig() -> RigFile {
        RigFile::parse(
            r#"{
            "root": {"head": {"strategy": "VERTEX", "vertex_index": 0},
                     "tail": {"strategy": "VERTEX", "vertex_index": 1}, "parent": "", "roll": 0.0},
            "arm": {"head": {"strategy": "CUBE", "cube_name": "joint-elbow"},
                    "tail": {"strategy": "MEAN", "vertex_indices": [2, 3]}, "parent": "root", "roll": 0.3}
        }"#,
            "two.json",
        )
        .unwrap()
    }

    #[test]
    fn joints_from_strategies_and_errors() {
        let positions = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.2),
        ];
        let cube = [1u32, 1];
        let sk = Skeleton::from_rig(&two_bone_rig(), &positions, |n| {
            (n == "joint-elbow").then_some(&cube[..])
        })
        .unwrap();
        assert_eq!(sk.bone_names(), ["root", "arm"]);
        assert_eq!(sk.bones[1].head, DVec3::new(0.0, 1.0, 0.0));
        assert!((sk.bones[1].tail - DVec3::new(1.0, 1.0, 0.1)).length() < 1e-7);
        assert!((sk.bones[1].length - (1.0f64 + 0.01).sqrt()).abs() < 1e-7);

        let err = Skeleton::from_rig(&two_bone_rig(), &positions, |_| None)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`arm`") && err.contains("head.cube_name") && err.contains("joint-elbow"),
            "{err}"
        );
        let err = Skeleton::from_rig(&two_bone_rig(), &positions[..3], |_| Some(&cube[..]))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("tail.vertex_indices") && err.contains("vertex 3"),
            "{err}"
        );
        let err = Skeleton::from_rig(&two_bone_rig(), &[Vec3::ZERO; 4], |_| Some(&cube[..]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`root`") && err.contains("coincide"), "{err}");
    }

    #[test]
    fn fk_of_two_bones_matches_hand_computation() {
        let positions = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let cube = [1u32];
        let sk = Skeleton::from_rig(&two_bone_rig(), &positions, |_| Some(&cube[..])).unwrap();
        let rest = sk.pose(&Pose::rest(2)).unwrap();
        assert!(rest.skinning.iter().all(|g| *g == RigidTransform::IDENTITY));
        // Root turned 90° about its local X axis, and shifted by 5 m in z.
        let mut pose = Pose::rest(2);
        pose.local_rotations[0] = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2);
        pose.root_translation = DVec3::new(0.0, 0.0, 5.0);
        let posed = sk.pose(&pose).unwrap();
        let axis_world = sk.bones[0].bone_to_world.rotation * DVec3::X;
        let r = DMat3::from_axis_angle(axis_world, std::f64::consts::FRAC_PI_2);
        let expect_tail = r * DVec3::new(1.0, 1.0, 0.0) + pose.root_translation;
        assert!(
            posed.tails[1].abs_diff_eq(expect_tail, 1e-12),
            "{:?}",
            posed.tails[1]
        );
        assert!(posed.heads[1].abs_diff_eq(r * DVec3::Y + pose.root_translation, 1e-12));
        assert!(
            posed.bone_to_world[1]
                .rotation
                .abs_diff_eq(r * sk.bones[1].bone_to_world.rotation, 1e-12)
        );
        let err = sk.pose(&Pose::rest(3)).unwrap_err().to_string();
        assert!(err.contains("expected 2, found 3"), "{err}");
    }
}
