//! "Standing still": two consecutive shots agree. Per camera, the trimmed
//! mean of |Δdepth| (the smallest 90 %: depth edges and flying pixels are
//! dropped) over the pixels that are body pixels in both shots; the largest
//! over the cameras is compared with the threshold. A mean rather than the
//! median: the sensor's disparity steps (about 14 mm at 1.5 m for a
//! 320×240 Kinect-class camera) make most static pixels repeat exactly, so
//! the median of a static person is 0 and says nothing about the noise.

use super::pixels::CameraPixels;
use super::{Check, CheckId, Figure, QualityOptions, Verdict, round1};

/// Share of the smallest |Δdepth| values kept by the trimmed mean.
pub const STILL_KEEP_FRACTION: f64 = 0.9;

/// Mean of the smallest [`STILL_KEEP_FRACTION`] of `values` (sorted in
/// place); `None` when empty.
pub fn trimmed_mean(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let keep = ((values.len() as f64 * STILL_KEEP_FRACTION).ceil() as usize).clamp(1, values.len());
    Some(values[..keep].iter().sum::<f64>() / keep as f64)
}

/// The check and the per-camera medians behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct StillOutcome {
    /// The check.
    pub check: Check,
    /// `(camera, trimmed mean |Δdepth| m)` of every camera compared.
    pub per_camera: Vec<(u16, f64)>,
}

/// Compares `views` with `other` (the same cameras in the same order; `None`
/// entries are skipped). Without `other`: [`Verdict::NotChecked`].
pub fn check_still(
    views: &[Option<CameraPixels>],
    other: Option<&[Option<CameraPixels>]>,
    options: &QualityOptions,
) -> StillOutcome {
    let Some(other) = other else {
        return StillOutcome {
            check: Check {
                id: CheckId::StandingStill,
                verdict: Verdict::NotChecked,
                message: "only one shot: stillness needs two consecutive shots".into(),
                retake: None,
                figures: Vec::new(),
            },
            per_camera: Vec::new(),
        };
    };
    let mut per_camera = Vec::new();
    for (a, b) in views.iter().zip(other) {
        let (Some(a), Some(b)) = (a, b) else { continue };
        let mut diffs: Vec<f64> = a
            .body_depth_m
            .iter()
            .zip(&b.body_depth_m)
            .filter(|(x, y)| **x > 0.0 && **y > 0.0)
            .map(|(x, y)| f64::from((x - y).abs()))
            .collect();
        if diffs.len() < options.still_min_pixels {
            continue;
        }
        if let Some(m) = trimmed_mean(&mut diffs) {
            per_camera.push((a.camera, m));
        }
    }
    let worst = per_camera
        .iter()
        .copied()
        .max_by(|x, y| x.1.total_cmp(&y.1));
    let figures = per_camera
        .iter()
        .map(|(c, m)| Figure {
            name: format!("camera {c}: mean depth change between the shots"),
            value: round1(1e3 * m),
            threshold: round1(1e3 * options.still_mean_m),
            unit: "mm".into(),
            ok: *m <= options.still_mean_m,
        })
        .collect();
    let check = match worst {
        None => Check {
            id: CheckId::StandingStill,
            verdict: Verdict::NotChecked,
            message: "no camera sees the body in both shots: stillness not checked".into(),
            retake: None,
            figures,
        },
        Some((camera, m)) if m > options.still_mean_m => Check {
            id: CheckId::StandingStill,
            verdict: Verdict::Fail,
            message: format!(
                "the customer moved between the shots (camera {camera}: mean depth change {:.1} mm, more than {:.1} mm)",
                1e3 * m,
                1e3 * options.still_mean_m
            ),
            retake: Some("the customer moved: ask them to hold still and retake".into()),
            figures,
        },
        Some((_, m)) => Check {
            id: CheckId::StandingStill,
            verdict: Verdict::Pass,
            message: format!(
                "the shots agree (largest mean depth change {:.1} mm, {} cameras compared)",
                1e3 * m,
                per_camera.len()
            ),
            retake: None,
            figures,
        },
    };
    StillOutcome { check, per_camera }
}
