//! Semantic poses and the "relaxed default pose" generator (paper Fig. 1).
//!
//! A [`PoseParams`] says in anatomical terms how a body deviates from the
//! template's rest pose (the canonical pose: upper arms about 50° below
//! horizontal, elbows slightly bent): arm abduction and forward flexion,
//! elbow and knee flexion, hip abduction (legs apart), torso twist / side
//! tilt / forward lean, head twist / tilt / nod. Angles in degrees.
//!
//! [`PoseParams::to_pose`] turns them into per-bone local rotations for either
//! rig (`cmu_mb` or `default`: the bone names of both are known here). An
//! action about a body axis (world frame at rest: +X the body's left, +Y up,
//! +Z forward) becomes, for bone j with rest rotation `B_j`, the local
//! rotation `q_local = B_jᵀ · q_axis · B_j`, so that FK
//! (`B_j · q_local · B_jᵀ = q_axis`) applies it about that axis through the
//! bone's head; a child's axis turns with its parents, as anatomy's does.
//! Actions spread over a chain (spine, neck) split the angle evenly. Elbows
//! and knees bend about their bone's own local X axis (the hinge of both
//! MakeHuman rigs).
//!
//! Sign conventions (positive values): abduction raises the arm / spreads the
//! leg sideways; flexion swings the arm or leg forward and bends the elbow or
//! knee; twist turns the torso or head to the body's left; tilt leans it to
//! the body's left; lean / nod bends it forward; `body_turn` turns the whole
//! body about the vertical through its root joint (the pelvis) to its left,
//! i.e. counter-clockwise seen from above: a customer facing the booth's front
//! (+Z) and turned by 90° faces +X.

use super::assets::{Assets, BodyError};
use super::rig::RigFile;
use super::skeleton::{Pose, PosedSkeleton, Skeleton, SkeletonError};
use super::skinning::{dqs, lbs};
use super::template::Template;
use super::weights::SkinWeights;
use crate::geom::TriMesh;
use glam::{DQuat, DVec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};
use serde::{Deserialize, Serialize};

/// Anatomical pose parameters (degrees). `[left, right]` pairs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseParams {
    /// Arm raised sideways (+) or lowered (−) from rest.
    pub arm_abduction: [f64; 2],
    /// Arm swung forward (+) or back (−).
    pub arm_flexion: [f64; 2],
    /// Extra elbow bend (+) or straightening (−).
    pub elbow_flexion: [f64; 2],
    /// Leg spread sideways (+).
    pub hip_abduction: [f64; 2],
    /// Leg swung forward (+) or back (−) at the hip: a step.
    #[serde(skip_serializing_if = "is_zero_pair")]
    pub hip_flexion: [f64; 2],
    /// Knee bend (+).
    pub knee_flexion: [f64; 2],
    /// Torso turned to the body's left (+), spread over the spine.
    pub torso_twist: f64,
    /// Torso leaning to the body's left (+).
    pub torso_tilt: f64,
    /// Torso leaning forward (+).
    pub torso_lean: f64,
    /// Head turned to the left (+), spread over neck and head.
    pub head_twist: f64,
    /// Head tilted to the left (+).
    pub head_tilt: f64,
    /// Head nodded forward (+).
    pub head_nod: f64,
    /// The whole body turned about the vertical to its left (+), away from
    /// the booth's front.
    #[serde(skip_serializing_if = "is_zero")]
    pub body_turn: f64,
}

// Fields added after the first records were written are left out when zero,
// so the records of poses without them keep their bytes.
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_zero_pair(v: &[f64; 2]) -> bool {
    v[0] == 0.0 && v[1] == 0.0
}

/// How an action turns a bone.
#[derive(Clone, Copy)]
enum Axis {
    /// About a body axis at rest (world frame), scaled by a sign.
    Body(DVec3),
    /// About the bone's own local X axis (elbow and knee hinges).
    LocalX,
}

/// Bone names of one action per rig: `(cmu_mb bones, default bones)`.
struct Action {
    cmu_mb: &'static [&'static str],
    default: &'static [&'static str],
    axis: Axis,
}

const ARM_L: Action = Action {
    cmu_mb: &["LeftArm"],
    default: &["upperarm01.L"],
    axis: Axis::Body(DVec3::Z),
};
const ARM_R: Action = Action {
    cmu_mb: &["RightArm"],
    default: &["upperarm01.R"],
    axis: Axis::Body(DVec3::NEG_Z),
};
const ARM_FLEX_L: Action = Action {
    cmu_mb: &["LeftArm"],
    default: &["upperarm01.L"],
    axis: Axis::Body(DVec3::NEG_X),
};
const ARM_FLEX_R: Action = Action {
    cmu_mb: &["RightArm"],
    default: &["upperarm01.R"],
    axis: Axis::Body(DVec3::NEG_X),
};
const ELBOW_L: Action = Action {
    cmu_mb: &["LeftForeArm"],
    default: &["lowerarm01.L"],
    axis: Axis::LocalX,
};
const ELBOW_R: Action = Action {
    cmu_mb: &["RightForeArm"],
    default: &["lowerarm01.R"],
    axis: Axis::LocalX,
};
const HIP_L: Action = Action {
    cmu_mb: &["LeftUpLeg"],
    default: &["upperleg01.L"],
    axis: Axis::Body(DVec3::Z),
};
const HIP_R: Action = Action {
    cmu_mb: &["RightUpLeg"],
    default: &["upperleg01.R"],
    axis: Axis::Body(DVec3::NEG_Z),
};
const HIP_FLEX_L: Action = Action {
    cmu_mb: &["LeftUpLeg"],
    default: &["upperleg01.L"],
    axis: Axis::Body(DVec3::NEG_X),
};
const HIP_FLEX_R: Action = Action {
    cmu_mb: &["RightUpLeg"],
    default: &["upperleg01.R"],
    axis: Axis::Body(DVec3::NEG_X),
};
const BODY_TURN: Action = Action {
    cmu_mb: &["Hips"],
    default: &["root"],
    axis: Axis::Body(DVec3::Y),
};
const KNEE_L: Action = Action {
    cmu_mb: &["LeftLeg"],
    default: &["lowerleg01.L"],
    axis: Axis::LocalX,
};
const KNEE_R: Action = Action {
    cmu_mb: &["RightLeg"],
    default: &["lowerleg01.R"],
    axis: Axis::LocalX,
};
const SPINE_CMU: &[&str] = &["LowerBack", "Spine", "Spine1"];
const SPINE_DEFAULT: &[&str] = &["spine05", "spine04", "spine03", "spine02", "spine01"];
const NECK_CMU: &[&str] = &["Neck", "Neck1", "Head"];
const NECK_DEFAULT: &[&str] = &["neck01", "neck02", "neck03", "head"];

const fn chain(
    cmu_mb: &'static [&'static str],
    default: &'static [&'static str],
    axis: DVec3,
) -> Action {
    Action {
        cmu_mb,
        default,
        axis: Axis::Body(axis),
    }
}

/// Why a pose could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PoseError {
    /// The skeleton is neither MakeHuman's cmu_mb nor its default rig.
    #[error("the skeleton has no bone `{bone}`: poses know the cmu_mb and default MakeHuman rigs")]
    UnknownRig {
        /// The first bone looked for and not found.
        bone: &'static str,
    },
    /// Loading or using the rig, weights or skeleton failed.
    #[error(transparent)]
    Skeleton(#[from] SkeletonError),
    /// Shaping or the template failed.
    #[error(transparent)]
    Body(#[from] BodyError),
    /// A parameter is NaN or infinite.
    #[error("pose parameter {field} = {value}: expected a finite angle in degrees")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
}

impl crate::error::Classify for PoseError {
    fn class(&self) -> crate::ErrorClass {
        match self {
            PoseError::Skeleton(e) => e.class(),
            PoseError::Body(e) => e.class(),
            _ => crate::ErrorClass::BadInput,
        }
    }
}

impl PoseParams {
    /// Every parameter with its name, for validation and reports.
    pub fn fields(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("arm_abduction[0]", self.arm_abduction[0]),
            ("arm_abduction[1]", self.arm_abduction[1]),
            ("arm_flexion[0]", self.arm_flexion[0]),
            ("arm_flexion[1]", self.arm_flexion[1]),
            ("elbow_flexion[0]", self.elbow_flexion[0]),
            ("elbow_flexion[1]", self.elbow_flexion[1]),
            ("hip_abduction[0]", self.hip_abduction[0]),
            ("hip_abduction[1]", self.hip_abduction[1]),
            ("hip_flexion[0]", self.hip_flexion[0]),
            ("hip_flexion[1]", self.hip_flexion[1]),
            ("knee_flexion[0]", self.knee_flexion[0]),
            ("knee_flexion[1]", self.knee_flexion[1]),
            ("torso_twist", self.torso_twist),
            ("torso_tilt", self.torso_tilt),
            ("torso_lean", self.torso_lean),
            ("head_twist", self.head_twist),
            ("head_tilt", self.head_tilt),
            ("head_nod", self.head_nod),
            ("body_turn", self.body_turn),
        ]
    }

    /// The per-bone local rotations of this pose for `skeleton` (module
    /// docs); root translation zero.
    pub fn to_pose(&self, skeleton: &Skeleton) -> Result<Pose, PoseError> {
        for (field, value) in self.fields() {
            if !value.is_finite() {
                return Err(PoseError::NonFinite { field, value });
            }
        }
        let is_cmu = skeleton.bone_index("LeftForeArm").is_some();
        if !is_cmu && skeleton.bone_index("lowerarm01.L").is_none() {
            return Err(PoseError::UnknownRig {
                bone: "LeftForeArm",
            });
        }
        let mut pose = Pose::rest(skeleton.len());
        // The body turn first: it turns the root, every other action is
        // about axes of the (turned) body.
        let actions: [(Action, f64); 19] = [
            (BODY_TURN, self.body_turn),
            (ARM_L, self.arm_abduction[0]),
            (ARM_R, self.arm_abduction[1]),
            (ARM_FLEX_L, self.arm_flexion[0]),
            (ARM_FLEX_R, self.arm_flexion[1]),
            (ELBOW_L, self.elbow_flexion[0]),
            (ELBOW_R, self.elbow_flexion[1]),
            (HIP_L, self.hip_abduction[0]),
            (HIP_R, self.hip_abduction[1]),
            (HIP_FLEX_L, self.hip_flexion[0]),
            (HIP_FLEX_R, self.hip_flexion[1]),
            (KNEE_L, self.knee_flexion[0]),
            (KNEE_R, self.knee_flexion[1]),
            (chain(SPINE_CMU, SPINE_DEFAULT, DVec3::Y), self.torso_twist),
            (
                chain(SPINE_CMU, SPINE_DEFAULT, DVec3::NEG_Z),
                self.torso_tilt,
            ),
            (chain(SPINE_CMU, SPINE_DEFAULT, DVec3::X), self.torso_lean),
            (chain(NECK_CMU, NECK_DEFAULT, DVec3::Y), self.head_twist),
            (chain(NECK_CMU, NECK_DEFAULT, DVec3::NEG_Z), self.head_tilt),
            (chain(NECK_CMU, NECK_DEFAULT, DVec3::X), self.head_nod),
        ];
        for (action, degrees) in actions {
            if degrees == 0.0 {
                continue;
            }
            let names = if is_cmu {
                action.cmu_mb
            } else {
                action.default
            };
            let share = degrees.to_radians() / names.len() as f64;
            for name in names {
                let j = skeleton
                    .bone_index(name)
                    .ok_or(PoseError::UnknownRig { bone: name })?;
                let q = match action.axis {
                    Axis::LocalX => DQuat::from_axis_angle(DVec3::X, share),
                    Axis::Body(axis) => {
                        let b = DQuat::from_mat3(&skeleton.bones[j].bone_to_world.rotation);
                        b.inverse() * DQuat::from_axis_angle(axis, share) * b
                    }
                };
                pose.local_rotations[j] = (pose.local_rotations[j] * q).normalize();
            }
        }
        Ok(pose)
    }
}

/// The paper's "relaxed default pose" with its unintended variation (Fig. 1):
/// standard deviations / ranges in degrees of each parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseVariation {
    /// Arm abduction: uniform in ±this.
    pub arm_abduction: f64,
    /// Arm flexion: normal SD.
    pub arm_flexion_sd: f64,
    /// Extra elbow flexion: uniform in [0, this].
    pub elbow_flexion: f64,
    /// Hip abduction (legs apart): uniform in [0, this].
    pub hip_abduction: f64,
    /// Knee flexion: uniform in [0, this].
    pub knee_flexion: f64,
    /// Torso twist, tilt and lean: normal SD.
    pub torso_sd: f64,
    /// Head twist, tilt and nod: normal SD.
    pub head_sd: f64,
}

impl Default for PoseVariation {
    /// Arms raised or lowered ±15°, elbows bent up to 25°, legs apart up to
    /// 8°, knees up to 5°, torso 4° and head 6° (SD): the paper's Fig. 1.
    fn default() -> Self {
        PoseVariation {
            arm_abduction: 15.0,
            arm_flexion_sd: 6.0,
            elbow_flexion: 25.0,
            hip_abduction: 8.0,
            knee_flexion: 5.0,
            torso_sd: 4.0,
            head_sd: 6.0,
        }
    }
}

impl PoseVariation {
    /// Draws one pose from `seed` (the same seed gives the same pose).
    pub fn sample(&self, seed: u64) -> PoseParams {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_0FB0_D1E5);
        let mut sym = |half: f64| -> f64 {
            Uniform::new_inclusive(-half.abs(), half.abs()).map_or(0.0, |d| d.sample(&mut rng))
        };
        let arm = [sym(self.arm_abduction), sym(self.arm_abduction)];
        let elbow = [
            sym(self.elbow_flexion * 0.5) + self.elbow_flexion * 0.5,
            sym(self.elbow_flexion * 0.5) + self.elbow_flexion * 0.5,
        ];
        let hip = [
            sym(self.hip_abduction * 0.5) + self.hip_abduction * 0.5,
            sym(self.hip_abduction * 0.5) + self.hip_abduction * 0.5,
        ];
        let knee = [
            sym(self.knee_flexion * 0.5) + self.knee_flexion * 0.5,
            sym(self.knee_flexion * 0.5) + self.knee_flexion * 0.5,
        ];
        let mut normal = |sd: f64| -> f64 {
            Normal::new(0.0, sd.abs()).map_or(0.0, |d| {
                d.sample(&mut rng).clamp(-3.0 * sd.abs(), 3.0 * sd.abs())
            })
        };
        PoseParams {
            arm_abduction: arm,
            arm_flexion: [normal(self.arm_flexion_sd), normal(self.arm_flexion_sd)],
            elbow_flexion: elbow,
            hip_abduction: hip,
            knee_flexion: knee,
            torso_twist: normal(self.torso_sd),
            torso_tilt: normal(self.torso_sd),
            torso_lean: normal(self.torso_sd),
            head_twist: normal(self.head_sd),
            head_tilt: normal(self.head_sd),
            head_nod: normal(self.head_sd),
            ..PoseParams::default()
        }
    }

    /// "The same person in `n` poses" (paper Fig. 6 right): `n` independent
    /// draws from `seed`.
    pub fn sample_set(&self, seed: u64, n: usize) -> Vec<PoseParams> {
        (0..n as u64)
            .map(|i| self.sample(seed.wrapping_mul(0x2545_F491_4F6C_DD1D).wrapping_add(i)))
            .collect()
    }
}

/// Which skinning poses a body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Skinning {
    /// Linear blend skinning (what the model and the fitter use).
    Lbs,
    /// Dual-quaternion skinning (ground truth: no candy-wrapper collapse).
    Dqs,
}

/// A body posed by [`Poser::pose_body`].
#[derive(Debug, Clone)]
pub struct PosedBody {
    /// The posed skin (body vertices, template topology), world (m).
    pub mesh: TriMesh,
    /// The skeleton embedded in the shaped body at rest.
    pub skeleton: Skeleton,
    /// The posed skeleton.
    pub posed: PosedSkeleton,
}

/// A rig with its skin weights, ready to pose shaped bodies.
#[derive(Debug, Clone)]
pub struct Poser {
    rig: RigFile,
    weights: SkinWeights,
}

impl Poser {
    /// Loads MakeHuman's `rig_name` rig (`cmu_mb` or `default`) and its
    /// weights, restricted to the template's body vertices.
    pub fn load(assets: &Assets, template: &Template, rig_name: &str) -> Result<Poser, PoseError> {
        let rig = RigFile::load(&assets.rig_json(rig_name))?;
        let names: Vec<&str> = rig.bones.iter().map(|b| b.name.as_str()).collect();
        let map =
            SkinWeights::full_to_body_map(template.full_vertex_count(), template.body_to_full())?;
        let weights = SkinWeights::load(&assets.weights_json(rig_name), &map, &names)?;
        Ok(Poser { rig, weights })
    }

    /// The rig.
    pub fn rig(&self) -> &RigFile {
        &self.rig
    }

    /// The skin weights (per body vertex).
    pub fn weights(&self) -> &SkinWeights {
        &self.weights
    }

    /// Rest bodies to calibrate a skeleton embedding with
    /// ([`crate::model::instance::SkeletonEmbedding::new`]): persons
    /// `0..count` of the population of `seed` (default options), shaped in
    /// the rest pose, each as its body vertices (m) and this rig's skeleton
    /// of the shaped mesh.
    pub fn rest_bodies(
        &self,
        shaper: &super::shape::Shaper,
        seed: u64,
        count: usize,
    ) -> Result<Vec<(Vec<glam::Vec3>, Skeleton)>, PoseError> {
        let template = shaper.template();
        let people = super::population::generate_population(
            shaper,
            &super::population::PopulationOptions {
                seed,
                ..Default::default()
            },
            count,
        )?;
        people
            .iter()
            .map(|p| {
                let full = shaper.shape(&p.shape)?;
                let skeleton = self.skeleton(template, &full)?;
                Ok((template.body_mesh(&full)?.positions, skeleton))
            })
            .collect()
    }

    /// The skeleton of a shaped full mesh (joints from the rig's strategies).
    pub fn skeleton(
        &self,
        template: &Template,
        full_positions: &[glam::Vec3],
    ) -> Result<Skeleton, PoseError> {
        Ok(Skeleton::from_rig(&self.rig, full_positions, |g| {
            template.group_vertices(g)
        })?)
    }

    /// Poses the shaped full mesh `full_positions` (m) by `params` with this
    /// rig and `skinning`; the posed skin keeps the template's topology.
    pub fn pose_body(
        &self,
        template: &Template,
        full_positions: &[glam::Vec3],
        params: &PoseParams,
        skinning: Skinning,
    ) -> Result<PosedBody, PoseError> {
        let skeleton = self.skeleton(template, full_positions)?;
        let posed = skeleton.pose(&params.to_pose(&skeleton)?)?;
        let rest = template.body_mesh(full_positions)?;
        let positions = match skinning {
            Skinning::Lbs => lbs(&rest.positions, &self.weights, &posed.skinning)?,
            Skinning::Dqs => dqs(&rest.positions, &self.weights, &posed.skinning)?,
        };
        Ok(PosedBody {
            mesh: TriMesh::new(positions, rest.triangles),
            skeleton,
            posed,
        })
    }
}
