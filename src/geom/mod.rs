//! Geometry: point clouds, triangle meshes, rigid transforms, bounding boxes,
//! a kd-tree over kiddo and closed-form rigid alignment ([`align`]).
//!
//! Positions are `glam::Vec3` in metres (f32: enough for a 3 m booth at
//! sub-micrometre resolution, and SIMD-friendly for per-point loops). Rigid
//! transforms are kept in f64 (calibration matrices are validated to 1e-6)
//! and applied to f32 points. Conversions to and from nalgebra live in
//! [`convert`] only.

mod aabb;
pub mod align;
mod cloud;
pub mod convert;
mod kdtree;
mod mesh;
mod transform;

pub use aabb::Aabb;
pub use cloud::PointCloud;
pub use kdtree::{KdTree, Neighbour};
pub use mesh::TriMesh;
pub use transform::{RIGID_TOLERANCE, RigidTransform, orthonormality_error};

/// Errors of the geometry types: inconsistent attribute lengths, bad indices,
/// matrices that are not rigid transforms.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GeomError {
    /// An optional per-point attribute does not have one entry per point.
    #[error("{attribute} has {got} entries but there are {expected} points")]
    AttributeLength {
        /// `normals`, `colors` or `camera_ids`.
        attribute: &'static str,
        /// Entries present.
        got: usize,
        /// Points present.
        expected: usize,
    },
    /// A triangle references a vertex that does not exist.
    #[error(
        "triangle {triangle} references vertex {index}, but the mesh has {vertex_count} vertices"
    )]
    IndexOutOfRange {
        /// Triangle index.
        triangle: usize,
        /// Offending vertex index.
        index: u32,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{count} non-finite coordinates (first at point {first})")]
    NonFinite {
        /// How many non-finite values.
        count: usize,
        /// Index of the first point with one.
        first: usize,
    },
    /// A 4x4 matrix is not a rigid transform.
    #[error("not a rigid transform: {reason}")]
    NotRigid {
        /// What is wrong (orthonormality error, determinant, last row).
        reason: String,
    },
}

impl crate::error::Classify for GeomError {
    fn class(&self) -> crate::ErrorClass {
        crate::ErrorClass::BadInput
    }
}

/// Counts non-finite coordinates; returns `(count, first_index)` if any.
pub(crate) fn non_finite(points: &[glam::Vec3]) -> Option<(usize, usize)> {
    let mut count = 0;
    let mut first = usize::MAX;
    for (i, p) in points.iter().enumerate() {
        if !p.is_finite() {
            count += 1;
            first = first.min(i);
        }
    }
    (count > 0).then_some((count, first))
}
