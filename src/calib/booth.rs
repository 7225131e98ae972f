//! The default six-camera booth (DESIGN.md §4.3): three towers at 120°
//! around the customer, two Kinect-v1-class cameras per tower, and the shipped
//! rig files `calib/booth6*.json` generated from it.
//!
//! Layout (world frame: floor, origin at the booth centre, +Y up):
//! - tower `t` stands at azimuth `θ = 120°·t` measured from +Z towards +X, at
//!   [`TOWER_RADIUS_M`] from the centre: `(r·sin θ, h, r·cos θ)`. Tower 0 is
//!   on +Z: the customer faces +Z, towards tower 0; tower 1 is behind the
//!   customer's left, tower 2 behind their right;
//! - camera `2t` is the low camera ([`LOW_HEIGHT_M`], pitched down
//!   [`LOW_PITCH_DEG`]), camera `2t + 1` the high one ([`HIGH_HEIGHT_M`],
//!   pitched down [`HIGH_PITCH_DEG`]); both aim horizontally at the booth axis;
//! - cameras are mounted in portrait: the sensor's long (640 px) side runs
//!   vertically, camera +x pointing down along the tower, so the 62.7° field
//!   of view spans the body's height. The image is stored as the sensor gives
//!   it (640×480); rotate it 90° clockwise to see the customer upright.

use super::{AxialNoise, BoothVolume, Camera, Disparity, Floor, Rig, SensorModel};
use glam::DVec3;

/// Distance of each tower from the booth axis (m).
pub const TOWER_RADIUS_M: f64 = 1.5;
/// Tower azimuths (degrees, from +Z towards +X about +Y).
pub const TOWER_AZIMUTHS_DEG: [f64; 3] = [0.0, 120.0, 240.0];
/// Height of the low camera's optical centre above the floor (m).
pub const LOW_HEIGHT_M: f64 = 0.6;
/// Height of the high camera's optical centre above the floor (m).
pub const HIGH_HEIGHT_M: f64 = 1.5;
/// Downward pitch of the low camera's optical axis (degrees).
pub const LOW_PITCH_DEG: f64 = 12.0;
/// Downward pitch of the high camera's optical axis (degrees).
pub const HIGH_PITCH_DEG: f64 = 3.0;

/// Kinect v1 / PrimeSense depth intrinsics at 640×480 (Open3D's default):
/// focal length (px).
pub const KINECT_FOCAL_PX: f64 = 525.0;
/// Native width of the Kinect-class sensor (px).
pub const KINECT_WIDTH: u32 = 640;
/// Native height of the Kinect-class sensor (px).
pub const KINECT_HEIGHT: u32 = 480;

/// The resolutions of the shipped `booth6` rig files and their file names in
/// `calib/` (every built-in rig: [`super::builtin`]).
pub const SHIPPED_RIGS: [(&str, u32, u32); 3] = [
    ("booth6.json", 640, 480),
    ("booth6-320x240.json", 320, 240),
    ("booth6-160x120.json", 160, 120),
];

/// The Kinect v1 sensor model used by the default booth (DESIGN.md §4.3):
/// axial noise σ(z) = 1.2 mm + 1.9 mm/m²·(z − 0.4 m)² (Nguyen et al. 2012),
/// disparity quantised to 1/8 px with a 7.5 cm baseline, 0.5 px lateral
/// jitter, dropout beyond 75° incidence, flying pixels at depth edges (30 %)
/// and 2 % random missing pixels. No extrinsic error: the booth rig is the
/// ground truth.
pub fn kinect_v1_sensor() -> SensorModel {
    SensorModel {
        axial_noise: AxialNoise {
            a: 0.0012,
            b: 0.0019,
            z0: 0.4,
        },
        disparity: Some(Disparity {
            baseline: 0.075,
            subpixel: 8.0,
        }),
        lateral_jitter_px: 0.5,
        grazing_dropout_deg: 75.0,
        flying_pixel_prob: 0.3,
        missing_fraction: 0.02,
        extrinsic_error: None,
    }
}

/// The default six-camera booth at `width × height` px.
///
/// Intrinsics are the Kinect-class 640×480 ones (fx = fy = 525 px,
/// cx = 319.5, cy = 239.5) scaled to the requested size, keeping the pixel
/// centre convention: `f' = f·s`, `c' = (c + 0.5)·s − 0.5` with `s` the
/// width (x) or height (y) ratio. Depth scale 1000 (mm), range 0.4-4.0 m,
/// booth volume x, z ∈ [−0.8, 0.8] m, y ∈ [−0.05, 2.2] m, floor y = 0 with
/// 15 mm tolerance. Camera ids 0..5, serials `SIM-T{t}-LOW` / `SIM-T{t}-HIGH`,
/// device "" (virtual). The name is `booth6` at 640×480, `booth6-WxH`
/// otherwise. A zero size gives a rig that fails validation.
///
/// Matrix entries are rounded to 1e-12 so that the shipped files are the same
/// bytes on every platform (libm's sin/cos may differ in the last bit).
pub fn booth6(width: u32, height: u32) -> Rig {
    let sx = f64::from(width) / f64::from(KINECT_WIDTH);
    let sy = f64::from(height) / f64::from(KINECT_HEIGHT);
    let cx_native = (f64::from(KINECT_WIDTH) - 1.0) / 2.0;
    let cy_native = (f64::from(KINECT_HEIGHT) - 1.0) / 2.0;
    let mut cameras = Vec::with_capacity(6);
    for (tower, &azimuth_deg) in TOWER_AZIMUTHS_DEG.iter().enumerate() {
        for (level, height_m, pitch_deg, tag) in [
            (0, LOW_HEIGHT_M, LOW_PITCH_DEG, "LOW"),
            (1, HIGH_HEIGHT_M, HIGH_PITCH_DEG, "HIGH"),
        ] {
            // tower ≤ 2 and level ≤ 1: the id fits in u16.
            let id = (2 * tower + level) as u16;
            cameras.push(Camera {
                id,
                device: String::new(),
                serial: format!("SIM-T{tower}-{tag}"),
                width,
                height,
                fx: KINECT_FOCAL_PX * sx,
                fy: KINECT_FOCAL_PX * sy,
                cx: (cx_native + 0.5) * sx - 0.5,
                cy: (cy_native + 0.5) * sy - 0.5,
                distortion: None,
                depth_scale: 1000.0,
                depth_min: 0.4,
                depth_max: 4.0,
                camera_to_world: tower_camera_to_world(
                    azimuth_deg,
                    TOWER_RADIUS_M,
                    height_m,
                    pitch_deg,
                ),
                sensor: kinect_v1_sensor(),
            });
        }
    }
    let name = if (width, height) == (KINECT_WIDTH, KINECT_HEIGHT) {
        "booth6".to_string()
    } else {
        format!("booth6-{width}x{height}")
    };
    Rig {
        version: super::RIG_FORMAT_VERSION,
        name,
        volume: BoothVolume {
            min: [-0.8, -0.05, -0.8],
            max: [0.8, 2.2, 0.8],
        },
        floor: Floor {
            height: 0.0,
            tolerance: 0.015,
        },
        cameras,
        target: None,
        target_calibration: None,
        front: None,
    }
}

/// `camera_to_world` (row-major) of a portrait camera on a tower at
/// `azimuth_deg`, `radius_m` from the booth axis and `height_m` above the
/// floor, looking at the booth axis and pitched down by `pitch_deg` (negative:
/// up).
pub(super) fn tower_camera_to_world(
    azimuth_deg: f64,
    radius_m: f64,
    height_m: f64,
    pitch_deg: f64,
) -> [[f64; 4]; 4] {
    let (sin_a, cos_a) = azimuth_deg.to_radians().sin_cos();
    let (sin_p, cos_p) = pitch_deg.to_radians().sin_cos();
    let centre = DVec3::new(radius_m * sin_a, height_m, radius_m * cos_a);
    let towards_axis = DVec3::new(-sin_a, 0.0, -cos_a);
    // Optical axis: horizontal towards the axis, pitched down.
    let z_axis = towards_axis * cos_p - DVec3::Y * sin_p;
    // World up tilted with the pitch; portrait: camera +x points down.
    let up = DVec3::Y * cos_p + towards_axis * sin_p;
    let x_axis = -up;
    let y_axis = z_axis.cross(x_axis);
    let round = |v: f64| (v * 1e12).round() / 1e12 + 0.0;
    let mut rows = [[0.0; 4]; 4];
    for (r, row) in rows.iter_mut().take(3).enumerate() {
        *row = [
            round(x_axis[r]),
            round(y_axis[r]),
            round(z_axis[r]),
            round(centre[r]),
        ];
    }
    rows[3] = [0.0, 0.0, 0.0, 1.0];
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_res_intrinsics_are_scaled_with_pixel_centres() {
        let c = &booth6(320, 240).cameras[0];
        assert_eq!((c.fx, c.fy, c.cx, c.cy), (262.5, 262.5, 159.5, 119.5));
        let c = &booth6(160, 120).cameras[5];
        assert_eq!((c.fx, c.fy, c.cx, c.cy), (131.25, 131.25, 79.5, 59.5));
        let c = &booth6(640, 480).cameras[3];
        assert_eq!((c.fx, c.fy, c.cx, c.cy), (525.0, 525.0, 319.5, 239.5));
    }

    #[test]
    fn tower0_low_camera_axes() {
        // Tower 0 at +Z: looks along −Z (pitched down 12°), camera +x = world
        // down (portrait), camera +y = world −X, centre (0, 0.6, 1.5).
        let m = booth6(640, 480).cameras[0].camera_to_world;
        let (s, c) = LOW_PITCH_DEG.to_radians().sin_cos();
        let col = |j: usize| DVec3::new(m[0][j], m[1][j], m[2][j]);
        assert!((col(2) - DVec3::new(0.0, -s, -c)).length() < 1e-11);
        assert!((col(0) - DVec3::new(0.0, -c, s)).length() < 1e-11);
        assert!((col(1) - DVec3::new(-1.0, 0.0, 0.0)).length() < 1e-11);
        assert_eq!(col(3), DVec3::new(0.0, 0.6, 1.5));
    }
}
