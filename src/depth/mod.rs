//! Depth processing (DESIGN.md §5, "Depth to points"): from a stored depth
//! image to points.
//!
//! - [`mod@backproject`] turns a depth image into camera-frame points with their
//!   pixel index (pinhole model, Brown-Conrady distortion inverted), as
//!   Open3D's `PointCloud.create_from_depth_image` does.
//!
//! - [`filters`]: flying pixels (on the grid), booth-volume crop (world).
//! - [`normals`]: normals from grid neighbours, facing the camera.
//! - [`floor`]: seeded RANSAC floor plane near `y = floor.height`, removed.
//! - [`voxel`]: voxel downsampling, deterministic order.
//! - [`process`]: [`process_view`] chains them all with counts per step.

pub mod backproject;
pub mod filters;
pub mod floor;
pub mod normals;
pub mod process;
pub mod voxel;

pub use backproject::{
    BackprojectOptions, BackprojectedView, UNDISTORT_MAX_ITERATIONS, UNDISTORT_TOLERANCE,
    backproject, backproject_with, distort_normalized, undistort_normalized,
};
pub use filters::{
    DEFAULT_MAX_RELATIVE_JUMP, crop_to_volume, near_silhouette, pixel_lookup, remove_flying_pixels,
    remove_flying_pixels_with, retain_cloud, retain_view,
};
pub use floor::{FloorFit, FloorOptions, Plane, find_floor, remove_floor, remove_plane_band};
pub use normals::{DEFAULT_NORMAL_REACH_PX, estimate_grid_normals, estimate_grid_normals_within};
pub use process::{ProcessOptions, ProcessStats, ProcessedView, process_view};
pub use voxel::{VoxelGrid, VoxelKey};

use crate::calib::CalibError;
use crate::error::{Classify, ErrorClass};

/// Errors of depth processing. Every variant names the camera and the field
/// or size that is wrong.
#[derive(Debug, thiserror::Error)]
pub enum DepthError {
    /// The depth image does not have the camera's size (or its data length is
    /// not width × height).
    #[error(
        "depth image is {image_width}x{image_height} px ({samples} samples) but camera {camera} is {camera_width}x{camera_height} px"
    )]
    SizeMismatch {
        /// Camera id.
        camera: u16,
        /// Image width (px).
        image_width: u32,
        /// Image height (px).
        image_height: u32,
        /// Number of samples in the image data.
        samples: usize,
        /// Camera width (px).
        camera_width: u32,
        /// Camera height (px).
        camera_height: u32,
    },
    /// A camera or option value is unusable.
    #[error("camera {camera}: {field} is {value}, expected {expected}")]
    BadParameter {
        /// Camera id.
        camera: u16,
        /// The field: `depth_scale`, `fx`, `fy`, `cx`, `cy`, `distortion.k1`, …,
        /// `depth_min`, `depth_max`.
        field: &'static str,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The camera's `camera_to_world` is not rigid.
    #[error("camera {camera}: {source}")]
    NotRigid {
        /// Camera id.
        camera: u16,
        /// The calibration error.
        #[source]
        source: CalibError,
    },
}

impl Classify for DepthError {
    fn class(&self) -> ErrorClass {
        // Images and calibrations handed in are the user's data.
        ErrorClass::BadInput
    }
}
