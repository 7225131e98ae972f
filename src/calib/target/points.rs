//! One depth image as the target search sees it: camera-frame points on
//! their pixel grid, which of them have neighbours at their depth, and the
//! sensor's noise along each point's ray.
//!
//! Frame: the camera frame (OpenCV: x right, y down, z forward), origin at
//! the optical centre. Units: metres.

use super::TargetError;
use crate::calib::Camera;
use crate::depth::backproject;
use crate::io::depth_png::DepthImage;
use glam::DVec3;

/// Marks a pixel without a point in [`ViewPoints::index`].
pub const NO_POINT: u32 = u32::MAX;

/// Smallest axial noise assumed (m): a rig file without a sensor model
/// still gets finite weights.
pub const MIN_AXIAL_SIGMA_M: f64 = 0.0005;

/// The sensor's noise along a ray, from the camera's `sensor` model
/// (docs/calibration.md): axial σ(z) = a + b·(z − z0)², disparity steps
/// `z²/(fx·B·subpixel)` (structured light), lateral jitter σ_px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeNoise {
    a: f64,
    b: f64,
    z0: f64,
    /// `fx·B·subpixel` (px·m), 0 for time of flight.
    disparity_fb: f64,
    /// Lateral jitter σ (px) over fx: metres of lateral shift per metre of depth.
    jitter_per_m: f64,
}

impl RangeNoise {
    /// The noise model of `camera`.
    pub fn of_camera(camera: &Camera) -> RangeNoise {
        let s = &camera.sensor;
        RangeNoise {
            a: s.axial_noise.a,
            b: s.axial_noise.b,
            z0: s.axial_noise.z0,
            disparity_fb: s
                .disparity
                .map_or(0.0, |d| camera.fx * d.baseline * d.subpixel),
            jitter_per_m: s.lateral_jitter_px / camera.fx.max(1e-9),
        }
    }

    /// Variance (m²) of a depth z measured on a surface seen at incidence
    /// θ (`tan_incidence` = tan θ): axial noise, the disparity step's
    /// uniform rounding (step²/12) and the lateral jitter turned into depth
    /// by the surface's slope (`σ_lat·z·tan θ`). At least
    /// [`MIN_AXIAL_SIGMA_M`]².
    pub fn depth_variance(&self, z: f64, tan_incidence: f64) -> f64 {
        let axial = (self.a + self.b * (z - self.z0) * (z - self.z0)).max(MIN_AXIAL_SIGMA_M);
        let step = if self.disparity_fb > 0.0 {
            z * z / self.disparity_fb
        } else {
            0.0
        };
        let lateral = self.jitter_per_m * z * tan_incidence;
        axial * axial + step * step / 12.0 + lateral * lateral
    }

    /// σ of a depth z on a surface seen head-on (m).
    pub fn depth_sigma(&self, z: f64) -> f64 {
        self.depth_variance(z, 0.0).sqrt()
    }
}

/// A depth image's points on its pixel grid.
#[derive(Debug, Clone)]
pub struct ViewPoints {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Per pixel (row-major) the index of its point, [`NO_POINT`] if none.
    pub index: Vec<u32>,
    /// Camera-frame points (m).
    pub points: Vec<DVec3>,
    /// Pixel `(u, v)` of each point.
    pub pixels: Vec<(u32, u32)>,
    /// Whether a point has at least two 8-neighbours at nearly its depth
    /// (`|Δz| ≤ max_relative_jump·z`): isolated outliers do not.
    pub supported: Vec<bool>,
}

impl ViewPoints {
    /// Back-projects `image` with `camera` (its depth range, intrinsics and
    /// distortion) and marks the supported points.
    pub fn new(
        image: &DepthImage,
        camera: &Camera,
        max_relative_jump: f64,
    ) -> Result<ViewPoints, TargetError> {
        let view = backproject(image, camera)?;
        let (w, h) = (image.width as usize, image.height as usize);
        let mut index = vec![NO_POINT; w * h];
        let mut points = Vec::with_capacity(view.len());
        let mut pixels = Vec::with_capacity(view.len());
        for (i, (&k, p)) in view
            .pixel_index
            .iter()
            .zip(&view.points_camera.positions)
            .enumerate()
        {
            if let Some(slot) = index.get_mut(k as usize) {
                *slot = i as u32;
            }
            points.push(p.as_dvec3());
            pixels.push((k % image.width, k / image.width));
        }
        let mut supported = vec![false; points.len()];
        for (i, &(u, v)) in pixels.iter().enumerate() {
            let z = points[i].z;
            let reach = max_relative_jump * z;
            let mut near = 0;
            'n: for dv in -1i64..=1 {
                for du in -1i64..=1 {
                    if du == 0 && dv == 0 {
                        continue;
                    }
                    let (uu, vv) = (i64::from(u) + du, i64::from(v) + dv);
                    if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                        continue;
                    }
                    let j = index[vv as usize * w + uu as usize];
                    if j != NO_POINT && (points[j as usize].z - z).abs() <= reach {
                        near += 1;
                        if near >= 2 {
                            break 'n;
                        }
                    }
                }
            }
            supported[i] = near >= 2;
        }
        Ok(ViewPoints {
            width: image.width,
            height: image.height,
            index,
            points,
            pixels,
            supported,
        })
    }

    /// The point at pixel `(u, v)`, if any (signed coordinates: outside the
    /// image is `None`).
    pub fn at(&self, u: i64, v: i64) -> Option<usize> {
        if u < 0 || v < 0 || u >= i64::from(self.width) || v >= i64::from(self.height) {
            return None;
        }
        let j = self.index[v as usize * self.width as usize + u as usize];
        (j != NO_POINT).then_some(j as usize)
    }
}
