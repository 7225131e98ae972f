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
//!
//! The pieces, one idea per file:
//! - `options`: the coarse-to-fine schedule ([`ArticulatedStage`]), the
//!   energy's weights and priors, how bone scales act ([`BoneScale`]) and
//!   the cmu_mb bone lists of the defaults;
//! - `model`: [`ArticulatedIcp::new`], the rest skeleton and skin turned
//!   into chains, axes and axial offsets, and the options checked;
//! - `kinematics`: forward kinematics of a pose, linear-blend skinning, the
//!   pose as a skeleton [`Pose`](crate::body::skeleton::Pose) and the start pose;
//! - `align`: [`ArticulatedIcp::align`], the outer loop (correspondences
//!   both ways, pruning, Levenberg-Marquardt steps, stage schedule);
//! - `gauss_newton`: the energy, its analytic Jacobians as dense normal
//!   equations, the damped solve and the update on the manifold.

mod align;
mod gauss_newton;
mod kinematics;
mod model;
mod options;

pub use options::{
    ArticulatedOptions, ArticulatedStage, BoneScale, CMU_MB_LENGTH_BONES, CMU_MB_MAJOR_BONES,
};

use crate::body::weights::SkinWeights;
use crate::error::{Classify, ErrorClass};
use glam::{DMat3, DQuat, DVec3, Vec3};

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

#[cfg(test)]
mod tests;
