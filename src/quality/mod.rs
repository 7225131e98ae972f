//! The capture quality gate: after every shot, before the customer leaves,
//! tell the operator whether to retake, and why, in words for a booth
//! operator. docs/quality.md is the operator's version of this.
//!
//! Inputs: the rig (the recorded calibration), the depth images of the shot
//! (rig order, `None` for a camera without a usable frame), optionally the
//! images of a consecutive shot (for "standing still"), and the merged cloud
//! of the shot (world m, booth frame: floor y = 0, +Y up).
//!
//! "Body pixels" of a camera are the pixels with a depth inside the camera's
//! range whose world point lies inside the booth volume and above the floor
//! band (`floor.height + floor.tolerance`): the person, nothing else.
//!
//! The four checks ([`CheckId`]) and their thresholds (all in
//! [`QualityOptions`], defaults measured on the synthetic booth,
//! `booth6(320, 240)` with the Kinect-v1 sensor model; tests/quality.rs):
//!
//! - **body in view** ([`inside`]): the feet are seen (the lowest body point
//!   within [`QualityOptions::feet_band_m`] = 0.15 m of the floor: feet and
//!   ankles are 6-10 cm high, so a higher lowest point means the feet are
//!   cut off or the customer stands on something); the head is seen (the
//!   highest body point at least [`QualityOptions::head_margin_m`] = 0.05 m
//!   below the volume's top: points above the top are cropped, so a top at
//!   the face means the head was cut off; and the highest body point is not
//!   at an image border of the camera that sees it — within
//!   [`QualityOptions::border_px`] = 2 px of the edge and
//!   [`QualityOptions::border_top_tolerance_m`] = 0.02 m of the top — which
//!   would mean the head leaves that camera's field of view); and the body
//!   does not pile up at a side face of the volume (more than
//!   [`QualityOptions::side_fraction`] = 0.2 % of the merged points within
//!   [`QualityOptions::side_band_m`] = 0.02 m of a vertical face);
//! - **cameras clear** ([`blocked`]): every camera has a frame, and sees at
//!   least [`QualityOptions::blocked_ratio`] = 0.35 of the median body-pixel
//!   count of the other cameras (measured: healthy cameras see 0.57-2.17 of
//!   the median; a 12 cm box 18 cm in front of a lens leaves 0.07), and
//!   has no more than [`QualityOptions::near_fraction`] = 5 % of its pixels
//!   nearer than [`QualityOptions::near_m`] = 0.5 m (nothing belongs that
//!   close to a lens mounted 1.5 m from the customer);
//! - **standing still** ([`still`]): per camera, the trimmed mean |Δdepth|
//!   (smallest 90 %) over pixels that are body pixels in both shots is at
//!   most [`QualityOptions::still_mean_m`] = 6 mm (the largest over cameras
//!   counts). The noise floor measured on a static synthetic person is
//!   2.9-3.6 mm (two independent Kinect-v1 noise draws, booth6 320×240); a
//!   2.5 cm step sideways gives 9.9-19.1 mm. The median is useless here:
//!   the sensor's depth steps (about 14 mm at 1.5 m) make it exactly 0 for
//!   a still person. Cameras with fewer than
//!   [`QualityOptions::still_min_pixels`] = 300 common pixels are not
//!   compared. Without a second shot the check is [`Verdict::NotChecked`];
//! - **arms away** ([`arms`]): horizontal slices of the merged cloud at
//!   55, 60, 65 and 70 % of the body's top height (waist to chest),
//!   ±1 cm thick, clustered in the floor plane (single linkage,
//!   [`QualityOptions::arm_link_m`] = 2.5 cm); the largest cluster is the
//!   torso, clusters on each side of it (along the torso's widest axis) are
//!   arms; each arm's gap to the torso is its best over the slices, and both
//!   gaps must reach [`QualityOptions::arm_gap_m`] = 8 cm (measured: the
//!   booth's A-pose gives 35 cm and more, arms hanging straight down 48 /
//!   53 mm: the waist's own hollow).
//!
//! A failed check is not an error: [`check_shot`] returns the verdicts, and
//! errors only when its inputs do not fit together (an image count or size
//! that differs from the rig, a camera pose that is not rigid). A check that
//! could not run is [`Verdict::NotChecked`] with its reason as the message,
//! and is listed in [`QualityReport::not_checked`]: never a pass. [`text`]
//! writes the verdicts for a terminal.

pub mod arms;
pub mod blocked;
pub mod inside;
pub mod pixels;
pub mod still;
pub mod text;

use serde::{Deserialize, Serialize};

use crate::calib::Rig;
use crate::error::{Classify, ErrorClass};
use crate::geom::PointCloud;
use crate::io::depth_png::DepthImage;
use crate::io::session::Session;

pub use pixels::{CameraPixels, camera_pixels};

/// Errors of the quality gate: the inputs do not fit together.
#[derive(Debug, thiserror::Error)]
pub enum QualityError {
    /// The number of images differs from the rig's cameras.
    #[error(
        "{what}: {images} images for a rig of {cameras} cameras: expected one per camera, in rig order"
    )]
    ImageCount {
        /// Which shot (`shot`, `other shot`).
        what: &'static str,
        /// Images given.
        images: usize,
        /// Cameras in the rig.
        cameras: usize,
    },
    /// An image's size differs from its camera's calibration.
    #[error(
        "camera {camera}: image {width}x{height} differs from the calibrated {expected_width}x{expected_height}"
    )]
    ImageSize {
        /// Camera id.
        camera: u16,
        /// Image width (px).
        width: u32,
        /// Image height (px).
        height: u32,
        /// Calibrated width (px).
        expected_width: u32,
        /// Calibrated height (px).
        expected_height: u32,
    },
    /// A camera's `camera_to_world` is not rigid.
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
}

impl Classify for QualityError {
    fn class(&self) -> ErrorClass {
        match self {
            QualityError::Calib(e) => e.class(),
            QualityError::ImageCount { .. } | QualityError::ImageSize { .. } => {
                ErrorClass::BadInput
            }
        }
    }
}

/// Thresholds of the gate (module docs say where each default comes from).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityOptions {
    /// Highest acceptable lowest body point above the floor (m).
    pub feet_band_m: f64,
    /// Smallest gap between the body's top and the volume's top (m).
    pub head_margin_m: f64,
    /// Width of the image frame counted as border (px).
    pub border_px: u32,
    /// A border pixel within this of the body's top (m) means the head
    /// leaves that camera's view.
    pub border_top_tolerance_m: f64,
    /// Band along each vertical face of the volume (m).
    pub side_band_m: f64,
    /// Largest fraction of merged points inside a side band.
    pub side_fraction: f64,
    /// Smallest body-pixel count relative to the other cameras' median.
    pub blocked_ratio: f64,
    /// Depth below which a pixel is "near the lens" (m).
    pub near_m: f64,
    /// Largest fraction of an image's pixels near the lens.
    pub near_fraction: f64,
    /// Largest per-camera trimmed mean |Δdepth| between two shots (m).
    pub still_mean_m: f64,
    /// Fewest pixels common to both shots for a camera to be compared.
    pub still_min_pixels: usize,
    /// Slice heights as fractions of the body's top height.
    pub arm_slices: Vec<f64>,
    /// Half thickness of a slice (m).
    pub arm_slice_half_m: f64,
    /// Single-linkage distance of the slice clustering (m).
    pub arm_link_m: f64,
    /// Smallest gap between each arm and the torso (m).
    pub arm_gap_m: f64,
    /// Fewest points of a cluster that counts as an arm.
    pub arm_min_points: usize,
}

impl Default for QualityOptions {
    fn default() -> Self {
        QualityOptions {
            feet_band_m: 0.15,
            head_margin_m: 0.05,
            border_px: 2,
            border_top_tolerance_m: 0.02,
            side_band_m: 0.02,
            side_fraction: 0.002,
            blocked_ratio: 0.35,
            near_m: 0.5,
            near_fraction: 0.05,
            still_mean_m: 0.006,
            still_min_pixels: 300,
            arm_slices: vec![0.55, 0.60, 0.65, 0.70],
            arm_slice_half_m: 0.01,
            arm_link_m: 0.025,
            arm_gap_m: 0.08,
            arm_min_points: 6,
        }
    }
}

/// Which check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckId {
    /// Head and feet seen, body not at a side of the volume.
    BodyInView,
    /// Every camera has a frame and a clear view.
    CamerasClear,
    /// Two consecutive shots agree.
    StandingStill,
    /// Both arms away from the torso.
    ArmsAway,
}

impl CheckId {
    /// The operator's name of the check.
    pub fn title(self) -> &'static str {
        match self {
            CheckId::BodyInView => "whole body in view",
            CheckId::CamerasClear => "no camera blocked",
            CheckId::StandingStill => "standing still",
            CheckId::ArmsAway => "arms away from the body",
        }
    }
}

/// A check's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Fine.
    Pass,
    /// Retake.
    Fail,
    /// Could not be checked (no second shot); not a failure.
    NotChecked,
}

/// One measured figure of a check against its threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// What was measured (`lowest body point above the floor`).
    pub name: String,
    /// The value, in `unit`.
    pub value: f64,
    /// The threshold, in `unit`.
    pub threshold: f64,
    /// `mm`, `%`, `ratio`.
    pub unit: String,
    /// Whether this figure is within its threshold.
    pub ok: bool,
}

/// One check of the gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// Which check.
    pub id: CheckId,
    /// Its verdict.
    pub verdict: Verdict,
    /// One line for the operator: what was found.
    pub message: String,
    /// What to do (the retake message); `None` unless the check failed.
    pub retake: Option<String>,
    /// The measured figures and thresholds.
    pub figures: Vec<Figure>,
}

/// The verdicts of one shot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityReport {
    /// Every check, in [`CheckId`] order.
    pub checks: Vec<Check>,
    /// True when no check failed: no retake needed. A check that was not
    /// run is not a failure, and not a pass either: see
    /// [`QualityReport::not_checked`].
    pub passed: bool,
    /// The checks that could not run ([`Verdict::NotChecked`]), in order;
    /// each one's message says why.
    #[serde(default)]
    pub not_checked: Vec<CheckId>,
    /// Per-camera figures behind the checks, in rig order.
    pub cameras: Vec<CameraSummary>,
}

/// What the gate measured per camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraSummary {
    /// Camera id.
    pub camera: u16,
    /// Whether the shot had a usable frame of this camera.
    pub present: bool,
    /// Body pixels.
    pub body_pixels: usize,
    /// Pixels nearer than [`QualityOptions::near_m`].
    pub near_pixels: usize,
    /// Trimmed mean |Δdepth| (smallest 90 %) to the other shot over common
    /// body pixels (mm), if compared.
    pub still_mean_mm: Option<f64>,
}

impl QualityReport {
    /// The report of these checks: `passed` when none failed,
    /// `not_checked` the ones that did not run.
    pub fn from_checks(checks: Vec<Check>, cameras: Vec<CameraSummary>) -> QualityReport {
        let passed = checks.iter().all(|c| c.verdict != Verdict::Fail);
        let not_checked = checks
            .iter()
            .filter(|c| c.verdict == Verdict::NotChecked)
            .map(|c| c.id)
            .collect();
        QualityReport {
            checks,
            passed,
            not_checked,
            cameras,
        }
    }

    /// The checks that failed.
    pub fn failures(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| c.verdict == Verdict::Fail)
    }

    /// One line per failed check: `RETAKE: <check>: <what> — <what to do>`,
    /// the form replay puts into its warnings.
    pub fn retake_lines(&self) -> Vec<String> {
        self.failures()
            .map(|c| {
                format!(
                    "RETAKE: {}: {} — {}",
                    c.id.title(),
                    c.message,
                    c.retake.as_deref().unwrap_or("retake")
                )
            })
            .collect()
    }

    /// The verdict line: `quality: PASS (…)` or `quality: RETAKE (…)`.
    pub fn verdict_line(&self) -> String {
        let failed: Vec<&str> = self.failures().map(|c| c.id.title()).collect();
        let skipped: Vec<&str> = self
            .checks
            .iter()
            .filter(|c| c.verdict == Verdict::NotChecked)
            .map(|c| c.id.title())
            .collect();
        let not_checked = if skipped.is_empty() {
            String::new()
        } else {
            format!("not checked: {}", skipped.join(", "))
        };
        match (self.passed, skipped.is_empty()) {
            (true, true) => "quality: PASS (all checks passed)".to_string(),
            (true, false) => format!("quality: PASS ({not_checked})"),
            (false, true) => format!("quality: RETAKE (failed: {})", failed.join(", ")),
            (false, false) => format!(
                "quality: RETAKE (failed: {}; {not_checked})",
                failed.join(", ")
            ),
        }
    }
}

/// Runs every check on one shot (module docs). `shot` and `other_shot` hold
/// one entry per rig camera, in rig order (`None`: no usable frame);
/// `other_shot` is a consecutive shot of the same customer, for "standing
/// still". `merged` is the shot's merged cloud (world m).
pub fn check_shot(
    rig: &Rig,
    shot: &[Option<DepthImage>],
    other_shot: Option<&[Option<DepthImage>]>,
    merged: &PointCloud,
    options: &QualityOptions,
) -> Result<QualityReport, QualityError> {
    let views = views_of(rig, shot, "shot", options)?;
    let other = match other_shot {
        Some(images) => Some(views_of(rig, images, "other shot", options)?),
        None => None,
    };
    let still = still::check_still(&views, other.as_deref(), options);
    let checks = vec![
        inside::check_inside(rig, &views, merged, options),
        blocked::check_blocked(&rig.camera_ids(), &views, options),
        still.check,
        arms::check_arms(merged, options),
    ];
    let cameras = views
        .iter()
        .zip(rig.cameras.iter())
        .map(|(v, c)| CameraSummary {
            camera: c.id,
            present: v.is_some(),
            body_pixels: v.as_ref().map_or(0, |v| v.body_pixels),
            near_pixels: v.as_ref().map_or(0, |v| v.near_pixels),
            still_mean_mm: still
                .per_camera
                .iter()
                .find(|(id, _)| *id == c.id)
                .map(|(_, m)| 1e3 * m),
        })
        .collect();
    Ok(QualityReport::from_checks(checks, cameras))
}

fn views_of(
    rig: &Rig,
    images: &[Option<DepthImage>],
    what: &'static str,
    options: &QualityOptions,
) -> Result<Vec<Option<CameraPixels>>, QualityError> {
    if images.len() != rig.cameras.len() {
        return Err(QualityError::ImageCount {
            what,
            images: images.len(),
            cameras: rig.cameras.len(),
        });
    }
    rig.cameras
        .iter()
        .zip(images)
        .map(|(camera, image)| match image {
            None => Ok(None),
            Some(image) => {
                if (image.width, image.height) != (camera.width, camera.height) {
                    return Err(QualityError::ImageSize {
                        camera: camera.id,
                        width: image.width,
                        height: image.height,
                        expected_width: camera.width,
                        expected_height: camera.height,
                    });
                }
                Ok(Some(camera_pixels(rig, camera, image, options)?))
            }
        })
        .collect()
}

/// The depth images of shot `shot` of `session` in rig order, `None` for
/// every camera without a frame in the shot or whose frame cannot be read
/// (missing file, checksum, decoding).
pub fn shot_images(session: &Session, shot: usize) -> Vec<Option<DepthImage>> {
    session
        .manifest()
        .rig
        .cameras
        .iter()
        .map(|c| session.frame(shot, c.id).ok())
        .collect()
}

/// [`check_shot`] on shot `shot` of a recorded session, with shot `other`
/// (if any) as the consecutive shot, reading the frames with
/// [`shot_images`] (a missing or unreadable frame is a camera without a
/// frame) and the rig the session recorded.
pub fn check_session_shot(
    session: &Session,
    shot: usize,
    other: Option<usize>,
    merged: &PointCloud,
    options: &QualityOptions,
) -> Result<QualityReport, QualityError> {
    let images = shot_images(session, shot);
    let other_images = other.map(|o| shot_images(session, o));
    check_shot(
        &session.manifest().rig,
        &images,
        other_images.as_deref(),
        merged,
        options,
    )
}

/// Median of `values` (sorted in place); `None` when empty.
pub(crate) fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// Rounds to 0.1 (for figures in mm and %).
pub(crate) fn round1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}
