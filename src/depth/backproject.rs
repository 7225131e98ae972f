//! Depth image → camera-frame points (DESIGN.md §5, "Depth to points").
//!
//! For pixel `(u, v)` (column, row; pixel centres at integer coordinates)
//! with stored value `d ≠ 0`:
//!
//! ```text
//! z = d / depth_scale                       (m)
//! (x_d, y_d) = ((u − cx)/fx, (v − cy)/fy)   (distorted normalised coordinates)
//! (x_n, y_n) = undistort(x_d, y_d)          (identity without distortion)
//! p_camera = (x_n·z, y_n·z, z)              (OpenCV frame: x right, y down, z forward)
//! ```
//!
//! which without distortion is exactly Open3D's
//! `PointCloud.create_from_depth_image`: `x = (u − cx)·z/fx`,
//! `y = (v − cy)·z/fy`. Pixels with `d = 0` and pixels with `z` outside
//! `[depth_min, depth_max]` ([`BackprojectOptions`]; the camera's range by
//! default) are skipped and counted. Open3D keeps `0 < z < depth_trunc`;
//! [`BackprojectOptions::open3d`] reproduces that.
//!
//! **Distortion** (Brown-Conrady, OpenCV's order and meaning: the model maps
//! ideal normalised coordinates to distorted ones, [`distort_normalized`]) is
//! inverted per pixel by Newton's method on the 2×2 system
//! `distort(x) = x_d`, starting at `x = x_d` (OpenCV's `undistortPoints`
//! starts there too but uses a fixed-point iteration). Newton converges
//! quadratically: for Kinect-class lenses (|k1| ≲ 0.3) the step falls below
//! [`UNDISTORT_TOLERANCE`] (1e-12, i.e. 1 pm at 1 m) within 3-5 iterations.
//! A pixel whose iteration has not converged after
//! [`UNDISTORT_MAX_ITERATIONS`] (a lens model that folds over, far outside
//! its calibrated field) is skipped and counted in
//! [`BackprojectedView::skipped_undistort`].

use super::DepthError;
use crate::calib::{Camera, Distortion};
use crate::geom::{PointCloud, RigidTransform};
use crate::io::depth_png::DepthImage;
use glam::{DVec3, Vec3};

/// Largest number of Newton iterations of [`undistort_normalized`].
pub const UNDISTORT_MAX_ITERATIONS: usize = 10;
/// Newton stops when its step is below this (normalised image units).
pub const UNDISTORT_TOLERANCE: f64 = 1e-12;

/// Which depths are kept (m). `None` takes the camera's `depth_min` /
/// `depth_max`. Both bounds are inclusive.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BackprojectOptions {
    /// Smallest depth kept (m); `None` = the camera's `depth_min`.
    pub depth_min: Option<f64>,
    /// Largest depth kept (m); `None` = the camera's `depth_max`.
    pub depth_max: Option<f64>,
}

impl BackprojectOptions {
    /// Open3D's `create_from_depth_image` range: every `z > 0` below
    /// `depth_trunc` (m, exclusive; Open3D's default is 3.0).
    pub fn open3d(depth_trunc: f64) -> Self {
        BackprojectOptions {
            depth_min: Some(0.0),
            depth_max: Some(depth_trunc.next_down()),
        }
    }

    /// Keeps depths in `[depth_min, depth_max]` (m).
    pub fn with_range(depth_min: f64, depth_max: f64) -> Self {
        BackprojectOptions {
            depth_min: Some(depth_min),
            depth_max: Some(depth_max),
        }
    }
}

/// The points of one depth image in the camera frame, with the pixel each
/// came from.
#[derive(Debug, Clone, PartialEq)]
pub struct BackprojectedView {
    /// The camera id.
    pub camera: u16,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Points in the camera frame (m, OpenCV axes), row-major pixel order;
    /// `camera_ids` is set to the camera id for every point.
    pub points_camera: PointCloud,
    /// Per point, its pixel `v·width + u`.
    pub pixel_index: Vec<u32>,
    /// Pixels with stored value 0 (no measurement).
    pub skipped_zero: usize,
    /// Pixels whose depth was outside the kept range.
    pub skipped_range: usize,
    /// Pixels whose undistortion did not converge.
    pub skipped_undistort: usize,
}

impl BackprojectedView {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.pixel_index.len()
    }

    /// Whether no pixel gave a point.
    pub fn is_empty(&self) -> bool {
        self.pixel_index.is_empty()
    }

    /// A `width`×`height` view (camera 0) with the point `point(u, v)` (m,
    /// camera frame) at each pixel where it is `Some`, row-major; no pixel
    /// counted as skipped. For tests that need a hand-made pixel grid.
    #[cfg(test)]
    pub(crate) fn from_pixels(
        width: u32,
        height: u32,
        point: impl Fn(u32, u32) -> Option<glam::Vec3>,
    ) -> BackprojectedView {
        let (mut positions, mut pixel_index) = (Vec::new(), Vec::new());
        for v in 0..height {
            for u in 0..width {
                if let Some(p) = point(u, v) {
                    positions.push(p);
                    pixel_index.push(v * width + u);
                }
            }
        }
        BackprojectedView {
            camera: 0,
            width,
            height,
            points_camera: PointCloud::from_positions(positions),
            pixel_index,
            skipped_zero: 0,
            skipped_range: 0,
            skipped_undistort: 0,
        }
    }

    /// The pixel `(u, v)` of point `i`.
    pub fn pixel(&self, i: usize) -> Option<(u32, u32)> {
        let k = *self.pixel_index.get(i)?;
        Some((k % self.width, k / self.width))
    }

    /// Mean of the camera-frame points (m, accumulated in f64); `None` when
    /// empty.
    pub fn centroid_camera(&self) -> Option<DVec3> {
        if self.is_empty() {
            return None;
        }
        let sum = self
            .points_camera
            .positions
            .iter()
            .fold(DVec3::ZERO, |acc, p| acc + p.as_dvec3());
        Some(sum / self.len() as f64)
    }

    /// The points in the world frame: `camera_to_world` applied to every
    /// point (and normal, if any).
    pub fn to_world(&self, camera_to_world: &RigidTransform) -> PointCloud {
        let mut cloud = self.points_camera.clone();
        cloud.transform(camera_to_world);
        cloud
    }

    /// [`BackprojectedView::to_world`] with the camera's checked
    /// `camera_to_world`.
    pub fn to_world_for(&self, camera: &Camera) -> Result<PointCloud, DepthError> {
        let camera_to_world = camera
            .camera_to_world()
            .map_err(|source| DepthError::NotRigid {
                camera: camera.id,
                source,
            })?;
        Ok(self.to_world(&camera_to_world))
    }
}

/// Back-projects `image` with `camera`'s intrinsics, distortion and depth
/// range (module docs).
pub fn backproject(image: &DepthImage, camera: &Camera) -> Result<BackprojectedView, DepthError> {
    backproject_with(image, camera, &BackprojectOptions::default())
}

/// Back-projects `image` with `camera`'s intrinsics and distortion, keeping
/// the depths `options` selects. Fails if the image size is not the
/// camera's, if `depth_scale`, `fx`, `fy` are not positive and finite, if
/// `cx`, `cy` or a distortion coefficient is not finite, or if the range is
/// NaN.
pub fn backproject_with(
    image: &DepthImage,
    camera: &Camera,
    options: &BackprojectOptions,
) -> Result<BackprojectedView, DepthError> {
    let (w, h) = (image.width as usize, image.height as usize);
    // Pixel indices are u32: an image of more than u32::MAX pixels (16 GB of
    // samples) is refused as a size problem too.
    if (image.width, image.height) != (camera.width, camera.height)
        || image.data.len() != w * h
        || u32::try_from(image.data.len()).is_err()
    {
        return Err(DepthError::SizeMismatch {
            camera: camera.id,
            image_width: image.width,
            image_height: image.height,
            samples: image.data.len(),
            camera_width: camera.width,
            camera_height: camera.height,
        });
    }
    let bad = |field, value: f64, expected| DepthError::BadParameter {
        camera: camera.id,
        field,
        value,
        expected,
    };
    for (field, value) in [
        ("depth_scale", camera.depth_scale),
        ("fx", camera.fx),
        ("fy", camera.fy),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(bad(field, value, "a positive finite number"));
        }
    }
    for (field, value) in [("cx", camera.cx), ("cy", camera.cy)] {
        if !value.is_finite() {
            return Err(bad(field, value, "a finite number (px)"));
        }
    }
    if let Some(d) = &camera.distortion {
        for (field, value) in [
            ("distortion.k1", d.k1),
            ("distortion.k2", d.k2),
            ("distortion.p1", d.p1),
            ("distortion.p2", d.p2),
            ("distortion.k3", d.k3),
        ] {
            if !value.is_finite() {
                return Err(bad(field, value, "a finite coefficient"));
            }
        }
    }
    let depth_min = options.depth_min.unwrap_or(camera.depth_min);
    let depth_max = options.depth_max.unwrap_or(camera.depth_max);
    for (field, value) in [("depth_min", depth_min), ("depth_max", depth_max)] {
        if value.is_nan() {
            return Err(bad(field, value, "a depth in metres, not NaN"));
        }
    }

    let mut positions = Vec::new();
    let mut pixel_index = Vec::new();
    let (mut skipped_zero, mut skipped_range, mut skipped_undistort) = (0, 0, 0);
    for v in 0..h {
        for u in 0..w {
            let k = v * w + u;
            let d = image.data[k];
            if d == 0 {
                skipped_zero += 1;
                continue;
            }
            let z = f64::from(d) / camera.depth_scale;
            if !(z >= depth_min && z <= depth_max) {
                skipped_range += 1;
                continue;
            }
            let xd = (u as f64 - camera.cx) / camera.fx;
            let yd = (v as f64 - camera.cy) / camera.fy;
            let (xn, yn) = match &camera.distortion {
                None => (xd, yd),
                Some(dist) => match undistort_normalized(dist, xd, yd) {
                    Some(p) => p,
                    None => {
                        skipped_undistort += 1;
                        continue;
                    }
                },
            };
            positions.push(Vec3::new((xn * z) as f32, (yn * z) as f32, z as f32));
            // k < width·height ≤ u32::MAX (checked above).
            pixel_index.push(k as u32);
        }
    }
    let n = positions.len();
    let mut points_camera = PointCloud::from_positions(positions);
    points_camera.camera_ids = Some(vec![camera.id; n]);
    Ok(BackprojectedView {
        camera: camera.id,
        width: image.width,
        height: image.height,
        points_camera,
        pixel_index,
        skipped_zero,
        skipped_range,
        skipped_undistort,
    })
}

/// The Brown-Conrady model (OpenCV): ideal normalised coordinates
/// `(x, y)` = `(X/Z, Y/Z)` → distorted ones, with `r² = x² + y²`:
/// `x_d = x·(1 + k1·r² + k2·r⁴ + k3·r⁶) + 2·p1·x·y + p2·(r² + 2x²)`,
/// `y_d = y·(1 + k1·r² + k2·r⁴ + k3·r⁶) + p1·(r² + 2y²) + 2·p2·x·y`.
/// The distorted pixel is `(fx·x_d + cx, fy·y_d + cy)`.
pub fn distort_normalized(d: &Distortion, x: f64, y: f64) -> (f64, f64) {
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
    (
        x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
        y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y,
    )
}

/// Inverts [`distort_normalized`] by Newton's method from `(xd, yd)`
/// (module docs); `None` if it has not converged within
/// [`UNDISTORT_MAX_ITERATIONS`] or the Jacobian is singular.
pub fn undistort_normalized(d: &Distortion, xd: f64, yd: f64) -> Option<(f64, f64)> {
    let (mut x, mut y) = (xd, yd);
    for _ in 0..UNDISTORT_MAX_ITERATIONS {
        let (fx, fy) = distort_normalized(d, x, y);
        let (rx, ry) = (fx - xd, fy - yd);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
        // d(radial)/d(r²)
        let dradial = d.k1 + r2 * (2.0 * d.k2 + 3.0 * d.k3 * r2);
        let j00 = radial + 2.0 * x * x * dradial + 2.0 * d.p1 * y + 6.0 * d.p2 * x;
        let j01 = 2.0 * x * y * dradial + 2.0 * d.p1 * x + 2.0 * d.p2 * y;
        let j10 = j01;
        let j11 = radial + 2.0 * y * y * dradial + 6.0 * d.p1 * y + 2.0 * d.p2 * x;
        let det = j00 * j11 - j01 * j10;
        if !(det.is_finite() && det.abs() > 1e-300) {
            return None;
        }
        let sx = (j11 * rx - j01 * ry) / det;
        let sy = (j00 * ry - j10 * rx) / det;
        x -= sx;
        y -= sy;
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        if sx.abs().max(sy.abs()) < UNDISTORT_TOLERANCE {
            return Some((x, y));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newton_inverts_the_distortion_model() {
        let d = Distortion {
            k1: -0.28,
            k2: 0.09,
            p1: 0.001,
            p2: -0.0015,
            k3: -0.01,
        };
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.6, 0.45), (0.55, 0.4)] {
            let (xd, yd) = distort_normalized(&d, x, y);
            let (xu, yu) = undistort_normalized(&d, xd, yd).unwrap();
            assert!((xu - x).abs() < 1e-12 && (yu - y).abs() < 1e-12, "{x} {y}");
        }
    }
}
