//! The error type of the body's rig layer ([`SkeletonError`]): reading and
//! validating rig and skin-weight files, building a skeleton from a mesh,
//! and skinning. Its own file so that the rig file parser and the skeleton
//! built from it share it without depending on each other.

use crate::error::{Classify, ErrorClass, classify_io};

/// Errors of the rig, skeleton, weights and skinning modules.
#[derive(Debug, thiserror::Error)]
pub enum SkeletonError {
    /// A file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// Path.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The JSON is malformed or a field has the wrong type.
    #[error("{file}: at `{path}`: {message}")]
    Json {
        /// Path or source name.
        file: String,
        /// JSON path of the offending value (`LeftArm.head.strategy`).
        path: String,
        /// What serde said.
        message: String,
    },
    /// A field has a bad value.
    #[error("{file}: bone `{bone}`, field `{field}`: {reason}")]
    BadField {
        /// Path or source name.
        file: String,
        /// Bone name (empty for file-level fields).
        bone: String,
        /// Field (`head.cube_name`, `roll`).
        field: String,
        /// What was expected and found.
        reason: String,
    },
    /// A bone names a parent that is not in the rig.
    #[error("{file}: bone `{bone}`, field `parent`: no bone named `{parent}` in the rig")]
    UnknownParent {
        /// Path or source name.
        file: String,
        /// The bone.
        bone: String,
        /// The parent it names.
        parent: String,
    },
    /// The rig has no root or several (bones with `parent: ""`).
    #[error("{file}: expected exactly one root bone (parent \"\"), found {}: {}", roots.len(), roots.join(", "))]
    Roots {
        /// Path or source name.
        file: String,
        /// The root bones found.
        roots: Vec<String>,
    },
    /// Parent links form a cycle.
    #[error("{file}: the parent links of these bones form a cycle (or hang off one): {}", bones.join(", "))]
    Cycle {
        /// Path or source name.
        file: String,
        /// Bones that cannot be reached from the root.
        bones: Vec<String>,
    },
    /// A joint names a mesh group that does not exist (or is empty).
    #[error("{file}: bone `{bone}`, field `{field}`: the mesh has no (non-empty) group `{cube}`")]
    MissingCube {
        /// Rig source.
        file: String,
        /// Bone.
        bone: String,
        /// `head.cube_name` or `tail.cube_name`.
        field: String,
        /// The group name.
        cube: String,
    },
    /// A joint refers to a vertex the mesh does not have.
    #[error(
        "{file}: bone `{bone}`, field `{field}`: vertex {index} out of range (the mesh has {count})"
    )]
    VertexOutOfRange {
        /// Rig source.
        file: String,
        /// Bone.
        bone: String,
        /// Field (`head.vertex_index`, `tail.vertex_indices`, `head.cube_name`).
        field: String,
        /// The index.
        index: u32,
        /// The mesh's vertex count.
        count: usize,
    },
    /// A bone's head and tail coincide, so it has no direction.
    #[error("{file}: bone `{bone}` has length {length:.3e} m: head and tail coincide")]
    ZeroLength {
        /// Rig source.
        file: String,
        /// Bone.
        bone: String,
        /// |tail − head| (m).
        length: f64,
    },
    /// A weight file names a bone the skeleton does not have.
    #[error("{file}: field `weights.{bone}`: no bone of that name in the skeleton")]
    UnknownWeightBone {
        /// Weight file.
        file: String,
        /// Bone name.
        bone: String,
    },
    /// A weight entry is malformed (vertex out of range, weight not finite or
    /// negative, duplicate).
    #[error("{file}: field `weights.{bone}`: {reason}")]
    BadWeight {
        /// Weight file (or `weights` for in-memory lists).
        file: String,
        /// Bone name.
        bone: String,
        /// What is wrong.
        reason: String,
    },
    /// The full → body vertex map is not a bijection onto `0..n`.
    #[error("full-to-body vertex map: {reason}")]
    BadBodyMap {
        /// What is wrong.
        reason: String,
    },
    /// Two inputs that must agree in length do not.
    #[error("{what}: expected {expected}, found {found}")]
    CountMismatch {
        /// What was counted (`pose rotations`, `skinning transforms`).
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Given count.
        found: usize,
    },
}

impl Classify for SkeletonError {
    fn class(&self) -> ErrorClass {
        match self {
            SkeletonError::Io { source, .. } => classify_io(source),
            _ => ErrorClass::BadInput,
        }
    }
}
