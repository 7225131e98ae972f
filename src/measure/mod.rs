//! Body measurements on meshes of the template's topology (version 1:
//! waist and hip girths for the population check; `docs/measurements.md`).
//!
//! - [`slice`]: plane slices of a triangle mesh into polylines, the loop
//!   around a point, and the convex-hull ("tape measure") perimeter.
//! - [`girth`]: the waist (omphalion) and buttock girths of a rest-pose
//!   body, after ANSUR II's "Waist Circumference (Omphalion)" and "Buttock
//!   Circumference".
//!
//! - [`accuracy`]: measurements compared with a reference's (the ground
//!   truth, another pose) against ISO 20685-1's maximum allowable errors.
//!
//! Units: metres; positions in the mesh's own frame (+Y up for girths).

pub mod accuracy;
pub mod body;
mod body_mesh;
pub mod girth;
pub mod landmarks;
pub mod length;
pub mod slice;

pub use body::{Kind, Measurement, Measurements, measure_body};

/// Errors of the measurements: a degenerate plane, a mesh with bad
/// indices, a slice that finds no body where the definition needs one.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MeasureError {
    /// A plane with a non-finite point or normal, or a zero normal.
    #[error(
        "slice plane: point {point:?}, normal {normal:?}: expected finite values and a non-zero normal"
    )]
    BadPlane {
        /// The point given.
        point: [f64; 3],
        /// The normal given.
        normal: [f64; 3],
    },
    /// A triangle references a vertex that does not exist.
    #[error(
        "mesh: triangle {triangle} references vertex {index}, but the mesh has {vertex_count} vertices"
    )]
    BadMesh {
        /// Triangle index.
        triangle: usize,
        /// Offending vertex index.
        index: u32,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// The positions do not fit the template (count), or a landmark group
    /// is missing.
    #[error("{what}: {message}")]
    Template {
        /// The measurement or landmark.
        what: &'static str,
        /// What was wrong and what was expected.
        message: String,
    },
    /// The plane of a measurement does not cut the body.
    #[error("{what}: the plane at y = {height:.4} m does not cut the body (no closed loop)")]
    NoLoop {
        /// The measurement.
        what: &'static str,
        /// Height of the horizontal plane (m).
        height: f64,
    },
}

impl crate::error::Classify for MeasureError {
    fn class(&self) -> crate::ErrorClass {
        // Every case is caused by the mesh or plane the caller passed.
        crate::ErrorClass::BadInput
    }
}
