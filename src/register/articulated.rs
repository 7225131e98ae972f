//! Articulated ICP (DESIGN §5, LARAP's initialisation): the template's own
//! skeleton and linear-blend skinning posed to a target cloud — pose only
//! (plus, optionally, one scale per bone), no shape — so that LARAP
//! afterwards only explains shape and small pose residuals.
//!
//! Model. Rest vertices `v_i`, rest heads `h_k`, LBS weights `w_ij`. Each
//! bone has a rotation `Q_k` about its rest head, expressed in the rest world
//! frame, and a scale `s_k = exp(σ_k)`; the root also has a translation `t`.
//! The per-bone similarity `G_k x = L_k x + c_k` is
//! `G_k = G_parent · T(h_k) · s_k Q_k · T(−h_k)` (`G_parent` of the root:
//! translation by `t`), so a bone's rotation and scale carry its subtree
//! along. Skinned vertex: `v'_i = Σ_j w_ij G_j v_i`; posed joint
//! `p_k = G_k h_k`. That is [`BoneScale::Uniform`]; with a length stretch
//! ([`BoneScale::Length`], the default for the limbs) the bone's frame is
//! `M_k = M_parent · T(d_k + h_k) · Q_k · T(−h_k)` and its skinning transform
//! `G_k = M_k · T(h_k) S_k T(−h_k)`, `S_k = I + (s_k − 1) a_k a_kᵀ` along its
//! rest axis `a_k`, `d_k = (s_parent − 1)(a_parent·(h_k − h_parent)) a_parent`
//! when the parent is stretched (0 otherwise); the subtree hangs on `M_k`.
//! The scale's Jacobian is then `M_k's linear part · a_k (a_k·(v − h_k)) s_k`
//! on the bone's own vertices and `· a_k (a_k·(h_c − h_k)) s_k` (a
//! translation) below its child `c`.
//!
//! Increments (Gauss-Newton on the manifold). A rotation `δω_k` about the
//! posed joint in the posed world frame and a log-scale `δσ_k` about it,
//! applied to bone k and its subtree, move vertex i by
//! `δω_k × u_ik + δσ_k u_ik` with `u_ik = Σ_{j ∈ subtree(k)} w_ij (G_j v_i −
//! p_k)`; the translation moves every vertex by `δt`. These are the analytic
//! Jacobians. The update is `Q_k ← exp(R_parentᵀ δω_k) Q_k`,
//! `σ_k ← σ_k + δσ_k` (`R_parent` the rotation part of `L_parent`).
//!
//! Energy (per outer iteration, correspondences fixed): the mean over
//! correspondences of `(n·(v'_i − q))² + w_pt |v'_i − q|²` (point-to-plane
//! with the target normal plus a little point-to-point), the template →
//! target pairs (closest target point of each skinned vertex) and optionally
//! target → template pairs (closest skinned vertex of every m-th target
//! point; they pull limbs that no template vertex reaches), both pruned by
//! distance and normal angle; plus the pose prior `λ_rot Σ_k |log Q_k|²`
//! (not on the root) and `λ_scale Σ_k σ_k²`. Levenberg-Marquardt steps on
//! the dense normal equations (3 + 4 × bones unknowns; 127 for cmu_mb).
//! Coarse to fine: the stages free the root first (rigid + height scale),
//! then the torso and limbs, then every bone.
//!
//! Frames and units: rest template, target and result in one frame (the
//! booth world, m, +Y up, the customer facing +Z); angles in radians.

use crate::body::skeleton::{Pose, Skeleton};
use crate::body::weights::SkinWeights;
use crate::error::{Classify, ErrorClass};
use crate::geom::{KdTree, PointCloud};
use glam::{DMat3, DQuat, DVec3, Vec3};
use rayon::prelude::*;

/// Errors of the articulated alignment.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ArticulatedError {
    /// Two inputs of the model disagree in size.
    #[error("articulated model: {what}: expected {expected}, found {found}")]
    Count {
        /// What was counted.
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Given count.
        found: usize,
    },
    /// An option has a value outside its domain.
    #[error("articulated option `{field}`: expected {expected}, got {got}")]
    Option {
        /// The option (`stages[1].free_bones`, `prior_rotation`…).
        field: String,
        /// What is accepted.
        expected: &'static str,
        /// What was given.
        got: String,
    },
    /// The target cloud is unusable.
    #[error("articulated input `{field}`: {problem}")]
    Input {
        /// `target.normals`, `target.positions`.
        field: String,
        /// What is wrong and what was expected.
        problem: String,
    },
}

impl Classify for ArticulatedError {
    fn class(&self) -> ErrorClass {
        ErrorClass::BadInput
    }
}

/// One stage of the coarse-to-fine schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct ArticulatedStage {
    /// Bones whose rotation is free in this stage (names of the skeleton);
    /// `None`: every bone. The root's translation, rotation and scale are
    /// always free.
    pub free_bones: Option<Vec<String>>,
    /// Whether the non-root bones' scales are free (only if
    /// [`ArticulatedOptions::bone_scales`]).
    pub scales: bool,
    /// Outer iterations (correspondence searches) at most.
    pub iterations: usize,
    /// Correspondences farther than this are dropped (m).
    pub max_distance_m: f64,
    /// Only every `vertex_stride`-th template vertex seeks a forward pair
    /// (1: all); the coarse stages need far fewer than 13,380.
    pub vertex_stride: usize,
}

/// Options of [`ArticulatedIcp`].
#[derive(Debug, Clone, PartialEq)]
pub struct ArticulatedOptions {
    /// The schedule.
    pub stages: Vec<ArticulatedStage>,
    /// Correspondences whose normals differ by more than this are dropped
    /// (degrees).
    pub max_normal_angle_deg: f64,
    /// Weight of the point-to-point term next to point-to-plane (1).
    pub point_to_point_weight: f64,
    /// Use target → template correspondences too.
    pub reverse_correspondences: bool,
    /// Every how many target points a reverse correspondence is sought.
    pub reverse_stride: usize,
    /// At most this many reverse queries: the stride grows for large
    /// targets (0: no cap).
    pub max_reverse_points: usize,
    /// Weight of the reverse pairs' mean next to the forward pairs' mean.
    pub reverse_weight: f64,
    /// Pose prior on each non-root bone's rotation (m² per rad²).
    pub prior_rotation: f64,
    /// Per-bone scale as an unknown (see [`BoneScale`] for how it acts).
    pub bone_scales: bool,
    /// How a non-root bone's scale acts: uniform and inherited by the
    /// subtree, or along the bone's axis only.
    pub scale_mode: BoneScale,
    /// Prior on each non-root log-scale (m² per unit²).
    pub prior_scale: f64,
    /// A stage ends when the relative energy decrease of an iteration is
    /// below this.
    pub tolerance: f64,
}

/// How the scale `s_k = exp(σ_k)` of a non-root bone acts (the root's is
/// always one uniform scale of the whole body).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BoneScale {
    /// A uniform scale about the bone's head, inherited by its subtree: a
    /// longer thigh is also a thicker thigh, and a thicker, longer leg below.
    Uniform,
    /// A stretch along the bone's rest axis `a_k` (head → tail) about its
    /// head, `S_k = I + (s_k − 1) a_k a_kᵀ`, not inherited: the children only
    /// move with the stretched bone's axial extent (their heads shift by
    /// `(s_k − 1) (a_k·(h_c − h_k)) a_k`). Girth is left to LARAP. (Normals
    /// are carried by the linear map, not its inverse transpose: exact for
    /// `s_k = 1`, a few degrees off at 10 % stretch, only used for pruning.)
    Length,
    /// [`BoneScale::Length`] for the named bones, [`BoneScale::Uniform`] for
    /// the others.
    LengthOf(Vec<String>),
}

/// The cmu_mb bones whose scale is a length stretch by default: thighs,
/// shins, upper arms, forearms and feet (tubes whose girth LARAP fits), and
/// the hip and shoulder offsets (pelvis and shoulder width). The trunk
/// (LowerBack, Spine, Spine1), neck, head, hands and toes keep a uniform
/// scale. Measured (docs/larap.md): worst p95 of the six test cases 27.5 mm
/// (every scale uniform) → 24.4 mm; LowerBack as a length bone helps
/// person 2 (24.0 → 22.0 mm) and costs posed person 1 (24.4 → 30.9 mm).
pub const CMU_MB_LENGTH_BONES: &[&str] = &[
    "LeftUpLeg",
    "LeftLeg",
    "RightUpLeg",
    "RightLeg",
    "LeftArm",
    "LeftForeArm",
    "RightArm",
    "RightForeArm",
    "LHipJoint",
    "RHipJoint",
    "LeftShoulder",
    "RightShoulder",
    "LeftFoot",
    "RightFoot",
];

/// The cmu_mb bones freed in the middle stage: torso, neck, head and limbs
/// (no hands, fingers or toes).
pub const CMU_MB_MAJOR_BONES: &[&str] = &[
    "LHipJoint",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "RHipJoint",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "LowerBack",
    "Spine",
    "Spine1",
    "Neck",
    "Neck1",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
];

impl Default for ArticulatedOptions {
    /// Rigid + scale (15 cm, 8 iterations, every 8th vertex), major bones
    /// (8 cm, 10, every 4th), every bone (4 cm, 10, every 2nd); 60° normals,
    /// point-to-point weight 0.1, reverse correspondences on (every 4th
    /// point, at most 10,000, weight 1), rotation prior 1e-6, bone scales on
    /// with prior 1e-4 (length stretches of [`CMU_MB_LENGTH_BONES`], uniform
    /// scales elsewhere), tolerance 1e-4.
    fn default() -> Self {
        let major: Vec<String> = CMU_MB_MAJOR_BONES.iter().map(|s| s.to_string()).collect();
        ArticulatedOptions {
            stages: vec![
                ArticulatedStage {
                    free_bones: Some(Vec::new()),
                    scales: false,
                    iterations: 8,
                    max_distance_m: 0.15,
                    vertex_stride: 8,
                },
                ArticulatedStage {
                    free_bones: Some(major),
                    scales: false,
                    iterations: 10,
                    max_distance_m: 0.08,
                    vertex_stride: 4,
                },
                ArticulatedStage {
                    free_bones: None,
                    scales: true,
                    iterations: 10,
                    max_distance_m: 0.04,
                    vertex_stride: 2,
                },
            ],
            max_normal_angle_deg: 60.0,
            point_to_point_weight: 0.1,
            reverse_correspondences: true,
            reverse_stride: 4,
            max_reverse_points: 10_000,
            reverse_weight: 1.0,
            prior_rotation: 1e-6,
            bone_scales: true,
            scale_mode: BoneScale::LengthOf(
                CMU_MB_LENGTH_BONES.iter().map(|s| s.to_string()).collect(),
            ),
            prior_scale: 1e-4,
            tolerance: 1e-4,
        }
    }
}

/// A pose of the articulated model (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ArticulatedPose {
    /// Root translation `t` (m, world).
    pub translation: DVec3,
    /// Per bone, the rotation `Q_k` about its rest head in the rest world
    /// frame (the identity at rest).
    pub rotations: Vec<DQuat>,
    /// Per bone, the log of its uniform scale `σ_k` (0 at rest), inherited
    /// by its subtree.
    pub log_scales: Vec<f64>,
}

impl ArticulatedPose {
    /// The rest pose of `bones` bones.
    pub fn rest(bones: usize) -> ArticulatedPose {
        ArticulatedPose {
            translation: DVec3::ZERO,
            rotations: vec![DQuat::IDENTITY; bones],
            log_scales: vec![0.0; bones],
        }
    }
}

/// Report of one outer iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct ArticulatedIteration {
    /// Stage index.
    pub stage: usize,
    /// Forward (template → target) correspondences kept.
    pub forward_kept: usize,
    /// Reverse (target → template) correspondences kept.
    pub reverse_kept: usize,
    /// Energy after the iteration's step (m², mean + priors).
    pub energy: f64,
    /// Mean distance of the kept forward pairs before the step (m).
    pub mean_distance_m: f64,
    /// Skinning, nearest neighbours and pruning.
    pub nn_time: std::time::Duration,
    /// Normal equations (Jacobians).
    pub jacobian_time: std::time::Duration,
    /// Levenberg-Marquardt solves and energy evaluations.
    pub solve_time: std::time::Duration,
}

/// The result of [`ArticulatedIcp::align`].
#[derive(Debug, Clone, PartialEq)]
pub struct ArticulatedFit {
    /// The posed template vertices (m, target frame): LARAP's `init`.
    pub vertices: Vec<Vec3>,
    /// The pose reached.
    pub pose: ArticulatedPose,
    /// One report per outer iteration.
    pub iterations: Vec<ArticulatedIteration>,
}

/// The template's skeleton and skin, ready to be posed to scans.
#[derive(Debug, Clone)]
pub struct ArticulatedIcp {
    rest: Vec<DVec3>,
    rest_normals: Vec<DVec3>,
    heads: Vec<DVec3>,
    parents: Vec<Option<usize>>,
    names: Vec<String>,
    bone_rotations: Vec<DMat3>,
    /// Per bone, its rest axis head → tail (unit, world).
    axes: Vec<DVec3>,
    /// Per bone, `a_parent · (h_k − h_parent)`: how far along its parent's
    /// axis its head sits (m; 0 for the root).
    axial_offsets: Vec<f64>,
    /// Per bone: itself then its ancestors up to the root.
    chains: Vec<Vec<usize>>,
    /// Per bone: its scale is a length stretch ([`BoneScale`]; never the
    /// root).
    length_bones: Vec<bool>,
    weights: SkinWeights,
    options: ArticulatedOptions,
}

/// Per-bone transforms of a pose: the skinning transforms
/// `G_k x = lin_k x + off_k` and the linear part of the frames `M_k` the
/// subtree hangs on (equal to `lin_k` for uniform scales; without the bone's
/// own stretch for length scales).
struct Fk {
    lin: Vec<DMat3>,
    off: Vec<DVec3>,
    frame_lin: Vec<DMat3>,
    /// Rotation part of each bone's linear map.
    rot: Vec<DMat3>,
    joints: Vec<DVec3>,
}

/// One correspondence: template vertex, target point and normal, weight.
#[derive(Clone, Copy)]
struct Pair {
    vertex: usize,
    target: DVec3,
    normal: DVec3,
    weight: f64,
}

impl ArticulatedIcp {
    /// The model from the template's rest vertices and normals (m, world),
    /// its skeleton at rest (cmu_mb, embedded in the same vertices) and its
    /// skin weights restricted to those vertices.
    pub fn new(
        rest_positions: &[Vec3],
        rest_normals: &[Vec3],
        skeleton: &Skeleton,
        weights: &SkinWeights,
        options: ArticulatedOptions,
    ) -> Result<ArticulatedIcp, ArticulatedError> {
        let count = |what, expected, found| {
            if expected == found {
                Ok(())
            } else {
                Err(ArticulatedError::Count {
                    what,
                    expected,
                    found,
                })
            }
        };
        count(
            "rest normals (one per vertex)",
            rest_positions.len(),
            rest_normals.len(),
        )?;
        count(
            "skin weights' vertices",
            rest_positions.len(),
            weights.vertex_count(),
        )?;
        count("skin weights' bones", skeleton.len(), weights.bone_count())?;
        if skeleton.is_empty() {
            return Err(ArticulatedError::Count {
                what: "skeleton bones (at least one)",
                expected: 1,
                found: 0,
            });
        }
        let parents: Vec<Option<usize>> = skeleton.bones.iter().map(|b| b.parent).collect();
        let mut chains = Vec::with_capacity(parents.len());
        for k in 0..parents.len() {
            let mut chain = vec![k];
            let mut at = parents[k];
            while let Some(p) = at {
                if p >= k || chain.len() > parents.len() {
                    return Err(ArticulatedError::Option {
                        field: format!("skeleton.bones[{k}].parent"),
                        expected: "a parent listed before its child",
                        got: p.to_string(),
                    });
                }
                chain.push(p);
                at = parents[p];
            }
            chains.push(chain);
        }
        let axes: Vec<DVec3> = skeleton
            .bones
            .iter()
            .map(|b| {
                let a = (b.tail - b.head).normalize_or_zero();
                if a == DVec3::ZERO {
                    b.bone_to_world.rotation * DVec3::Y
                } else {
                    a
                }
            })
            .collect();
        let axial_offsets = skeleton
            .bones
            .iter()
            .map(|b| {
                b.parent
                    .map_or(0.0, |p| axes[p].dot(b.head - skeleton.bones[p].head))
            })
            .collect();
        let model = ArticulatedIcp {
            rest: rest_positions.iter().map(|p| p.as_dvec3()).collect(),
            rest_normals: rest_normals.iter().map(|n| n.as_dvec3()).collect(),
            heads: skeleton.bones.iter().map(|b| b.head).collect(),
            parents,
            names: skeleton.bones.iter().map(|b| b.name.clone()).collect(),
            bone_rotations: skeleton
                .bones
                .iter()
                .map(|b| b.bone_to_world.rotation)
                .collect(),
            axes,
            axial_offsets,
            chains,
            length_bones: Vec::new(),
            weights: weights.clone(),
            options,
        };
        model.resolve()
    }

    /// The options.
    pub fn options(&self) -> &ArticulatedOptions {
        &self.options
    }

    /// The same model with other options (checked as in [`ArticulatedIcp::new`]).
    pub fn with_options(
        &self,
        options: ArticulatedOptions,
    ) -> Result<ArticulatedIcp, ArticulatedError> {
        ArticulatedIcp {
            options,
            ..self.clone()
        }
        .resolve()
    }

    /// Checks the options and derives the per-bone scale kinds.
    fn resolve(mut self) -> Result<ArticulatedIcp, ArticulatedError> {
        self.check_options()?;
        self.length_bones = (0..self.names.len())
            .map(|k| {
                self.parents[k].is_some()
                    && match &self.options.scale_mode {
                        BoneScale::Uniform => false,
                        BoneScale::Length => true,
                        BoneScale::LengthOf(list) => list.iter().any(|b| *b == self.names[k]),
                    }
            })
            .collect();
        Ok(self)
    }

    fn check_options(&self) -> Result<(), ArticulatedError> {
        let o = &self.options;
        let bad = |field: String, expected: &'static str, got: String| {
            Err(ArticulatedError::Option {
                field,
                expected,
                got,
            })
        };
        for (field, v) in [
            ("max_normal_angle_deg", o.max_normal_angle_deg),
            ("point_to_point_weight", o.point_to_point_weight),
            ("reverse_weight", o.reverse_weight),
            ("prior_rotation", o.prior_rotation),
            ("prior_scale", o.prior_scale),
            ("tolerance", o.tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field.into(), "a finite value ≥ 0", v.to_string());
            }
        }
        if o.reverse_stride == 0 {
            return bad("reverse_stride".into(), "at least 1", "0".into());
        }
        for (s, stage) in o.stages.iter().enumerate() {
            if stage.vertex_stride == 0 {
                return bad(
                    format!("stages[{s}].vertex_stride"),
                    "at least 1",
                    "0".into(),
                );
            }
            if !(stage.max_distance_m.is_finite() && stage.max_distance_m > 0.0) {
                return bad(
                    format!("stages[{s}].max_distance_m"),
                    "a finite distance > 0 (m)",
                    stage.max_distance_m.to_string(),
                );
            }
            for name in stage.free_bones.iter().flatten() {
                if !self.names.iter().any(|n| n == name) {
                    return bad(
                        format!("stages[{s}].free_bones"),
                        "bone names of the skeleton",
                        name.clone(),
                    );
                }
            }
        }
        if let BoneScale::LengthOf(list) = &o.scale_mode {
            for name in list {
                if !self.names.iter().any(|n| n == name) {
                    return bad(
                        "scale_mode".into(),
                        "bone names of the skeleton",
                        name.clone(),
                    );
                }
            }
        }
        Ok(())
    }

    /// Number of unknowns: translation (3), then per bone rotation (3) and
    /// log-scale (1).
    fn unknowns(&self) -> usize {
        3 + 4 * self.heads.len()
    }

    fn forward_kinematics(&self, pose: &ArticulatedPose) -> Fk {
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
    fn skin(&self, fk: &Fk) -> (Vec<DVec3>, Vec<DVec3>) {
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

    fn check_pose(&self, pose: &ArticulatedPose) -> Result<(), ArticulatedError> {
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

    /// Poses the template to `target` (m, with unit normals) from `init`
    /// (`None`: [`ArticulatedIcp::initial_pose`]).
    pub fn align(
        &self,
        target: &PointCloud,
        init: Option<&ArticulatedPose>,
    ) -> Result<ArticulatedFit, ArticulatedError> {
        let normals = target
            .normals
            .as_ref()
            .ok_or_else(|| ArticulatedError::Input {
                field: "target.normals".into(),
                problem: "the target cloud has no normals; point-to-plane needs them".into(),
            })?;
        if normals.len() != target.positions.len() {
            return Err(ArticulatedError::Input {
                field: "target.normals".into(),
                problem: format!(
                    "{} normals for {} points",
                    normals.len(),
                    target.positions.len()
                ),
            });
        }
        if target.positions.is_empty() {
            return Err(ArticulatedError::Input {
                field: "target.positions".into(),
                problem: "the target cloud is empty".into(),
            });
        }
        let mut pose = match init {
            Some(p) => {
                self.check_pose(p)?;
                p.clone()
            }
            None => self.initial_pose(&target.positions),
        };
        let tree = KdTree::build(&target.positions);
        let cos_max = self.options.max_normal_angle_deg.to_radians().cos();
        let mut iterations = Vec::new();
        let mut mu = 1e-4;
        for (s, stage) in self.options.stages.iter().enumerate() {
            let active = self.active_mask(stage);
            let mut last_energy = f64::INFINITY;
            for _ in 0..stage.iterations {
                let t0 = std::time::Instant::now();
                let fk = self.forward_kinematics(&pose);
                let (posed, posed_normals) = self.skin(&fk);
                let posed_f: Vec<Vec3> = posed.iter().map(|p| p.as_vec3()).collect();
                let max_sq = (stage.max_distance_m * stage.max_distance_m) as f32;
                // Template → target.
                let seekers: Vec<Vec3> = posed_f
                    .iter()
                    .step_by(stage.vertex_stride)
                    .copied()
                    .collect();
                let hits = tree.nearest_batch(&seekers);
                let mut pairs: Vec<Pair> = Vec::with_capacity(seekers.len());
                let mut dist_sum = 0.0;
                for (q, hit) in hits.iter().enumerate() {
                    let i = q * stage.vertex_stride;
                    let Some(h) = hit else { continue };
                    let n = normals[h.index].as_dvec3();
                    if h.dist_sq <= max_sq && n.dot(posed_normals[i]) >= cos_max {
                        dist_sum += f64::from(h.dist_sq).sqrt();
                        pairs.push(Pair {
                            vertex: i,
                            target: target.positions[h.index].as_dvec3(),
                            normal: n,
                            weight: 1.0,
                        });
                    }
                }
                let forward_kept = pairs.len();
                if forward_kept == 0 {
                    break;
                }
                for p in &mut pairs {
                    p.weight = 1.0 / forward_kept as f64;
                }
                // Target → template.
                let mut reverse_kept = 0;
                if self.options.reverse_correspondences && self.options.reverse_weight > 0.0 {
                    let vtree = KdTree::build(&posed_f);
                    let n_target = target.positions.len();
                    let mut stride = self.options.reverse_stride;
                    if self.options.max_reverse_points > 0 {
                        stride = stride.max(n_target.div_ceil(self.options.max_reverse_points));
                    }
                    let queries: Vec<usize> = (0..n_target).step_by(stride).collect();
                    let rev: Vec<Option<Pair>> = queries
                        .par_iter()
                        .map(|&q| {
                            let h = vtree.nearest(target.positions[q])?;
                            let n = normals[q].as_dvec3();
                            (h.dist_sq <= max_sq && n.dot(posed_normals[h.index]) >= cos_max).then(
                                || Pair {
                                    vertex: h.index,
                                    target: target.positions[q].as_dvec3(),
                                    normal: n,
                                    weight: 1.0,
                                },
                            )
                        })
                        .collect();
                    let rev: Vec<Pair> = rev.into_iter().flatten().collect();
                    reverse_kept = rev.len();
                    let w = self.options.reverse_weight / reverse_kept.max(1) as f64;
                    pairs.extend(rev.into_iter().map(|p| Pair { weight: w, ..p }));
                }
                let nn_time = t0.elapsed();
                let t1 = std::time::Instant::now();
                let (jtj, jtr) = self.normal_equations(&pose, &fk, &posed, &pairs, &active);
                let jacobian_time = t1.elapsed();
                let t2 = std::time::Instant::now();
                let energy_before = self.energy(&pose, &pairs, &active);
                // Levenberg-Marquardt: raise the damping until the energy drops.
                let mut accepted = None;
                for _ in 0..6 {
                    let Some(step) = solve_damped(&jtj, &jtr, &active, mu) else {
                        mu *= 10.0;
                        continue;
                    };
                    let candidate = self.apply_step(&pose, &fk, &step);
                    let e = self.energy(&candidate, &pairs, &active);
                    if e < energy_before {
                        accepted = Some((candidate, e));
                        mu = (mu / 3.0).max(1e-9);
                        break;
                    }
                    mu *= 10.0;
                }
                let energy = match accepted {
                    Some((candidate, e)) => {
                        pose = candidate;
                        e
                    }
                    None => energy_before,
                };
                iterations.push(ArticulatedIteration {
                    stage: s,
                    forward_kept,
                    reverse_kept,
                    energy,
                    mean_distance_m: dist_sum / forward_kept as f64,
                    nn_time,
                    jacobian_time,
                    solve_time: t2.elapsed(),
                });
                let converged = (last_energy - energy).abs() <= self.options.tolerance * energy;
                last_energy = energy;
                if converged {
                    break;
                }
            }
        }
        let vertices = self.posed_vertices(&pose)?;
        Ok(ArticulatedFit {
            vertices,
            pose,
            iterations,
        })
    }

    /// Which unknowns are free in `stage`.
    fn active_mask(&self, stage: &ArticulatedStage) -> Vec<bool> {
        let mut active = vec![false; self.unknowns()];
        active[..3].fill(true);
        for k in 0..self.heads.len() {
            let free = k == 0
                || match &stage.free_bones {
                    None => true,
                    Some(list) => list.iter().any(|n| *n == self.names[k]),
                };
            let base = 3 + 4 * k;
            if free {
                active[base..base + 3].fill(true);
            }
            active[base + 3] = k == 0 || (free && stage.scales && self.options.bone_scales);
        }
        active
    }

    /// Mean data energy of `pairs` plus the priors (m²).
    fn energy(&self, pose: &ArticulatedPose, pairs: &[Pair], active: &[bool]) -> f64 {
        let fk = self.forward_kinematics(pose);
        let (posed, _) = self.skin(&fk);
        let wpt = self.options.point_to_point_weight;
        let data: f64 = pairs
            .iter()
            .map(|p| {
                let d = posed[p.vertex] - p.target;
                p.weight * (p.normal.dot(d).powi(2) + wpt * d.length_squared())
            })
            .sum();
        data + self.prior_energy(pose, active)
    }

    fn prior_energy(&self, pose: &ArticulatedPose, active: &[bool]) -> f64 {
        let mut e = 0.0;
        for k in 1..self.heads.len() {
            let base = 3 + 4 * k;
            if active[base] {
                e += self.options.prior_rotation
                    * pose.rotations[k]
                        .normalize()
                        .to_scaled_axis()
                        .length_squared();
            }
            if active[base + 3] {
                e += self.options.prior_scale * pose.log_scales[k].powi(2);
            }
        }
        e
    }

    /// JᵀWJ and JᵀWr (dense, `unknowns()` square, row-major) of the data
    /// term and the priors.
    fn normal_equations(
        &self,
        pose: &ArticulatedPose,
        fk: &Fk,
        posed: &[DVec3],
        pairs: &[Pair],
        active: &[bool],
    ) -> (Vec<f64>, Vec<f64>) {
        let n = self.unknowns();
        let wpt = self.options.point_to_point_weight;
        let (mut jtj, mut jtr) = pairs
            .par_iter()
            .with_min_len(256)
            .fold(
                || (vec![0.0; n * n], vec![0.0; n]),
                |(mut jtj, mut jtr), p| {
                    // Per bone on the vertex's chains: u_ik (the rotation's
                    // lever) and the scale's displacement ∂v'/∂σ_k.
                    let mut us: Vec<(usize, DVec3, DVec3)> = Vec::with_capacity(16);
                    let v = self.rest[p.vertex];
                    for inf in self.weights.vertex(p.vertex) {
                        let j = inf.bone as usize;
                        let g = fk.lin[j] * v + fk.off[j];
                        let mut below: Option<usize> = None;
                        for &k in &self.chains[j] {
                            let u = (g - fk.joints[k]) * inf.weight;
                            let us_k = if !self.length_bones[k] {
                                u
                            } else {
                                let a = self.axes[k];
                                let along = match below {
                                    None => a.dot(v - self.heads[k]),
                                    Some(c) => self.axial_offsets[c],
                                };
                                fk.frame_lin[k]
                                    * a
                                    * (along * pose.log_scales[k].exp() * inf.weight)
                            };
                            match us.iter_mut().find(|e| e.0 == k) {
                                Some(e) => {
                                    e.1 += u;
                                    e.2 += us_k;
                                }
                                None => us.push((k, u, us_k)),
                            }
                            below = Some(k);
                        }
                    }
                    // The pair's energy w [(n·d)² + w_pt |d|²] as three
                    // orthogonal rows: n̂ with weight w (|n|² + w_pt), and two
                    // tangents with w w_pt (the same quadratic form).
                    let d = posed[p.vertex] - p.target;
                    let n_sq = p.normal.length_squared();
                    let n_unit = if n_sq > 0.0 {
                        p.normal / n_sq.sqrt()
                    } else {
                        DVec3::X
                    };
                    let (t1, t2) = n_unit.any_orthonormal_pair();
                    let rows = [
                        (n_unit, p.weight * (n_sq + wpt)),
                        (t1, p.weight * wpt),
                        (t2, p.weight * wpt),
                    ];
                    let nrows = if wpt > 0.0 { 3 } else { 1 };
                    // The active unknowns this pair touches (one pattern
                    // for all rows) and each row's Jacobian entries.
                    let mut idx: Vec<usize> = Vec::with_capacity(3 + 4 * us.len());
                    let mut val: [Vec<f64>; 3] =
                        std::array::from_fn(|_| Vec::with_capacity(3 + 4 * us.len()));
                    for a in 0..3 {
                        idx.push(a);
                    }
                    for &(k, _, _) in &us {
                        let base = 3 + 4 * k;
                        idx.extend((base..base + 4).filter(|&x| active[x]));
                    }
                    for (r, &(dir, _)) in rows.iter().enumerate().take(nrows) {
                        let vals = &mut val[r];
                        vals.extend_from_slice(&[dir.x, dir.y, dir.z]);
                        for &(k, u, us_k) in &us {
                            let base = 3 + 4 * k;
                            let c = u.cross(dir);
                            for a in 0..3 {
                                if active[base + a] {
                                    vals.push(c[a]);
                                }
                            }
                            if active[base + 3] {
                                vals.push(dir.dot(us_k));
                            }
                        }
                    }
                    // Jᵀr, and JᵀWJ on one triangle (each unordered pair of
                    // entries once, mirrored after the reduction).
                    for (r, &(dir, w)) in rows.iter().enumerate().take(nrows) {
                        let wr = w * dir.dot(d);
                        for (x, &a) in idx.iter().enumerate() {
                            jtr[a] += wr * val[r][x];
                        }
                    }
                    let (w0, w1) = (rows[0].1, rows[1].1);
                    for x in 0..idx.len() {
                        let row = &mut jtj[idx[x] * n..(idx[x] + 1) * n];
                        if nrows == 3 {
                            let (a0, a1, a2) = (w0 * val[0][x], w1 * val[1][x], w1 * val[2][x]);
                            for y in x..idx.len() {
                                row[idx[y]] += a0 * val[0][y] + a1 * val[1][y] + a2 * val[2][y];
                            }
                        } else {
                            let a0 = w0 * val[0][x];
                            for y in x..idx.len() {
                                row[idx[y]] += a0 * val[0][y];
                            }
                        }
                    }
                    (jtj, jtr)
                },
            )
            .reduce(
                || (vec![0.0; n * n], vec![0.0; n]),
                |(mut a, mut b), (c, d)| {
                    a.iter_mut().zip(&c).for_each(|(x, y)| *x += y);
                    b.iter_mut().zip(&d).for_each(|(x, y)| *x += y);
                    (a, b)
                },
            );
        // Each off-diagonal pair was added to one of its two slots.
        for i in 0..n {
            for j in i + 1..n {
                let v = jtj[i * n + j] + jtj[j * n + i];
                jtj[i * n + j] = v;
                jtj[j * n + i] = v;
            }
        }
        // Priors: residual log Q_k + R_parentᵀ δω_k, and σ_k + δσ_k.
        for k in 1..self.heads.len() {
            let base = 3 + 4 * k;
            if active[base] {
                let lam = self.options.prior_rotation;
                let rp = self.parents[k].map_or(DMat3::IDENTITY, |p| fk.rot[p]);
                let g = rp * pose.rotations[k].normalize().to_scaled_axis() * lam;
                for a in 0..3 {
                    jtj[(base + a) * n + base + a] += lam;
                    jtr[base + a] += g[a];
                }
            }
            if active[base + 3] {
                let lam = self.options.prior_scale;
                jtj[(base + 3) * n + base + 3] += lam;
                jtr[base + 3] += lam * pose.log_scales[k];
            }
        }
        (jtj, jtr)
    }

    /// The pose after the increment `step` (see the module docs).
    fn apply_step(&self, pose: &ArticulatedPose, fk: &Fk, step: &[f64]) -> ArticulatedPose {
        let mut out = pose.clone();
        out.translation += DVec3::new(step[0], step[1], step[2]);
        for k in 0..self.heads.len() {
            let base = 3 + 4 * k;
            let w = DVec3::new(step[base], step[base + 1], step[base + 2]);
            if w != DVec3::ZERO {
                let rp = self.parents[k].map_or(DMat3::IDENTITY, |p| fk.rot[p]);
                out.rotations[k] =
                    (DQuat::from_scaled_axis(rp.transpose() * w) * pose.rotations[k]).normalize();
            }
            out.log_scales[k] += step[base + 3];
        }
        out
    }
}

/// Solves `(JᵀJ + μ diag(JᵀJ) + ε I) δ = −Jᵀr` over the active unknowns
/// (Cholesky); inactive unknowns get 0. `None` if not positive definite.
fn solve_damped(jtj: &[f64], jtr: &[f64], active: &[bool], mu: f64) -> Option<Vec<f64>> {
    let n = jtr.len();
    let map: Vec<usize> = (0..n).filter(|&a| active[a]).collect();
    let m = map.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
    let mut b = nalgebra::DVector::<f64>::zeros(m);
    for (x, &i) in map.iter().enumerate() {
        for (y, &j) in map.iter().enumerate() {
            a[(x, y)] = jtj[i * n + j];
        }
        a[(x, x)] += mu * jtj[i * n + i] + 1e-12;
        b[x] = -jtr[i];
    }
    let chol = nalgebra::linalg::Cholesky::new(a)?;
    let d = chol.solve(&b);
    let mut out = vec![0.0; n];
    for (x, &i) in map.iter().enumerate() {
        out[i] = d[x];
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::rig::RigFile;

    /// A two-bone chain along +Y (root 0 → 1 m, child 1 → 2 m) and an
    /// elliptic tube of vertices around it (not rotationally symmetric, so
    /// twists are observable), weighted to the nearer bone with a blend in
    /// between.
    fn chain() -> (ArticulatedIcp, Vec<Vec3>) {
        let text = r#"{
          "root": {"head": {"strategy": "VERTEX", "vertex_index": 0},
                   "tail": {"strategy": "VERTEX", "vertex_index": 1}, "parent": "", "roll": 0.0},
          "tip":  {"head": {"strategy": "VERTEX", "vertex_index": 1},
                   "tail": {"strategy": "VERTEX", "vertex_index": 2}, "parent": "root", "roll": 0.0}
        }"#;
        let rig = RigFile::parse(text, "chain").unwrap();
        let heads = [DVec3::ZERO, DVec3::Y];
        let tails = [DVec3::Y, DVec3::Y * 2.0];
        let sk = Skeleton::from_joints(&rig, &heads, &tails).unwrap();
        let mut positions = Vec::new();
        let mut lists = Vec::new();
        for i in 0..=200 {
            let y = i as f32 * 0.01;
            for a in 0..8 {
                let angle = a as f32 * std::f32::consts::FRAC_PI_4;
                let (x, z) = (0.15 * angle.cos(), 0.06 * angle.sin());
                positions.push(Vec3::new(x, y, z));
                let w = ((y - 0.9) / 0.2).clamp(0.0, 1.0) as f64;
                let mut l = Vec::new();
                if w < 1.0 {
                    l.push((0u32, 1.0 - w));
                }
                if w > 0.0 {
                    l.push((1u32, w));
                }
                lists.push(l);
            }
        }
        let normals: Vec<Vec3> = positions
            .iter()
            .map(|p| Vec3::new(p.x / 0.0225, 0.0, p.z / 0.0036).normalize())
            .collect();
        let weights = SkinWeights::from_lists(lists, 2).unwrap();
        let model = ArticulatedIcp::new(
            &positions,
            &normals,
            &sk,
            &weights,
            ArticulatedOptions {
                stages: vec![ArticulatedStage {
                    free_bones: None,
                    scales: false,
                    iterations: 60,
                    max_distance_m: 0.3,
                    vertex_stride: 1,
                }],
                tolerance: 1e-9,
                scale_mode: BoneScale::Uniform,
                ..Default::default()
            },
        )
        .unwrap();
        (model, positions)
    }

    /// A three-bone chain along +Y (0 → 0.7 → 1.4 → 2 m) around the same
    /// elliptic tube, blended ±0.1 m about each joint, with `mode` scales.
    fn chain3(mode: BoneScale) -> ArticulatedIcp {
        let text = r#"{
          "a": {"head": {"strategy": "VERTEX", "vertex_index": 0},
                "tail": {"strategy": "VERTEX", "vertex_index": 1}, "parent": "", "roll": 0.0},
          "b": {"head": {"strategy": "VERTEX", "vertex_index": 1},
                "tail": {"strategy": "VERTEX", "vertex_index": 2}, "parent": "a", "roll": 0.0},
          "c": {"head": {"strategy": "VERTEX", "vertex_index": 2},
                "tail": {"strategy": "VERTEX", "vertex_index": 3}, "parent": "b", "roll": 0.0}
        }"#;
        let rig = RigFile::parse(text, "chain3").unwrap();
        let joints = [0.0, 0.7, 1.4, 2.0];
        let heads: Vec<DVec3> = joints[..3].iter().map(|&y| DVec3::Y * y).collect();
        let tails: Vec<DVec3> = joints[1..].iter().map(|&y| DVec3::Y * y).collect();
        let sk = Skeleton::from_joints(&rig, &heads, &tails).unwrap();
        let mut positions = Vec::new();
        let mut lists = Vec::new();
        for i in 0..=200 {
            let y = i as f64 * 0.01;
            for a in 0..8 {
                let angle = a as f64 * std::f64::consts::FRAC_PI_4;
                positions.push(Vec3::new(
                    (0.15 * angle.cos()) as f32,
                    y as f32,
                    (0.06 * angle.sin()) as f32,
                ));
                // Partition of unity from two ramps at 0.7 and 1.4 m.
                let r1 = ((y - 0.6) / 0.2).clamp(0.0, 1.0);
                let r2 = ((y - 1.3) / 0.2).clamp(0.0, 1.0);
                let w = [1.0 - r1, r1 - r2, r2];
                lists.push(
                    (0..3u32)
                        .filter(|&b| w[b as usize] > 0.0)
                        .map(|b| (b, w[b as usize]))
                        .collect(),
                );
            }
        }
        let normals: Vec<Vec3> = positions
            .iter()
            .map(|p| Vec3::new(p.x / 0.0225, 0.0, p.z / 0.0036).normalize())
            .collect();
        let weights = SkinWeights::from_lists(lists, 3).unwrap();
        ArticulatedIcp::new(
            &positions,
            &normals,
            &sk,
            &weights,
            ArticulatedOptions {
                stages: vec![ArticulatedStage {
                    free_bones: None,
                    scales: true,
                    iterations: 10,
                    max_distance_m: 0.3,
                    vertex_stride: 1,
                }],
                scale_mode: mode,
                point_to_point_weight: 0.0,
                prior_rotation: 0.0,
                prior_scale: 0.0,
                ..Default::default()
            },
        )
        .unwrap()
    }

    #[test]
    fn analytic_jacobian_matches_finite_differences_for_both_scale_modes() {
        for mode in [
            BoneScale::Uniform,
            BoneScale::Length,
            BoneScale::LengthOf(vec!["b".into()]),
            BoneScale::LengthOf(vec!["c".into()]),
        ] {
            let m = chain3(mode.clone());
            let mut pose = ArticulatedPose::rest(3);
            pose.translation = DVec3::new(0.1, -0.2, 0.05);
            pose.rotations[0] = DQuat::from_scaled_axis(DVec3::new(0.1, 0.3, -0.2));
            pose.rotations[1] = DQuat::from_scaled_axis(DVec3::new(0.4, -0.1, 0.2));
            pose.rotations[2] = DQuat::from_scaled_axis(DVec3::new(-0.2, 0.3, 0.1));
            pose.log_scales = vec![0.1, -0.05, 0.15];
            let fk = m.forward_kinematics(&pose);
            let (posed, _) = m.skin(&fk);
            let active = vec![true; m.unknowns()];
            let n = m.unknowns();
            // Vertices blended a/b (y = 0.65), b/c (y = 1.38), on c alone
            // (y = 1.8): every unknown moves at least one of them.
            for v in [8 * 65 + 3, 8 * 138 + 1, 8 * 180 + 6] {
                let pair = Pair {
                    vertex: v,
                    target: posed[v] + DVec3::new(0.01, 0.02, -0.03),
                    normal: DVec3::new(0.3, 0.4, 0.866).normalize(),
                    weight: 1.0,
                };
                let (jtj, jtr) = m.normal_equations(&pose, &fk, &posed, &[pair], &active);
                let r0 = pair.normal.dot(posed[v] - pair.target);
                let h = 1e-6;
                for a in 0..n {
                    let mut step = vec![0.0; n];
                    step[a] = h;
                    let p1 = m.apply_step(&pose, &fk, &step);
                    let r1 = pair
                        .normal
                        .dot(m.skin(&m.forward_kinematics(&p1)).0[v] - pair.target);
                    let numeric = (r1 - r0) / h;
                    let analytic = jtr[a] / r0;
                    assert!(
                        (numeric - analytic).abs() < 1e-4,
                        "{mode:?}, vertex {v}, unknown {a}: numeric {numeric}, analytic {analytic}"
                    );
                    assert!((jtj[a * n + a] - analytic * analytic).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn a_length_scale_stretches_along_the_bone_and_shifts_the_child() {
        let m = chain3(BoneScale::Length);
        let mut pose = ArticulatedPose::rest(3);
        pose.log_scales[1] = 0.2f64.ln_1p(); // bone b 20 % longer
        let got = m.posed_vertices(&pose).unwrap();
        let rest = m.posed_vertices(&ArticulatedPose::rest(3)).unwrap();
        // On b alone (y = 1.0, 0.3 m above b's head at 0.7): y → 0.7 + 1.2 · 0.3,
        // girth unchanged; on c alone (y = 1.8): shifted by 0.2 · 0.7 m.
        for a in 0..8 {
            let (vb, vc) = (8 * 100 + a, 8 * 180 + a);
            let db = got[vb] - rest[vb];
            let dc = got[vc] - rest[vc];
            assert!((db - Vec3::Y * 0.06).length() < 1e-5, "b: {db}");
            assert!((dc - Vec3::Y * 0.14).length() < 1e-5, "c: {dc}");
        }
        // The root's scale stays uniform: the whole chain grows about its head.
        let mut pose = ArticulatedPose::rest(3);
        pose.log_scales[0] = 0.1f64.ln_1p();
        let got = m.posed_vertices(&pose).unwrap();
        for (g, r) in got.iter().zip(&rest) {
            assert!((*g - *r * 1.1).length() < 1e-5, "{g} vs {r}");
        }
    }

    #[test]
    fn rest_pose_reproduces_the_rest_vertices() {
        let (model, positions) = chain();
        let got = model.posed_vertices(&ArticulatedPose::rest(2)).unwrap();
        for (a, b) in got.iter().zip(&positions) {
            assert!((*a - *b).length() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        let (model, _) = chain();
        let mut pose = ArticulatedPose::rest(2);
        pose.translation = DVec3::new(0.1, -0.2, 0.05);
        pose.rotations[0] = DQuat::from_scaled_axis(DVec3::new(0.1, 0.3, -0.2));
        pose.rotations[1] = DQuat::from_scaled_axis(DVec3::new(0.4, -0.1, 0.2));
        pose.log_scales = vec![0.1, -0.05];
        let fk = model.forward_kinematics(&pose);
        let (posed, _) = model.skin(&fk);
        let active = vec![true; model.unknowns()];
        // One point-to-plane pair on a blended vertex; no point-to-point, no prior.
        let mut m = model.clone();
        m.options.point_to_point_weight = 0.0;
        m.options.prior_rotation = 0.0;
        m.options.prior_scale = 0.0;
        let v = 8 * 100 + 3; // y = 1.0, blended 50/50
        let pair = Pair {
            vertex: v,
            target: posed[v] + DVec3::new(0.01, 0.02, -0.03),
            normal: DVec3::new(0.3, 0.4, 0.866).normalize(),
            weight: 1.0,
        };
        let (jtj, jtr) = m.normal_equations(&pose, &fk, &posed, &[pair], &active);
        let n = m.unknowns();
        let r0 = pair.normal.dot(posed[v] - pair.target);
        let h = 1e-6;
        for a in 0..n {
            let mut step = vec![0.0; n];
            step[a] = h;
            let p1 = m.apply_step(&pose, &fk, &step);
            let fk1 = m.forward_kinematics(&p1);
            let r1 = pair.normal.dot(m.skin(&fk1).0[v] - pair.target);
            let numeric = (r1 - r0) / h;
            // Jᵀr = J r0 for one row.
            let analytic = jtr[a] / r0;
            assert!(
                (numeric - analytic).abs() < 1e-4,
                "unknown {a}: numeric {numeric}, analytic {analytic}"
            );
            assert!((jtj[a * n + a] - analytic * analytic).abs() < 1e-9);
        }
    }

    #[test]
    fn a_bent_and_moved_chain_is_recovered_up_to_sliding_along_the_tube() {
        let (model, positions) = chain();
        let mut truth = ArticulatedPose::rest(2);
        truth.translation = DVec3::new(0.05, 0.02, -0.04);
        truth.rotations[0] = DQuat::from_scaled_axis(DVec3::new(0.1, 0.0, 0.15));
        truth.rotations[1] = DQuat::from_scaled_axis(DVec3::new(0.35, 0.0, 0.0));
        let target_pos = model.posed_vertices(&truth).unwrap();
        let fk = model.forward_kinematics(&truth);
        let (_, tn) = model.skin(&fk);
        let mut target = PointCloud::from_positions(target_pos.clone());
        target.normals = Some(tn.iter().map(|n| n.as_vec3()).collect());
        let mut start = ArticulatedPose::rest(2);
        start.translation = DVec3::new(0.05, 0.02, -0.04);
        let fit = model.align(&target, Some(&start)).unwrap();
        let worst = fit
            .vertices
            .iter()
            .zip(&target_pos)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        let moved = positions
            .iter()
            .zip(&target_pos)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0f32, f32::max);
        assert!(moved > 0.2, "the test pose moves vertices by {moved} m");
        let mean = fit
            .vertices
            .iter()
            .zip(&target_pos)
            .map(|(a, b)| (*a - *b).length())
            .sum::<f32>()
            / target_pos.len() as f32;
        eprintln!("chain: moved {moved} m, recovered to mean {mean} m, worst {worst} m");
        // The target is the vertex set itself (rings 1 cm apart): closest
        // points can settle a ring or two off along the tube (ICP aliasing),
        // measured 1.9 cm mean, 2.0 cm worst (a near-uniform shift along
        // the open tube); the surface itself is matched.
        assert!(worst < 0.025, "worst vertex error {worst} m");
        assert!(mean < 0.025, "mean vertex error {mean} m");
        let last = fit.iterations.last().map_or(1.0, |it| it.mean_distance_m);
        assert!(last < 3e-3, "mean distance to the target {last} m");
    }

    #[test]
    fn bad_inputs_name_the_field() {
        let (model, positions) = chain();
        let cloud = PointCloud::from_positions(positions.clone());
        let e = model.align(&cloud, None).unwrap_err().to_string();
        assert!(e.contains("target.normals"), "{e}");
        let e = model
            .align(&cloud, Some(&ArticulatedPose::rest(3)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("target.normals"), "{e}");
        let mut with_normals = cloud.clone();
        with_normals.normals = Some(vec![Vec3::Y; positions.len()]);
        let e = model
            .align(&with_normals, Some(&ArticulatedPose::rest(3)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("expected 2, found 3"), "{e}");
        let mut opts = ArticulatedOptions::default();
        opts.stages[0].free_bones = Some(vec!["NoSuchBone".into()]);
        let mut m = model.clone();
        m.options = opts;
        let e = m.check_options().unwrap_err().to_string();
        assert!(
            e.contains("stages[0].free_bones") && e.contains("NoSuchBone"),
            "{e}"
        );
        let e = model
            .with_options(ArticulatedOptions {
                scale_mode: BoneScale::LengthOf(vec!["tip".into(), "Femur".into()]),
                ..model.options().clone()
            })
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("scale_mode") && e.contains("Femur"), "{e}");
    }
}
