//! Validation of a parsed rig: every rule of docs/calibration.md, one
//! [`CalibProblem`] per broken rule and field, all problems at once.

use super::target::record::{MAX_BALL_DIAMETER_M, MIN_BALL_DIAMETER_M};
use super::{
    BoothVolume, CalibProblem, Camera, Floor, ProblemKind, RIG_FORMAT_VERSION,
    RIG_FORMAT_VERSION_TARGET, Rig, SensorModel,
};
use crate::geom::RigidTransform;
use glam::DVec3;
use std::collections::HashMap;

/// Collects problems; `camera` and a field prefix are set per camera.
struct Problems {
    list: Vec<CalibProblem>,
}

impl Problems {
    fn push(&mut self, kind: ProblemKind, camera: Option<u16>, field: String, message: String) {
        self.list.push(CalibProblem {
            kind,
            camera,
            field,
            message,
        });
    }
}

impl Rig {
    /// Checks every validation rule and returns all problems (empty: valid).
    ///
    /// Rules: `version` is 1 or 2, and 2 when the rig has a `target` or a
    /// `target_calibration`; the target's ball diameter within
    /// [0.05, 1] m; the calibration record's date not empty, its numbers
    /// finite and non-negative, its cameras cameras of the rig, each once,
    /// with a rigid `camera_to_world`; at least one camera; unique ids; per camera
    /// `width, height > 0`, `fx, fy > 0` finite, `cx ∈ [0, width)`,
    /// `cy ∈ [0, height)`, finite distortion, `depth_scale > 0`,
    /// `0 < depth_min < depth_max` finite, `camera_to_world` rigid (tolerance
    /// 1e-6) and looking towards the booth volume (volume centre at z > 0 in
    /// the camera frame), sensor parameters non-negative and finite with
    /// probabilities in [0, 1] and the grazing angle in [0°, 90°]; volume
    /// `min < max` on every axis; floor height finite and tolerance > 0.
    pub fn validate(&self) -> Vec<CalibProblem> {
        let mut p = Problems { list: Vec::new() };
        if !(RIG_FORMAT_VERSION..=RIG_FORMAT_VERSION_TARGET).contains(&self.version) {
            p.push(
                ProblemKind::Version,
                None,
                "version".into(),
                format!(
                    "unsupported rig format version {}, expected {RIG_FORMAT_VERSION} or {RIG_FORMAT_VERSION_TARGET}",
                    self.version
                ),
            );
        } else if self.version < RIG_FORMAT_VERSION_TARGET {
            for (present, name) in [
                (self.target.is_some(), "target"),
                (self.target_calibration.is_some(), "target_calibration"),
            ] {
                if present {
                    p.push(
                        ProblemKind::Version,
                        None,
                        "version".into(),
                        format!(
                            "the rig has `{name}`, a field of format version {RIG_FORMAT_VERSION_TARGET}; expected version {RIG_FORMAT_VERSION_TARGET}, got {}",
                            self.version
                        ),
                    );
                }
            }
        }
        check_target(self, &mut p);
        let volume_ok = check_volume(&self.volume, &mut p);
        check_floor(&self.floor, &mut p);
        check_front(self.front, &mut p);
        if self.cameras.is_empty() {
            p.push(
                ProblemKind::NoCameras,
                None,
                "cameras".into(),
                "the rig has no camera; expected at least one".into(),
            );
        }
        let mut first_index: HashMap<u16, usize> = HashMap::new();
        for (i, cam) in self.cameras.iter().enumerate() {
            if let Some(&j) = first_index.get(&cam.id) {
                p.push(
                    ProblemKind::DuplicateId,
                    Some(cam.id),
                    format!("cameras[{i}].id"),
                    format!(
                        "duplicate camera id {}: cameras[{j}] has the same id; ids must be unique",
                        cam.id
                    ),
                );
            } else {
                first_index.insert(cam.id, i);
            }
            let volume_centre = volume_ok.then(|| volume_centre(&self.volume));
            check_camera(i, cam, volume_centre, &mut p);
        }
        p.list
    }
}

/// The `target` and `target_calibration` fields.
fn check_target(rig: &Rig, p: &mut Problems) {
    if let Some(t) = &rig.target {
        let d = t.ball_diameter;
        if !(d.is_finite() && (MIN_BALL_DIAMETER_M..=MAX_BALL_DIAMETER_M).contains(&d)) {
            p.push(
                ProblemKind::Target,
                None,
                "target.ball_diameter".into(),
                format!(
                    "ball diameter must be in [{MIN_BALL_DIAMETER_M}, {MAX_BALL_DIAMETER_M}] m, got {d}"
                ),
            );
        }
    }
    let Some(record) = &rig.target_calibration else {
        return;
    };
    let field = |name: &str| format!("target_calibration.{name}");
    if record.date.trim().is_empty() {
        p.push(
            ProblemKind::Target,
            None,
            field("date"),
            "the calibration date must not be empty; expected RFC 3339 UTC, e.g. 2026-12-20T09:30:00Z".into(),
        );
    }
    for (name, v) in [
        ("ball_diameter", record.ball_diameter),
        ("residual", record.residual),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            p.push(
                ProblemKind::Target,
                None,
                field(name),
                format!("must be ≥ 0 m and finite, got {v}"),
            );
        }
    }
    if let Some(g) = record.gauge_camera
        && rig.camera(g).is_none()
    {
        p.push(
            ProblemKind::Target,
            None,
            field("gauge_camera"),
            format!(
                "camera {g} is not a camera of the rig (ids {:?})",
                rig.camera_ids()
            ),
        );
    }
    let mut seen: Vec<u16> = Vec::new();
    for (i, c) in record.cameras.iter().enumerate() {
        let cf = |name: &str| field(&format!("cameras[{i}].{name}"));
        if rig.camera(c.id).is_none() {
            p.push(
                ProblemKind::Target,
                Some(c.id),
                cf("id"),
                format!(
                    "camera {} is not a camera of the rig (ids {:?})",
                    c.id,
                    rig.camera_ids()
                ),
            );
        }
        if seen.contains(&c.id) {
            p.push(
                ProblemKind::Target,
                Some(c.id),
                cf("id"),
                format!("camera {} is listed twice; expected each camera once", c.id),
            );
        }
        seen.push(c.id);
        if !(c.residual.is_finite() && c.residual >= 0.0) {
            p.push(
                ProblemKind::Target,
                Some(c.id),
                cf("residual"),
                format!("must be ≥ 0 m and finite, got {}", c.residual),
            );
        }
        if let Some(v) = c.floor_height
            && !v.is_finite()
        {
            p.push(
                ProblemKind::Target,
                Some(c.id),
                cf("floor_height"),
                format!("must be finite (m), got {v}"),
            );
        }
        if let Some(n) = c.floor_normal {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if !(len.is_finite() && (len - 1.0).abs() <= 1e-6) {
                p.push(
                    ProblemKind::Target,
                    Some(c.id),
                    cf("floor_normal"),
                    format!("must be a unit vector, got {n:?} (length {len})"),
                );
            }
        }
        if let Err(e) = RigidTransform::from_rows(&c.camera_to_world) {
            p.push(
                ProblemKind::Target,
                Some(c.id),
                cf("camera_to_world"),
                format!("{e}; expected the calibrated pose as a row-major 4×4 rigid transform"),
            );
        }
    }
}

fn volume_centre(v: &BoothVolume) -> DVec3 {
    (DVec3::from_array(v.min) + DVec3::from_array(v.max)) * 0.5
}

/// Returns whether the volume is usable (finite, non-empty).
fn check_volume(v: &BoothVolume, p: &mut Problems) -> bool {
    let mut ok = true;
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let (lo, hi) = (v.min[axis], v.max[axis]);
        if !lo.is_finite() || !hi.is_finite() {
            let which = if lo.is_finite() { "max" } else { "min" };
            p.push(
                ProblemKind::Volume,
                None,
                format!("volume.{which}[{axis}]"),
                format!("volume {which} {name} must be finite (m), got [{lo}, {hi}]"),
            );
            ok = false;
        } else if lo >= hi {
            p.push(
                ProblemKind::Volume,
                None,
                format!("volume.min[{axis}]"),
                format!("volume min {name} ({lo} m) must be less than max {name} ({hi} m)"),
            );
            ok = false;
        }
    }
    ok
}

/// Largest `|y|` of a unit `front` (≈ 1.1° from horizontal).
pub const FRONT_MAX_TILT: f64 = 0.02;
/// Largest `| |front| − 1 |`.
pub const FRONT_LENGTH_TOLERANCE: f64 = 0.01;

fn check_front(front: Option<[f64; 3]>, p: &mut Problems) {
    let Some(f) = front else { return };
    let length = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    if !(f.iter().all(|v| v.is_finite())
        && (length - 1.0).abs() <= FRONT_LENGTH_TOLERANCE
        && f[1].abs() <= FRONT_MAX_TILT)
    {
        p.push(
            ProblemKind::Front,
            None,
            "front".into(),
            format!(
                "the booth's front must be a horizontal unit vector [x, 0, z] (world, the direction the customer faces; +Z is [0, 0, 1]), got {f:?} (length {length:.3}, y {:.3})",
                f[1]
            ),
        );
    }
}

fn check_floor(f: &Floor, p: &mut Problems) {
    if !f.height.is_finite() {
        p.push(
            ProblemKind::Floor,
            None,
            "floor.height".into(),
            format!("floor height must be finite (m), got {}", f.height),
        );
    }
    if !(f.tolerance.is_finite() && f.tolerance > 0.0) {
        p.push(
            ProblemKind::Floor,
            None,
            "floor.tolerance".into(),
            format!(
                "floor tolerance must be > 0 m and finite, got {}",
                f.tolerance
            ),
        );
    }
}

fn check_camera(i: usize, cam: &Camera, volume_centre: Option<DVec3>, p: &mut Problems) {
    let id = Some(cam.id);
    let field = |name: &str| format!("cameras[{i}].{name}");
    for (name, v) in [("width", cam.width), ("height", cam.height)] {
        if v == 0 {
            p.push(
                ProblemKind::ImageSize,
                id,
                field(name),
                format!("image {name} must be > 0 px, got 0"),
            );
        }
    }
    for (name, v) in [("fx", cam.fx), ("fy", cam.fy)] {
        if !(v.is_finite() && v > 0.0) {
            p.push(
                ProblemKind::FocalLength,
                id,
                field(name),
                format!("focal length must be > 0 px and finite, got {v}"),
            );
        }
    }
    for (name, v, size) in [("cx", cam.cx, cam.width), ("cy", cam.cy, cam.height)] {
        // A zero-size image is already reported; do not report its principal point too.
        if size > 0 && !(v.is_finite() && v >= 0.0 && v < f64::from(size)) {
            p.push(
                ProblemKind::PrincipalPoint,
                id,
                field(name),
                format!("principal point must lie in the image, [0, {size}) px, got {v}"),
            );
        }
    }
    if let Some(d) = &cam.distortion {
        for (name, v) in [
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
        ] {
            if !v.is_finite() {
                p.push(
                    ProblemKind::Distortion,
                    id,
                    field(&format!("distortion.{name}")),
                    format!("distortion coefficient must be finite, got {v}"),
                );
            }
        }
    }
    if !(cam.depth_scale.is_finite() && cam.depth_scale > 0.0) {
        p.push(
            ProblemKind::DepthScale,
            id,
            field("depth_scale"),
            format!(
                "depth_scale (stored units per metre) must be > 0 and finite, got {}",
                cam.depth_scale
            ),
        );
    }
    check_depth_range(cam, &field, p);
    match RigidTransform::from_rows(&cam.camera_to_world) {
        Err(e) => p.push(
            ProblemKind::NotRigid,
            id,
            field("camera_to_world"),
            format!("{e}; expected a row-major 4×4 rigid transform (orthonormal rotation, det +1, last row 0 0 0 1)"),
        ),
        Ok(camera_to_world) => {
            if let Some(c_world) = volume_centre {
                let c_camera = camera_to_world.inverse().apply_point_f64(c_world);
                if c_camera.z <= 0.0 {
                    p.push(
                        ProblemKind::FacesAwayFromVolume,
                        id,
                        field("camera_to_world"),
                        format!(
                            "the camera looks away from the booth: the volume centre {:?} m is at z = {:.3} m in the camera frame, expected z > 0 (the third rotation column is the viewing direction)",
                            c_world.to_array(),
                            c_camera.z
                        ),
                    );
                }
            }
        }
    }
    check_sensor(
        &cam.sensor,
        cam.id,
        &|name: &str| field(&format!("sensor.{name}")),
        p,
    );
}

fn check_depth_range(cam: &Camera, field: &dyn Fn(&str) -> String, p: &mut Problems) {
    let id = Some(cam.id);
    let min_ok = cam.depth_min.is_finite() && cam.depth_min > 0.0;
    let max_ok = cam.depth_max.is_finite();
    if !min_ok {
        p.push(
            ProblemKind::DepthRange,
            id,
            field("depth_min"),
            format!("depth_min must be > 0 m and finite, got {}", cam.depth_min),
        );
    }
    if !max_ok {
        p.push(
            ProblemKind::DepthRange,
            id,
            field("depth_max"),
            format!("depth_max must be finite (m), got {}", cam.depth_max),
        );
    }
    if min_ok && max_ok && cam.depth_min >= cam.depth_max {
        p.push(
            ProblemKind::DepthRange,
            id,
            field("depth_min"),
            format!(
                "depth_min ({} m) must be less than depth_max ({} m)",
                cam.depth_min, cam.depth_max
            ),
        );
    }
}

fn check_sensor(s: &SensorModel, camera: u16, field: &dyn Fn(&str) -> String, p: &mut Problems) {
    let id = Some(camera);
    let mut non_negative = |name: &str, v: f64, unit: &str| {
        if !(v.is_finite() && v >= 0.0) {
            p.push(
                ProblemKind::SensorModel,
                id,
                field(name),
                format!("must be ≥ 0{unit} and finite, got {v}"),
            );
        }
    };
    non_negative("axial_noise.a", s.axial_noise.a, " m");
    non_negative("axial_noise.b", s.axial_noise.b, " 1/m");
    non_negative("axial_noise.z0", s.axial_noise.z0, " m");
    non_negative("lateral_jitter_px", s.lateral_jitter_px, " px");
    if let Some(e) = &s.extrinsic_error {
        non_negative("extrinsic_error.rotation_deg", e.rotation_deg, "°");
        non_negative("extrinsic_error.translation", e.translation, " m");
    }
    let mut in_range = |name: &str, v: f64, lo: f64, hi: f64, what: &str| {
        if !(v.is_finite() && v >= lo && v <= hi) {
            p.push(
                ProblemKind::SensorModel,
                id,
                field(name),
                format!("{what} must be in [{lo}, {hi}], got {v}"),
            );
        }
    };
    in_range(
        "grazing_dropout_deg",
        s.grazing_dropout_deg,
        0.0,
        90.0,
        "grazing angle (°)",
    );
    in_range(
        "flying_pixel_prob",
        s.flying_pixel_prob,
        0.0,
        1.0,
        "probability",
    );
    in_range("missing_fraction", s.missing_fraction, 0.0, 1.0, "fraction");
    if let Some(d) = &s.disparity {
        let mut positive = |name: &str, v: f64, unit: &str| {
            if !(v.is_finite() && v > 0.0) {
                p.push(
                    ProblemKind::SensorModel,
                    id,
                    field(name),
                    format!("must be > 0{unit} and finite, got {v}"),
                );
            }
        };
        positive("disparity.baseline", d.baseline, " m");
        positive("disparity.subpixel", d.subpixel, " steps per px");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::booth::booth6;

    #[test]
    fn booth6_is_valid_at_all_resolutions() {
        for (w, h) in [(640, 480), (320, 240), (160, 120)] {
            assert_eq!(booth6(w, h).validate(), vec![], "{w}x{h}");
        }
    }

    #[test]
    fn camera_turned_round_faces_away() {
        let mut rig = booth6(640, 480);
        // Negate the camera's x and z axes (rotation columns 0 and 2): a
        // rotation by 180° about its own y axis, still rigid, now facing out.
        let m = &mut rig.cameras[4].camera_to_world;
        for row in m.iter_mut().take(3) {
            row[0] = -row[0];
            row[2] = -row[2];
        }
        let problems = rig.validate();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].kind, ProblemKind::FacesAwayFromVolume);
        assert_eq!(problems[0].camera, Some(4));
        assert_eq!(problems[0].field, "cameras[4].camera_to_world");
    }
}
