//! The second built-in booth, `ring6`: six time-of-flight cameras on six posts
//! in a ring, one camera per post, each seeing the whole body. It differs from
//! the default `booth6` ([`super::booth`]) in every way a rig can: layout
//! (six azimuths instead of three towers, no camera straight in front of the
//! customer), sensor class (continuous-wave time of flight: no disparity
//! steps, more flying pixels at edges, a flatter noise curve), resolution and
//! field of view (640×576 at f = 440 px: 72° × 66°, against 640×480 at
//! f = 525 px: 63° × 49°), depth range and booth volume. The accuracy
//! benchmark runs on both, so that no figure holds only for the rig the body
//! model was tuned on.
//!
//! Layout (world frame: floor, origin at the booth centre, +Y up):
//! - post `k` (camera id `k`) stands at azimuth `θ = 30° + 60°·k`, measured
//!   from +Z (the booth's front, where the customer faces) towards +X, at
//!   [`POST_RADIUS_M`] from the centre: `(r·sin θ, h, r·cos θ)`. Cameras 0
//!   and 5 are the two front posts, 30° either side of the customer's line of
//!   sight; 2 and 3 are behind;
//! - even posts carry their camera [`HIGH_HEIGHT_M`] above the floor pitched
//!   down [`HIGH_PITCH_DEG`], odd posts [`LOW_HEIGHT_M`] high pitched *up*
//!   [`LOW_PITCH_UP_DEG`]; every camera aims horizontally at the booth axis;
//! - cameras are mounted in portrait (camera +x points down), so the 72°
//!   field of view spans the body: from 1.7 m every camera sees a 2.1 m person
//!   from the floor to the crown.

use super::booth::tower_camera_to_world;
use super::{AxialNoise, BoothVolume, Camera, Floor, Rig, SensorModel};

/// Distance of each post from the booth axis (m).
pub const POST_RADIUS_M: f64 = 1.7;
/// Azimuth of post 0 (degrees, from +Z towards +X about +Y); post `k` is at
/// `POST0_AZIMUTH_DEG + 60°·k`.
pub const POST0_AZIMUTH_DEG: f64 = 30.0;
/// Height of the cameras on even posts (m).
pub const HIGH_HEIGHT_M: f64 = 1.35;
/// Downward pitch of the cameras on even posts (degrees).
pub const HIGH_PITCH_DEG: f64 = 7.5;
/// Height of the cameras on odd posts (m).
pub const LOW_HEIGHT_M: f64 = 0.95;
/// Upward pitch of the cameras on odd posts (degrees).
pub const LOW_PITCH_UP_DEG: f64 = 2.0;

/// Native width of the time-of-flight sensor (px).
pub const TOF_WIDTH: u32 = 640;
/// Native height of the time-of-flight sensor (px).
pub const TOF_HEIGHT: u32 = 576;
/// Focal length at the native resolution (px): 72° across the 640 px side.
pub const TOF_FOCAL_PX: f64 = 440.0;

/// A continuous-wave time-of-flight sensor of the Azure-Kinect / Orbbec-Femto
/// class: axial noise σ(z) = 1.6 mm + 0.6 mm/m²·(z − 0.5 m)² (2.5 mm at
/// 1.7 m: flatter than structured light's quadratic growth), no disparity
/// quantisation, 0.2 px lateral jitter, dropout beyond 80° incidence, flying
/// (mixed) pixels at 80 % of depth edges (a ToF pixel straddling an edge
/// integrates both returns), 1 % random missing pixels. No extrinsic error.
pub fn tof_sensor() -> SensorModel {
    SensorModel {
        axial_noise: AxialNoise {
            a: 0.0016,
            b: 0.0006,
            z0: 0.5,
        },
        disparity: None,
        lateral_jitter_px: 0.2,
        grazing_dropout_deg: 80.0,
        flying_pixel_prob: 0.8,
        missing_fraction: 0.01,
        extrinsic_error: None,
    }
}

/// The `ring6` booth at `width × height` px (module docs).
///
/// Intrinsics: f = 440 px and the image centre at 640×576, scaled to the
/// requested size with the pixel-centre convention of [`super::booth::booth6`]
/// (`f' = f·s`, `c' = (c + 0.5)·s − 0.5`). Depth scale 1000 (mm), range
/// 0.3-4.0 m, booth volume x, z ∈ [−0.85, 0.85] m, y ∈ [−0.05, 2.3] m, floor
/// y = 0 with 15 mm tolerance. Serials `SIM-P{k}-TOF`. The name is `ring6` at
/// 640×576, `ring6-WxH` otherwise.
pub fn ring6(width: u32, height: u32) -> Rig {
    let sx = f64::from(width) / f64::from(TOF_WIDTH);
    let sy = f64::from(height) / f64::from(TOF_HEIGHT);
    let cx_native = (f64::from(TOF_WIDTH) - 1.0) / 2.0;
    let cy_native = (f64::from(TOF_HEIGHT) - 1.0) / 2.0;
    let cameras = (0..6u16)
        .map(|k| {
            let azimuth_deg = POST0_AZIMUTH_DEG + 60.0 * f64::from(k);
            let (height_m, pitch_down_deg) = if k % 2 == 0 {
                (HIGH_HEIGHT_M, HIGH_PITCH_DEG)
            } else {
                (LOW_HEIGHT_M, -LOW_PITCH_UP_DEG)
            };
            Camera {
                id: k,
                device: String::new(),
                serial: format!("SIM-P{k}-TOF"),
                width,
                height,
                fx: TOF_FOCAL_PX * sx,
                fy: TOF_FOCAL_PX * sy,
                cx: (cx_native + 0.5) * sx - 0.5,
                cy: (cy_native + 0.5) * sy - 0.5,
                distortion: None,
                depth_scale: 1000.0,
                depth_min: 0.3,
                depth_max: 4.0,
                camera_to_world: tower_camera_to_world(
                    azimuth_deg,
                    POST_RADIUS_M,
                    height_m,
                    pitch_down_deg,
                ),
                sensor: tof_sensor(),
            }
        })
        .collect();
    let name = if (width, height) == (TOF_WIDTH, TOF_HEIGHT) {
        "ring6".to_string()
    } else {
        format!("ring6-{width}x{height}")
    };
    Rig {
        version: super::RIG_FORMAT_VERSION,
        name,
        volume: BoothVolume {
            min: [-0.85, -0.05, -0.85],
            max: [0.85, 2.3, 0.85],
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

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn posts_are_on_the_ring_and_look_at_the_axis() {
        let rig = ring6(640, 576);
        for cam in &rig.cameras {
            let t = cam.camera_to_world().unwrap();
            let c = t.translation;
            let azimuth = (POST0_AZIMUTH_DEG + 60.0 * f64::from(cam.id)).to_radians();
            let horizontal = DVec3::new(c.x, 0.0, c.z);
            assert!((horizontal.length() - POST_RADIUS_M).abs() < 1e-9);
            let (pi, tau) = (std::f64::consts::PI, std::f64::consts::TAU);
            let wrapped = (c.x.atan2(c.z) - azimuth + pi).rem_euclid(tau) - pi;
            assert!(wrapped.abs() < 1e-9, "camera {}: {wrapped} rad", cam.id);
            // The optical axis points at the booth axis (horizontally).
            let z = t.rotation * DVec3::Z;
            let towards = -horizontal.normalize();
            let z_h = DVec3::new(z.x, 0.0, z.z).normalize();
            assert!((z_h - towards).length() < 1e-9, "camera {}", cam.id);
        }
        assert_eq!(rig.validate(), vec![]);
    }

    #[test]
    fn low_res_intrinsics_are_scaled_with_pixel_centres() {
        let c = &ring6(320, 288).cameras[1];
        assert_eq!((c.fx, c.fy, c.cx, c.cy), (220.0, 220.0, 159.5, 143.5));
        let c = &ring6(640, 576).cameras[0];
        assert_eq!((c.fx, c.fy, c.cx, c.cy), (440.0, 440.0, 319.5, 287.5));
        assert_eq!(ring6(160, 144).name, "ring6-160x144");
    }
}
