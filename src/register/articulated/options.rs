//! Options of the articulated alignment: the coarse-to-fine stages (which
//! bones are free, whether their scales are, distance gates in metres,
//! vertex strides), the energy's weights (point-to-point next to
//! point-to-plane, the reverse pairs), the priors on rotations (m² per
//! rad²) and log-scales, how a non-root bone's scale acts ([`BoneScale`]),
//! and the cmu_mb bone lists the defaults use.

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

/// Options of [`ArticulatedIcp`](super::ArticulatedIcp).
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
