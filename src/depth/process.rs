//! One camera's depth image → world points ready for registration
//! (DESIGN.md §5, "Depth to points").
//!
//! [`process_view`] chains, in this order: back-projection with the camera's
//! range ([`super::backproject()`]) → flying-pixel removal
//! ([`super::filters::remove_flying_pixels`]) → optional silhouette trim
//! ([`super::filters::near_silhouette`]) → grid normals
//! ([`super::normals::estimate_grid_normals_within`]) → world frame
//! (`camera_to_world`) → floor search ([`super::floor::find_floor`], on the
//! whole view: inside the volume a high camera sees too little floor) →
//! booth-volume crop ([`super::filters::crop_to_volume`]) → removal of the
//! floor band ([`super::floor::remove_plane_band`]) → voxel downsampling
//! ([`super::voxel::VoxelGrid`]). [`ProcessStats`] counts every pixel: each
//! one is either kept or removed by exactly one step
//! ([`ProcessStats::accounted`]).

use super::filters::{
    DEFAULT_MAX_RELATIVE_JUMP, crop_to_volume, near_silhouette, remove_flying_pixels_with,
    retain_view,
};
use super::floor::{FloorFit, FloorOptions, find_floor, remove_plane_band};
use super::normals::{DEFAULT_NORMAL_REACH_PX, estimate_grid_normals_within};
use super::voxel::VoxelGrid;
use super::{DepthError, backproject};
use crate::calib::{BoothVolume, Camera, Floor};
use crate::geom::PointCloud;
use crate::io::depth_png::DepthImage;

/// Settings of [`process_view`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessOptions {
    /// Flying-pixel threshold, a fraction of the pixel's depth (default
    /// [`DEFAULT_MAX_RELATIVE_JUMP`] = 0.03).
    pub max_relative_jump: f64,
    /// Voxel side (m, default 0.005); `0` keeps every point.
    pub voxel_size: f64,
    /// Remove the floor (default true).
    pub floor: bool,
    /// Drop points outside the booth volume (default true).
    pub crop_to_volume: bool,
    /// Seed of the floor RANSAC (default 0).
    pub seed: u64,
    /// Drop points within this many pixels of their silhouette in their
    /// own image ([`super::filters::near_silhouette`]; default 0: none).
    pub silhouette_trim_px: u32,
    /// How far (pixels) the grid normals look along a row or column for a
    /// neighbour across holes ([`super::normals::estimate_grid_normals_within`],
    /// whose depth test uses `max_relative_jump`); default
    /// [`DEFAULT_NORMAL_REACH_PX`] = 1, the 4-neighbours only: 2-3 px made
    /// the merge worse (docs/registration.md).
    pub normal_reach_px: u32,
    /// A pixel is a flying pixel when at least this many of its 4-neighbours
    /// (or all of them, where fewer have a point) jump by more than
    /// `max_relative_jump` ([`super::filters::remove_flying_pixels_with`]);
    /// default 1: any jump.
    pub flying_min_jumps: u32,
}

impl Default for ProcessOptions {
    fn default() -> Self {
        ProcessOptions {
            max_relative_jump: DEFAULT_MAX_RELATIVE_JUMP,
            voxel_size: 0.005,
            floor: true,
            crop_to_volume: true,
            seed: 0,
            silhouette_trim_px: 0,
            normal_reach_px: DEFAULT_NORMAL_REACH_PX,
            flying_min_jumps: 1,
        }
    }
}

/// What each step of [`process_view`] removed (counts of pixels / points).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ProcessStats {
    /// Pixels of the image.
    pub pixels: usize,
    /// Pixels with no measurement (stored 0).
    pub zero: usize,
    /// Pixels outside the camera's depth range.
    pub out_of_range: usize,
    /// Pixels whose undistortion did not converge.
    pub undistort_failed: usize,
    /// Flying pixels.
    pub flying: usize,
    /// Points near their silhouette (`silhouette_trim_px`).
    pub silhouette: usize,
    /// Points without a grid normal.
    pub no_normal: usize,
    /// Points outside the booth volume.
    pub outside_volume: usize,
    /// Floor points.
    pub floor: usize,
    /// Points left before voxel downsampling.
    pub before_voxel: usize,
    /// Points after voxel downsampling (the output).
    pub kept: usize,
}

impl ProcessStats {
    /// Whether every pixel is accounted for: `pixels` = the sum of the
    /// removal counts + `before_voxel`.
    pub fn accounted(&self) -> bool {
        self.pixels
            == self.zero
                + self.out_of_range
                + self.undistort_failed
                + self.flying
                + self.silhouette
                + self.no_normal
                + self.outside_volume
                + self.floor
                + self.before_voxel
    }
}

/// One processed view.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessedView {
    /// The camera id.
    pub camera: u16,
    /// World-frame points (m) with unit normals and camera ids.
    pub points_world: PointCloud,
    /// The floor found, if floor removal ran and found one.
    pub floor: Option<FloorFit>,
    /// The counts of each step.
    pub stats: ProcessStats,
}

/// Processes one depth image (module docs). `volume` and `floor` are the
/// rig's (`Rig::volume`, `Rig::floor`). Fails as [`backproject()`] does, if the
/// camera's extrinsics are not rigid, or if `max_relative_jump` is not a
/// non-negative number or `voxel_size` is negative or not finite.
pub fn process_view(
    image: &DepthImage,
    camera: &Camera,
    volume: &BoothVolume,
    floor: &Floor,
    options: &ProcessOptions,
) -> Result<ProcessedView, DepthError> {
    let bad = |field, value, expected| DepthError::BadParameter {
        camera: camera.id,
        field,
        value,
        expected,
    };
    if options.max_relative_jump.is_nan() || options.max_relative_jump < 0.0 {
        return Err(bad(
            "max_relative_jump",
            options.max_relative_jump,
            "a non-negative fraction of the depth",
        ));
    }
    let grid = if options.voxel_size == 0.0 {
        None
    } else {
        Some(VoxelGrid::new(options.voxel_size).ok_or_else(|| {
            bad(
                "voxel_size",
                options.voxel_size,
                "a positive finite size in metres, or 0 for none",
            )
        })?)
    };
    let mut view = backproject(image, camera)?;
    let mut stats = ProcessStats {
        pixels: image.data.len(),
        zero: view.skipped_zero,
        out_of_range: view.skipped_range,
        undistort_failed: view.skipped_undistort,
        ..Default::default()
    };
    stats.flying = remove_flying_pixels_with(
        &mut view,
        options.max_relative_jump,
        options.flying_min_jumps,
    );
    if options.silhouette_trim_px > 0 {
        let edge = near_silhouette(&view, options.silhouette_trim_px, options.max_relative_jump);
        let keep: Vec<bool> = edge.iter().map(|e| !e).collect();
        stats.silhouette = retain_view(&mut view, &keep);
    }
    stats.no_normal = estimate_grid_normals_within(
        &mut view,
        options.normal_reach_px,
        options.max_relative_jump,
    );
    let mut cloud = view.to_world_for(camera)?;
    // The floor is searched before the volume crop: a high camera sees
    // little floor inside the booth volume (a strip behind the customer,
    // mostly hidden), where feet and shins can outvote it; the whole view
    // holds metres of floor.
    let floor_fit = if options.floor {
        let floor_options = FloorOptions {
            seed: options.seed,
            ..Default::default()
        };
        find_floor(&cloud, floor, &floor_options)
    } else {
        None
    };
    if options.crop_to_volume {
        stats.outside_volume = crop_to_volume(&mut cloud, volume);
    }
    if let Some(fit) = &floor_fit {
        stats.floor = remove_plane_band(&mut cloud, &fit.plane, floor.tolerance);
    }
    stats.before_voxel = cloud.len();
    if let Some(grid) = grid {
        cloud = grid.downsample(&cloud);
    }
    stats.kept = cloud.len();
    Ok(ProcessedView {
        camera: camera.id,
        points_world: cloud,
        floor: floor_fit,
        stats,
    })
}
