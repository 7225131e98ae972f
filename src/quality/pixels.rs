//! One pass over a camera's depth image: which pixels see the person (body
//! pixels, module docs of [`super`]), which see something near the lens,
//! and where the body's highest points are (image interior vs border).

use glam::DVec3;

use super::{QualityError, QualityOptions};
use crate::calib::{Camera, Rig};
use crate::depth::backproject::undistort_normalized;
use crate::io::depth_png::DepthImage;

/// What one camera's image shows, for the checks.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPixels {
    /// Camera id.
    pub camera: u16,
    /// Per pixel (row-major `v·width + u`): its depth (m) if it is a body
    /// pixel, else 0.
    pub body_depth_m: Vec<f32>,
    /// Number of body pixels.
    pub body_pixels: usize,
    /// Pixels with a measured depth below [`QualityOptions::near_m`].
    pub near_pixels: usize,
    /// Median depth of the near pixels (m).
    pub near_median_m: Option<f64>,
    /// Pixels with no measurement (stored 0).
    pub zero_pixels: usize,
    /// All pixels of the image.
    pub total_pixels: usize,
    /// The camera's minimum range (m), below which it measures nothing.
    pub depth_min_m: f64,
    /// Highest world height (m) of a body pixel away from the image border.
    pub top_interior_m: Option<f64>,
    /// Highest world height (m) of a body pixel within
    /// [`QualityOptions::border_px`] of the image border.
    pub top_border_m: Option<f64>,
}

/// Classifies every pixel of `image` (camera `camera` of `rig`, size
/// already checked): depth m = stored / `depth_scale`, back-projected with
/// the camera's intrinsics (and distortion) and `camera_to_world`.
pub fn camera_pixels(
    rig: &Rig,
    camera: &Camera,
    image: &DepthImage,
    options: &QualityOptions,
) -> Result<CameraPixels, QualityError> {
    let pose = camera.camera_to_world()?;
    let (w, h) = (image.width, image.height);
    let lo = DVec3::from_array(rig.volume.min);
    let hi = DVec3::from_array(rig.volume.max);
    let floor_top = rig.floor.height + rig.floor.tolerance;
    let b = options.border_px;
    let mut body_depth_m = vec![0.0f32; image.data.len()];
    let (mut body_pixels, mut zero_pixels) = (0, 0);
    let mut near = Vec::new();
    let (mut top_interior, mut top_border): (Option<f64>, Option<f64>) = (None, None);
    for (k, &raw) in image.data.iter().enumerate() {
        if raw == 0 {
            zero_pixels += 1;
            continue;
        }
        let z = f64::from(raw) / camera.depth_scale;
        if z < options.near_m {
            near.push(z);
        }
        if !(z >= camera.depth_min && z <= camera.depth_max) {
            continue;
        }
        let (u, v) = ((k as u32) % w, (k as u32) / w);
        let xd = (f64::from(u) - camera.cx) / camera.fx;
        let yd = (f64::from(v) - camera.cy) / camera.fy;
        let (x, y) = match &camera.distortion {
            Some(d) => match undistort_normalized(d, xd, yd) {
                Some(xy) => xy,
                None => continue,
            },
            None => (xd, yd),
        };
        let p = pose.apply_point_f64(DVec3::new(x * z, y * z, z));
        if !(p.cmpge(lo).all() && p.cmple(hi).all() && p.y > floor_top) {
            continue;
        }
        body_pixels += 1;
        body_depth_m[k] = z as f32;
        let on_border = u < b || v < b || u + b >= w || v + b >= h;
        let top = if on_border {
            &mut top_border
        } else {
            &mut top_interior
        };
        *top = Some(top.map_or(p.y, |t| t.max(p.y)));
    }
    let near_pixels = near.len();
    Ok(CameraPixels {
        camera: camera.id,
        body_depth_m,
        body_pixels,
        near_pixels,
        near_median_m: super::median(&mut near),
        zero_pixels,
        total_pixels: image.data.len(),
        depth_min_m: camera.depth_min,
        top_interior_m: top_interior,
        top_border_m: top_border,
    })
}
