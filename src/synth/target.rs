//! The calibration ball in the simulated booth: the ball on its stick, held
//! by a hand, at scripted positions, ray-cast exactly
//! ([`super::analytic::render_view`]) and passed through every camera's
//! sensor model ([`super::sensor::simulate_analytic_depth_m`]), optionally
//! with corrupted pixels, and recorded as a session with the ground truth
//! beside it.
//!
//! **The prop** ([`HeldBall`], world frame, m): the ball (sphere, centre and
//! radius); the stick, a capsule of radius [`STICK_RADIUS_M`] from the
//! ball's surface out along `stick_direction` for [`STICK_LENGTH_M`]; the
//! hand, a sphere of radius [`HAND_RADIUS_M`] around the stick 85 % of the
//! way down; the forearm, a capsule of radius [`FOREARM_RADIUS_M`] from the
//! hand 0.3 m further out and 0.1 m down. The stick leans
//! [`STICK_TILT_DEG`] from the vertical, away from the booth axis, more for
//! low positions so that its end stays 0.15 m above the floor. The floor
//! is the plane y = 0.
//!
//! **Who holds it where** ([`held_at`]): the operator aims at a planned
//! centre and misses by a seeded error, each axis `~ N(0, hold_sigma_m²)`.
//!
//! **Corruption** ([`corrupt`]): after the sensor model, each pixel is
//! missing with probability `missing` and otherwise, with probability
//! `outliers / (1 − missing)`, replaced by a depth uniform in the camera's
//! range, so that `outliers` of all pixels are outliers.
//!
//! **Sessions** ([`write_target_session`]): one shot per held ball, rendered
//! with the true rig, recorded with the rig the booth believes it has;
//!
//! ```text
//! SESSION/session.json, cam0/…      the recorded session
//! SESSION/ground_truth/rig.json     the true calibration
//! SESSION/ground_truth/target.json  per shot the true ball centre (m, world) and radius
//! ```

use super::analytic::{Scene, Shape, render_view};
use super::raster::{SynthError, depth_to_raw};
use super::scan::ScanError;
use super::sensor::{SensorStream, apply_sensor_analytic, sensor_rng};
use crate::calib::{CalibError, Camera, Rig};
use crate::io::atomic::{create_private_dir, write_atomic};
use crate::io::depth_png::DepthImage;
use crate::io::session::{GROUND_TRUTH_DIR, Manifest, SessionStatus, SessionWriter, ShotFrame};
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Radius of the stick (m).
pub const STICK_RADIUS_M: f64 = 0.0125;
/// Length of the stick below the ball (m).
pub const STICK_LENGTH_M: f64 = 0.9;
/// Radius of the hand holding the stick (m).
pub const HAND_RADIUS_M: f64 = 0.045;
/// Radius of the forearm (m).
pub const FOREARM_RADIUS_M: f64 = 0.04;
/// Lean of the stick from the vertical (degrees) where the floor allows.
pub const STICK_TILT_DEG: f64 = 30.0;

/// The ball on its stick (module docs), world frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeldBall {
    /// The ball's centre.
    pub centre: DVec3,
    /// The ball's radius.
    pub radius: f64,
    /// Unit direction of the stick from the ball (down and outward).
    pub stick_direction: DVec3,
}

impl HeldBall {
    /// The ball at `centre`, its stick leaning away from the booth axis
    /// towards azimuth `out_azimuth_deg` (degrees from +Z towards +X), at
    /// [`STICK_TILT_DEG`] from the vertical or more so that its end stays
    /// 0.15 m above the floor.
    pub fn new(centre: DVec3, radius: f64, out_azimuth_deg: f64) -> HeldBall {
        let (s, c) = out_azimuth_deg.to_radians().sin_cos();
        let out = DVec3::new(s, 0.0, c);
        let reach = radius + STICK_LENGTH_M;
        let max_drop = ((centre.y - 0.15) / reach).clamp(0.0, 1.0);
        let tilt = STICK_TILT_DEG.to_radians().max(max_drop.acos());
        HeldBall {
            centre,
            radius,
            stick_direction: (out * tilt.sin() - DVec3::Y * tilt.cos()).normalize(),
        }
    }

    /// The prop's shapes and the floor (module docs).
    pub fn scene(&self) -> Scene {
        let d = self.stick_direction;
        let start = self.centre + d * (self.radius - STICK_RADIUS_M);
        let end = self.centre + d * (self.radius + STICK_LENGTH_M);
        let hand = self.centre + d * (self.radius + 0.85 * STICK_LENGTH_M);
        let out = DVec3::new(d.x, 0.0, d.z).normalize_or(DVec3::X);
        let elbow = hand + out * 0.3 - DVec3::Y * 0.1;
        Scene {
            shapes: vec![
                Shape::Plane {
                    point: DVec3::ZERO,
                    normal: DVec3::Y,
                },
                Shape::Sphere {
                    center: self.centre,
                    radius: self.radius,
                },
                Shape::Capsule {
                    a: start,
                    b: end,
                    radius: STICK_RADIUS_M,
                },
                Shape::Sphere {
                    center: hand,
                    radius: HAND_RADIUS_M,
                },
                Shape::Capsule {
                    a: hand,
                    b: elbow,
                    radius: FOREARM_RADIUS_M,
                },
            ],
        }
    }
}

/// Where the operator holds the ball when asked for `planned` (world, m):
/// `planned` plus a seeded error, each axis `~ N(0, hold_sigma_m²)`, the
/// stick leaning outward from the booth axis (for a position on the axis:
/// towards a seeded azimuth).
pub fn held_at(planned: DVec3, radius: f64, hold_sigma_m: f64, seed: u64) -> HeldBall {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let e = DVec3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    ) * hold_sigma_m;
    let centre = planned + e;
    let horizontal = (centre.x * centre.x + centre.z * centre.z).sqrt();
    let azimuth = if horizontal > 0.05 {
        centre.x.atan2(centre.z).to_degrees()
    } else {
        rng.random_range(0.0..360.0)
    };
    HeldBall::new(centre, radius, azimuth)
}

/// Pixel corruption after the sensor model (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Corruption {
    /// Fraction of all pixels replaced by a random depth.
    pub outliers: f64,
    /// Fraction of all pixels missing (0).
    pub missing: f64,
}

/// Corrupts `image` of `camera` in place (module docs), seeded by `seed` and
/// the camera id. Fails when the fractions are not in [0, 1] or sum above 1.
pub fn corrupt(
    image: &mut DepthImage,
    camera: &Camera,
    corruption: &Corruption,
    seed: u64,
) -> Result<(), SynthError> {
    let (o, m) = (corruption.outliers, corruption.missing);
    for (field, value) in [("outliers", o), ("missing", m)] {
        if !(0.0..=1.0).contains(&value) {
            return Err(SynthError::SensorParameter {
                camera: camera.id,
                field,
                value,
                expected: "a fraction in [0, 1]",
            });
        }
    }
    if o + m > 1.0 {
        return Err(SynthError::SensorParameter {
            camera: camera.id,
            field: "outliers",
            value: o,
            expected: "outliers + missing ≤ 1",
        });
    }
    if o == 0.0 && m == 0.0 {
        return Ok(());
    }
    // Its own stream of the missing-pixel generator, so that the sensor
    // model's own draws are untouched.
    let mut rng = sensor_rng(
        seed ^ 0xC022_u64.rotate_left(48),
        camera.id,
        SensorStream::Missing,
    );
    for d in &mut image.data {
        let u: f64 = rng.random();
        if u < m {
            *d = 0;
        } else if u < m + o {
            let z = rng.random_range(camera.depth_min..=camera.depth_max);
            *d = depth_to_raw(z, camera);
        }
    }
    Ok(())
}

/// One camera looking at `ball` (`None`: the empty booth): exact ray
/// casting, then the sensor model when `sensor` (seeded by `seed` and the
/// camera id), then `corruption`.
pub fn render_ball_view(
    ball: Option<&HeldBall>,
    camera: &Camera,
    seed: u64,
    sensor: bool,
    corruption: &Corruption,
) -> Result<DepthImage, SynthError> {
    let scene = match ball {
        Some(b) => b.scene(),
        None => Scene {
            shapes: vec![Shape::Plane {
                point: DVec3::ZERO,
                normal: DVec3::Y,
            }],
        },
    };
    let view = render_view(camera, &scene).map_err(|source| SynthError::NotRigid {
        camera: camera.id,
        source: CalibError::NotRigid {
            camera: camera.id,
            source,
        },
    })?;
    let mut image = if sensor {
        apply_sensor_analytic(&view, camera, seed)?
    } else {
        DepthImage {
            width: view.width,
            height: view.height,
            data: view
                .depth_m
                .iter()
                .map(|&z| depth_to_raw(f64::from(z), camera))
                .collect(),
        }
    };
    corrupt(&mut image, camera, corruption, seed)?;
    Ok(image)
}

/// [`render_ball_view`] for every camera of `rig`, in rig order (rayon over
/// cameras).
pub fn render_ball(
    ball: &HeldBall,
    rig: &Rig,
    seed: u64,
    sensor: bool,
    corruption: &Corruption,
) -> Result<Vec<DepthImage>, SynthError> {
    rig.cameras
        .par_iter()
        .map(|camera| render_ball_view(Some(ball), camera, seed, sensor, corruption))
        .collect()
}

/// What `ground_truth/target.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetTruth {
    /// Per shot, the ball as it was held (`None`: not in the booth).
    pub shots: Vec<Option<HeldBall>>,
}

/// How to render a target session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetSessionOptions {
    /// Seed of the sensor noise (shot `i` uses `seed + 0x1000·i`).
    pub seed: u64,
    /// Apply the sensor models (else exact depth in the camera's units).
    pub sensor: bool,
    /// Pixel corruption after the sensor model.
    pub corruption: Corruption,
}

/// Records one shot per `balls[i]` into a new session `dir` (module docs):
/// rendered with `true_rig`, recorded with `recorded_rig` (same cameras;
/// e.g. [`super::sensor::perturb_rig`] of the true rig). Returns the
/// manifest.
pub fn write_target_session(
    dir: &Path,
    id: &str,
    true_rig: &Rig,
    recorded_rig: &Rig,
    balls: &[HeldBall],
    options: &TargetSessionOptions,
) -> Result<Manifest, ScanError> {
    let mut writer = SessionWriter::create(dir, recorded_rig, id)?;
    for (shot, ball) in balls.iter().enumerate() {
        let seed = options.seed.wrapping_add(0x1000 * shot as u64);
        let images = render_ball(ball, true_rig, seed, options.sensor, &options.corruption)?;
        let t0 = 1_000_000_000 + shot as u64 * 1_000_000_000;
        let frames: Vec<ShotFrame<'_>> = true_rig
            .cameras
            .iter()
            .zip(&images)
            .enumerate()
            .map(|(k, (camera, depth))| ShotFrame {
                camera: camera.id,
                depth,
                color: None,
                timestamp_ns: t0 + k as u64 * 100_000,
            })
            .collect();
        writer.add_shot(&frames)?;
    }
    let held: Vec<Option<HeldBall>> = balls.iter().copied().map(Some).collect();
    write_target_truth(dir, true_rig, &held)?;
    Ok(writer.finish(SessionStatus::Complete)?)
}

/// Writes `ground_truth/rig.json` and `ground_truth/target.json` into the
/// session folder `dir`.
pub fn write_target_truth(
    dir: &Path,
    true_rig: &Rig,
    balls: &[Option<HeldBall>],
) -> Result<(), ScanError> {
    let truth = dir.join(GROUND_TRUTH_DIR);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ScanError::Io { path, source }
    };
    if !truth.is_dir() {
        create_private_dir(&truth).map_err(io(&truth))?;
    }
    let rig_file = truth.join("rig.json");
    write_atomic(&rig_file, true_rig.to_json_pretty()?.as_bytes()).map_err(io(&rig_file))?;
    let file = truth.join("target.json");
    let text = serde_json::to_string_pretty(&TargetTruth {
        shots: balls.to_vec(),
    })
    .map_err(|e| ScanError::Io {
        path: file.clone(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(&file, text.as_bytes()).map_err(io(&file))
}
