//! Our own CPU rasterizer for the operator's preview image (no GPU, no
//! system fonts): the fitted body from the front, the side and the back,
//! the scan points on top coloured by their distance to the body.
//!
//! - [`preview`]: [`preview::render_preview`], the three-view image with its
//!   legend, and [`preview::write_preview_png`];
//! - [`raster`]: orthographic views and the z-buffered, flat-shaded
//!   triangle rasterizer;
//! - [`distance`]: point-to-surface distance (kd-tree over the vertices plus
//!   an exact local triangle check) and its brute-force oracle;
//! - [`ramp`]: the distance colour ramp (0 → 20 mm);
//! - [`font`]: a tiny 5×7 bitmap font of our own (digits, capitals, `mm`,
//!   a few symbols) for the labels.
//!
//! Frames and units: meshes and points in the world frame (m, +Y up);
//! images in pixels, origin top-left, y down.

pub mod distance;
pub mod font;
pub mod preview;
pub mod ramp;
pub mod raster;

pub use preview::{PreviewOptions, render_preview, write_preview_png};

use crate::error::{Classify, ErrorClass, classify_io};
use crate::geom::TriMesh;

/// Errors of the renderer.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The mesh cannot be drawn.
    #[error("preview mesh: {field}: {reason}")]
    BadMesh {
        /// The field at fault (`triangles`, `positions[12]`…).
        field: String,
        /// What was expected.
        reason: String,
    },
    /// A scan point is not finite.
    #[error("preview scan: positions[{index}]: expected finite coordinates, found {value:?}")]
    BadScanPoint {
        /// Index of the point in the scan.
        index: usize,
        /// Its coordinates.
        value: [f32; 3],
    },
    /// An option is out of range.
    #[error("preview options: {field}: {reason}")]
    BadOptions {
        /// The option (`width`, `max_distance_m`…).
        field: &'static str,
        /// What was expected.
        reason: String,
    },
    /// PNG encoding failed.
    #[error("encoding preview PNG {file}: {source}")]
    Encode {
        /// The file.
        file: String,
        /// The encoder's error.
        #[source]
        source: image::ImageError,
    },
    /// Writing the file failed.
    #[error("writing preview PNG {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl Classify for RenderError {
    fn class(&self) -> ErrorClass {
        match self {
            RenderError::BadMesh { .. }
            | RenderError::BadScanPoint { .. }
            | RenderError::BadOptions { .. } => ErrorClass::BadInput,
            RenderError::Encode { .. } => ErrorClass::Runtime,
            RenderError::Io { source, .. } => classify_io(source),
        }
    }
}

/// The check every renderer makes of its mesh: it validates
/// ([`TriMesh::validate`]) and has at least one triangle.
pub(crate) fn check_mesh(mesh: &TriMesh) -> Result<(), RenderError> {
    mesh.validate().map_err(|e| RenderError::BadMesh {
        field: "mesh".into(),
        reason: e.to_string(),
    })?;
    if mesh.triangles.is_empty() {
        return Err(RenderError::BadMesh {
            field: "triangles".into(),
            reason: "expected at least one triangle".into(),
        });
    }
    Ok(())
}
