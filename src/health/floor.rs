//! One camera's view of the empty floor: depth units and pose from the floor
//! plane (the health module's check 3).
//!
//! With `C` the camera centre and `R` the camera-to-world rotation of the
//! rig (world frame, m), and the floor the plane `y = h` (`rig.floor`):
//!
//! 1. **Floor pixels.** Every measured pixel is back-projected with no
//!    depth limit (a unit error puts the floor far outside the camera's
//!    range) to `p = z·(x_n, y_n, 1)`. Its ray in the world frame is `R·(x_n,
//!    y_n, 1)`; the rig predicts it meets the floor at depth `z_pred = (C.y
//!    − h) / −(R·(x_n, y_n, 1)).y`. Pixels whose `z_pred` lies in the
//!    camera's depth range are the floor pixels; fewer than
//!    [`MIN_FLOOR_PIXELS`] → the floor is not seen.
//! 2. **Pre-scale.** `s₀ = median(z / z_pred)` over the floor pixels; the
//!    points `p / s₀` (scaled about the camera centre) are in metres even
//!    when the depth units are wrong, and so is their noise.
//! 3. **Plane.** [`find_floor`] on `C + R·(p / s₀)` with a normal within
//!    [`MAX_TILT_DEG`] (15°) of +Y and a height within
//!    [`MAX_HEIGHT_OFFSET_M`] (0.5 m) of `h` (a camera rotated by 15° about
//!    its centre 1.5 m from the axis moves the plane's height at the origin
//!    by 0.4 m), inlier tolerance `max(floor.tolerance, 3σ(z) + Δz)` with
//!    `σ` the sensor's axial noise and `Δz = z²/(fx·B·subpixel)` its
//!    disparity step at the median predicted depth (a coarse sensor's floor
//!    is a staircase).
//! 4. **Numbers.** With `n` the plane's unit normal, the camera's measured
//!    distance to the floor is `d = s₀·(n·C − offset)`; the *scale ratio* is
//!    `r = d / (C.y − h)` (invariant under a rotation about `C`); the *tilt*
//!    is the angle between `n` and +Y (degrees; for a rotation about a
//!    horizontal axis through `C` it is the rotation angle); the *floor
//!    height* is the unscaled plane's `y` below the centroid of the floor
//!    points (m).

use glam::{DVec3, Vec3};
use serde::Serialize;

use super::units::{diagnose_scale, plain_number};
use super::{CheckKind, Finding, HealthError, Verdict};
use crate::calib::{Camera, Floor};
use crate::depth::{BackprojectOptions, FloorOptions, backproject_with, find_floor};
use crate::io::depth_png::DepthImage;
use crate::synth::sensor::axial_sigma_m;

/// Fewest measured floor pixels to judge the floor.
pub const MIN_FLOOR_PIXELS: usize = 100;
/// Largest floor tilt searched for (degrees).
pub const MAX_TILT_DEG: f64 = 15.0;
/// Largest floor height offset searched for (m).
pub const MAX_HEIGHT_OFFSET_M: f64 = 0.5;
/// A floor tilted more than this fails the pose check (degrees): 1.5° moves
/// a point 3 m away by 8 cm, more than a merge tolerates.
pub const TILT_FAIL_DEG: f64 = 1.5;
/// A floor tilted more than this is a pose warning (degrees).
pub const TILT_WARN_DEG: f64 = 0.75;
/// A floor height off by more than this fails the pose check (m).
pub const HEIGHT_FAIL_M: f64 = 0.03;
/// A floor height off by more than this is a pose warning (m).
pub const HEIGHT_WARN_M: f64 = 0.015;
/// A scale ratio further than this from 1 (relative) that is no common
/// mix-up fails the depth-units check; closer, it is a pose question.
pub const SCALE_FAIL_RELATIVE: f64 = 0.25;

/// What the floor says about one camera (m, degrees).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorMeasurement {
    /// Measured pixels where the rig predicts the floor.
    pub floor_pixels: usize,
    /// Of those, the points on the fitted plane.
    pub inliers: usize,
    /// The camera's height above the floor the extrinsics predict (m).
    pub predicted_distance_m: f64,
    /// Its distance to the floor measured along the rays (m).
    pub measured_distance_m: f64,
    /// measured / predicted distance (module docs).
    pub scale_ratio: f64,
    /// Angle of the floor normal from +Y in the world frame (degrees).
    pub tilt_deg: f64,
    /// The floor's height in the world frame under the floor points seen
    /// (m; the rig's floor is `floor.height`).
    pub floor_height_m: f64,
}

/// The floor of one camera's frame.
#[derive(Debug, Clone, PartialEq)]
pub enum FloorOutcome {
    /// The floor cannot be judged (too few floor pixels, no plane).
    NotSeen {
        /// Why, for the operator.
        reason: String,
    },
    /// The floor plane was found.
    Found {
        /// The numbers.
        measurement: FloorMeasurement,
        /// The floor points (world frame through the rig's pose, unscaled),
        /// for the overlap check.
        points_world: Vec<Vec3>,
    },
}

fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_unstable_by(f64::total_cmp);
    let n = values.len();
    Some(if n.is_multiple_of(2) {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    } else {
        values[n / 2]
    })
}

/// Measures the floor in `depth`, a frame of `camera` (module docs).
/// Errors only when the camera's pose is not rigid or its intrinsics are
/// unusable.
pub fn measure_floor(
    depth: &DepthImage,
    camera: &Camera,
    floor: &Floor,
    seed: u64,
) -> Result<FloorOutcome, HealthError> {
    let pose = camera.camera_to_world()?;
    let view = backproject_with(
        depth,
        camera,
        &BackprojectOptions::with_range(f64::MIN_POSITIVE, f64::MAX),
    )?;
    let centre = pose.translation;
    let height = centre.y - floor.height;
    if height.is_nan() || height <= 0.05 {
        return Ok(FloorOutcome::NotSeen {
            reason: format!(
                "the rig puts the camera {} mm from the floor plane",
                (height * 1000.0).round()
            ),
        });
    }
    let mut ratios = Vec::new();
    let mut predicted = Vec::new();
    let mut picked: Vec<DVec3> = Vec::new();
    for p in &view.points_camera.positions {
        let p = p.as_dvec3();
        if !(p.z > 0.0 && p.is_finite()) {
            continue;
        }
        let ray_world = pose.rotation * DVec3::new(p.x / p.z, p.y / p.z, 1.0);
        if ray_world.y >= -1e-9 {
            continue;
        }
        let z_pred = height / -ray_world.y;
        if !(camera.depth_min..=camera.depth_max).contains(&z_pred) {
            continue;
        }
        ratios.push(p.z / z_pred);
        predicted.push(z_pred);
        picked.push(p);
    }
    if picked.len() < MIN_FLOOR_PIXELS {
        return Ok(FloorOutcome::NotSeen {
            reason: format!(
                "only {} measured pixels where the rig expects the floor (at least {MIN_FLOOR_PIXELS} needed)",
                picked.len()
            ),
        });
    }
    let floor_pixels = picked.len();
    let s0 = median(&mut ratios).unwrap_or(1.0);
    let z_typical = median(&mut predicted).unwrap_or(camera.depth_max);
    let sensor = &camera.sensor;
    let step = sensor.disparity.as_ref().map_or(0.0, |d| {
        z_typical * z_typical / (camera.fx * d.baseline * d.subpixel)
    });
    let tolerance = floor
        .tolerance
        .max(3.0 * axial_sigma_m(sensor, z_typical) + step);
    let scaled = crate::geom::PointCloud::from_positions(
        picked
            .iter()
            .map(|p| pose.apply_point_f64(*p / s0).as_vec3())
            .collect(),
    );
    let search = Floor {
        height: floor.height,
        tolerance,
    };
    let options = FloorOptions {
        max_normal_angle_deg: MAX_TILT_DEG,
        max_height_offset: MAX_HEIGHT_OFFSET_M,
        seed,
        ..FloorOptions::default()
    };
    let Some(fit) = find_floor(&scaled, &search, &options) else {
        return Ok(FloorOutcome::NotSeen {
            reason: format!(
                "{floor_pixels} pixels where the rig expects the floor, but no plane within {MAX_TILT_DEG}° and {} mm of it",
                MAX_HEIGHT_OFFSET_M * 1000.0
            ),
        });
    };
    let plane = fit.plane;
    let measured = s0 * (plane.normal.dot(centre) - plane.offset);
    let mut points_world = Vec::with_capacity(fit.inliers);
    let mut sum = DVec3::ZERO;
    for (p, q) in picked.iter().zip(&scaled.positions) {
        if plane.distance(q.as_dvec3()).abs() <= tolerance {
            let w = pose.apply_point_f64(*p);
            sum += w;
            points_world.push(w.as_vec3());
        }
    }
    let centroid = sum / points_world.len().max(1) as f64;
    let n = plane.normal;
    let floor_height_m = (n.dot(centre) - measured - n.x * centroid.x - n.z * centroid.z) / n.y;
    Ok(FloorOutcome::Found {
        measurement: FloorMeasurement {
            floor_pixels,
            inliers: points_world.len(),
            predicted_distance_m: height,
            measured_distance_m: measured,
            scale_ratio: measured / height,
            tilt_deg: plane.tilt_deg(),
            floor_height_m,
        },
        points_world,
    })
}

const REFINE: &str =
    "run `scanbooth calib refine` (with a person in the booth) and check the camera's mounting";

/// The depth-units and pose findings of a floor measurement (thresholds in
/// the module docs of [`crate::health`]).
pub fn judge(camera: &Camera, m: &FloorMeasurement, floor: &Floor) -> Vec<Finding> {
    let r = m.scale_ratio;
    if let Some(mixup) = diagnose_scale(r, camera.depth_scale) {
        return vec![Finding::new(
            CheckKind::DepthUnits,
            Verdict::Fail,
            format!(
                "{} (floor measured {} mm away, the rig predicts {} mm: ×{})",
                mixup.message,
                (m.measured_distance_m * 1000.0).round(),
                (m.predicted_distance_m * 1000.0).round(),
                plain_number((r * 1000.0).round() / 1000.0)
            ),
            &format!(
                "set depth_scale of camera {} to {} in the rig file",
                camera.id,
                plain_number(mixup.suggested_depth_scale)
            ),
        )];
    }
    if (r - 1.0).abs() > SCALE_FAIL_RELATIVE {
        return vec![Finding::new(
            CheckKind::DepthUnits,
            Verdict::Fail,
            format!(
                "the floor is measured {} mm away, the rig predicts {} mm (×{}): no common unit mix-up",
                (m.measured_distance_m * 1000.0).round(),
                (m.predicted_distance_m * 1000.0).round(),
                plain_number((r * 1000.0).round() / 1000.0)
            ),
            "check depth_scale against the camera's depth units, and the camera's height in the rig",
        )];
    }
    let mut out = vec![Finding::new(
        CheckKind::DepthUnits,
        Verdict::Ok,
        format!(
            "depth units plausible (floor distance ×{} of the predicted)",
            plain_number((r * 1000.0).round() / 1000.0)
        ),
        "",
    )];
    let dy_mm = (m.floor_height_m - floor.height) * 1000.0;
    let pose = if m.tilt_deg > TILT_FAIL_DEG {
        Finding::new(
            CheckKind::Pose,
            Verdict::Fail,
            format!(
                "camera {} looks rotated by {:.1}° from its calibrated pose (its floor is tilted {:.1}°)",
                camera.id, m.tilt_deg, m.tilt_deg
            ),
            REFINE,
        )
    } else if dy_mm.abs() > HEIGHT_FAIL_M * 1000.0 {
        Finding::new(
            CheckKind::Pose,
            Verdict::Fail,
            format!(
                "camera {} looks offset from its calibrated pose: its floor is at y = {dy_mm:+.0} mm",
                camera.id
            ),
            REFINE,
        )
    } else if m.tilt_deg > TILT_WARN_DEG || dy_mm.abs() > HEIGHT_WARN_M * 1000.0 {
        Finding::new(
            CheckKind::Pose,
            Verdict::Warning,
            format!(
                "floor slightly off: y = {dy_mm:+.0} mm, tilted {:.1}°",
                m.tilt_deg
            ),
            "consider `scanbooth calib refine` at the next opportunity",
        )
    } else {
        Finding::new(
            CheckKind::Pose,
            Verdict::Ok,
            format!(
                "floor at y = {dy_mm:+.0} mm, level within {:.1}°",
                m.tilt_deg
            ),
            "",
        )
    };
    out.push(pose);
    out
}
