//! Synthetic sessions of the empty booth, healthy or with one camera broken,
//! for tests and operator training (`scanbooth synth session --empty
//! [--break …]`).
//!
//! The frames are always rendered with the *true* rig (the floor square of
//! [`ScanOptions::floor_half_size`] and nothing else, through each camera's
//! sensor model); the session records the rig a booth would have if one
//! camera were broken ([`break_rig`]), and `ground_truth/rig.json` keeps the
//! true one. The breaks are the common real failures:
//!
//! - [`RigBreak::Missing`]: the camera delivers nothing (unplugged): the
//!   session has no frame of it (every shot lists it as `missing`);
//! - [`RigBreak::DepthScale`]: the rig's `depth_scale` of the camera is
//!   multiplied by `factor` (×10: the rig says 0.1 mm units where the
//!   camera reports 1 mm);
//! - [`RigBreak::Rotate`]: the rig's pose of the camera is rotated by
//!   `degrees` about the horizontal axis through the camera centre that is
//!   perpendicular to its viewing direction (a knocked camera pitched up or
//!   down; the floor then looks tilted by exactly `degrees`).

use std::path::Path;

use glam::{DMat3, DVec3};

use super::HealthError;
use crate::calib::Rig;
use crate::geom::{RigidTransform, TriMesh};
use crate::io::atomic::{create_private_dir, write_atomic};
use crate::io::session::{GROUND_TRUTH_DIR, Manifest, SessionStatus, SessionWriter, ShotFrame};
use crate::synth::scan::{ScanError, ScanOptions, render_shot, with_floor};
use crate::synth::sensor::perturb_rig;

/// One broken camera (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigBreak {
    /// The camera's frames are missing.
    Missing {
        /// Camera id.
        camera: u16,
    },
    /// The recorded `depth_scale` is the true one times `factor`.
    DepthScale {
        /// Camera id.
        camera: u16,
        /// Multiplier of the recorded `depth_scale` (positive).
        factor: f64,
    },
    /// The recorded pose is rotated about the camera centre (module docs).
    Rotate {
        /// Camera id.
        camera: u16,
        /// Angle (degrees; positive pitches the view up).
        degrees: f64,
    },
}

impl RigBreak {
    /// The broken camera.
    pub fn camera(&self) -> u16 {
        match *self {
            RigBreak::Missing { camera }
            | RigBreak::DepthScale { camera, .. }
            | RigBreak::Rotate { camera, .. } => camera,
        }
    }
}

const BREAK_SYNTAX: &str =
    "expected missing:CAM, scale:CAM*FACTOR, scale:CAM/FACTOR or rotate:CAM@DEGREES";

/// Parses `missing:K`, `scale:K*F` / `scale:K/F` (the recorded
/// `depth_scale` multiplied / divided by `F > 0`) or `rotate:K@DEG`.
pub fn parse_break(text: &str) -> Result<RigBreak, HealthError> {
    let bad = |reason: &str| HealthError::BadBreak {
        text: text.to_string(),
        reason: reason.to_string(),
    };
    let (kind, rest) = text.split_once(':').ok_or_else(|| bad(BREAK_SYNTAX))?;
    let camera = |s: &str| s.trim().parse::<u16>().map_err(|_| bad(BREAK_SYNTAX));
    let number = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(BREAK_SYNTAX))
    };
    match kind {
        "missing" => Ok(RigBreak::Missing {
            camera: camera(rest)?,
        }),
        "scale" => {
            let (cam, factor) = if let Some((c, f)) = rest.split_once('*') {
                (camera(c)?, number(f)?)
            } else if let Some((c, f)) = rest.split_once('/') {
                (camera(c)?, 1.0 / number(f)?)
            } else {
                return Err(bad(BREAK_SYNTAX));
            };
            if !(factor.is_finite() && factor > 0.0) {
                return Err(bad("the scale factor must be a positive number"));
            }
            Ok(RigBreak::DepthScale {
                camera: cam,
                factor,
            })
        }
        "rotate" => {
            let (c, d) = rest.split_once('@').ok_or_else(|| bad(BREAK_SYNTAX))?;
            Ok(RigBreak::Rotate {
                camera: camera(c)?,
                degrees: number(d)?,
            })
        }
        _ => Err(bad(BREAK_SYNTAX)),
    }
}

/// The rig `rig` with the camera of `brk` broken (module docs; a missing
/// camera leaves the rig unchanged). Errors when the camera is not in the
/// rig or its pose is not rigid.
pub fn break_rig(rig: &Rig, brk: &RigBreak) -> Result<Rig, HealthError> {
    let id = brk.camera();
    let mut out = rig.clone();
    let Some(camera) = out.cameras.iter_mut().find(|c| c.id == id) else {
        return Err(HealthError::BadBreak {
            text: format!("{brk:?}"),
            reason: format!(
                "camera {id} is not in rig `{}` (its cameras: {:?})",
                rig.name,
                rig.camera_ids()
            ),
        });
    };
    match *brk {
        RigBreak::Missing { .. } => {}
        RigBreak::DepthScale { factor, .. } => camera.depth_scale *= factor,
        RigBreak::Rotate { degrees, .. } => {
            let pose = camera.camera_to_world()?;
            let view = pose.rotation * DVec3::Z;
            let horizontal = DVec3::new(view.x, 0.0, view.z);
            // Pitch axis: horizontal, perpendicular to the view (world X
            // for a camera looking straight down).
            let axis = if horizontal.length() > 1e-6 {
                horizontal.normalize().cross(DVec3::Y)
            } else {
                DVec3::X
            };
            let rotated = RigidTransform::new(
                DMat3::from_axis_angle(axis, degrees.to_radians()) * pose.rotation,
                pose.translation,
            );
            camera.camera_to_world = rotated.to_rows();
        }
    }
    Ok(out)
}

/// Records the empty booth seen by `true_rig` into the new session folder
/// `dir` (module docs), with camera `brk` broken when given, and returns
/// the final manifest (its `rig` is the recorded, broken one).
/// `options.seed` seeds the sensor noise; there are `options.shots` shots
/// `options.shot_interval_ns` apart.
pub fn write_empty_booth_session(
    dir: &Path,
    id: &str,
    true_rig: &Rig,
    brk: Option<&RigBreak>,
    options: &ScanOptions,
) -> Result<Manifest, HealthError> {
    let mut recorded = perturb_rig(true_rig, options.seed)?;
    if let Some(brk) = brk {
        recorded = break_rig(&recorded, brk)?;
    }
    let missing = match brk {
        Some(RigBreak::Missing { camera }) => Some(*camera),
        _ => None,
    };
    let scene = with_floor(
        &TriMesh::new(Vec::new(), Vec::new()),
        options.floor_half_size,
    );
    let mut writer = SessionWriter::create(dir, &recorded, id)?;
    for shot in 0..options.shots {
        let seed = options.seed.wrapping_add(0x1000 * shot as u64);
        let images = render_shot(&scene, true_rig, seed, options.sensor)?;
        let t0 = 1_000_000_000 + shot as u64 * options.shot_interval_ns;
        let frames: Vec<ShotFrame<'_>> = true_rig
            .cameras
            .iter()
            .zip(&images)
            .enumerate()
            .filter(|(_, (camera, _))| Some(camera.id) != missing)
            .map(|(k, (camera, depth))| ShotFrame {
                camera: camera.id,
                depth,
                color: None,
                // Cameras triggered 0.1 ms apart, as in synth::scan.
                timestamp_ns: t0 + k as u64 * 100_000,
            })
            .collect();
        writer.add_shot(&frames)?;
    }
    let truth = dir.join(GROUND_TRUTH_DIR);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| HealthError::Scan(ScanError::Io { path, source })
    };
    create_private_dir(&truth).map_err(io(&truth))?;
    let rig_file = truth.join("rig.json");
    let text = true_rig
        .to_json_pretty()
        .map_err(|e| HealthError::Scan(ScanError::Calib(e)))?;
    write_atomic(&rig_file, text.as_bytes()).map_err(io(&rig_file))?;
    Ok(writer.finish(SessionStatus::Complete)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::booth::booth6;

    #[test]
    fn break_specs_parse_and_bad_ones_name_the_syntax() {
        assert_eq!(
            parse_break("missing:3").unwrap(),
            RigBreak::Missing { camera: 3 }
        );
        assert_eq!(
            parse_break("scale:2*10").unwrap(),
            RigBreak::DepthScale {
                camera: 2,
                factor: 10.0
            }
        );
        assert_eq!(
            parse_break("scale:2/5").unwrap(),
            RigBreak::DepthScale {
                camera: 2,
                factor: 0.2
            }
        );
        assert_eq!(
            parse_break("rotate:4@5").unwrap(),
            RigBreak::Rotate {
                camera: 4,
                degrees: 5.0
            }
        );
        for bad in [
            "",
            "missing",
            "scale:2",
            "scale:2*0",
            "rotate:1",
            "spin:1@5",
            "missing:x",
        ] {
            let err = parse_break(bad).unwrap_err().to_string();
            assert!(
                err.contains("--break") && (err.contains("expected") || err.contains("positive")),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn a_rotation_break_tilts_the_floor_normal_by_its_angle_and_keeps_the_centre() {
        let rig = booth6(80, 60);
        let broken = break_rig(
            &rig,
            &RigBreak::Rotate {
                camera: 3,
                degrees: 5.0,
            },
        )
        .unwrap();
        let before = rig.cameras[3].camera_to_world().unwrap();
        let after = broken.cameras[3].camera_to_world().unwrap();
        assert!((after.translation - before.translation).length() < 1e-12);
        let angle = before.inverse().compose(&after).rotation_angle();
        assert!((angle.to_degrees() - 5.0).abs() < 1e-9);
        // The world's up direction seen from the camera moves by 5°.
        let up_before = before.rotation.transpose() * DVec3::Y;
        let up_after = after.rotation.transpose() * DVec3::Y;
        let tilt = up_before.angle_between(up_after).to_degrees();
        assert!((tilt - 5.0).abs() < 1e-9, "{tilt}");
        // Other cameras untouched.
        assert_eq!(broken.cameras[2], rig.cameras[2]);
        let err = break_rig(&rig, &RigBreak::Missing { camera: 9 })
            .unwrap_err()
            .to_string();
        assert!(err.contains("camera 9 is not in rig"), "{err}");
    }
}
