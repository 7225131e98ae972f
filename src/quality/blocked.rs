//! "No camera blocked": every camera has a frame, sees a fair share of the
//! body compared with the others, and has nothing right in front of its
//! lens.

use super::pixels::CameraPixels;
use super::{Check, CheckId, Figure, QualityOptions, Verdict, median, round1};

/// The check (module docs of [`super`] give the thresholds). `views` in rig
/// order (`camera_ids` the rig's ids, same order), `None` for a camera
/// without a usable frame.
pub fn check_blocked(
    camera_ids: &[u16],
    views: &[Option<CameraPixels>],
    options: &QualityOptions,
) -> Check {
    let present: Vec<&CameraPixels> = views.iter().flatten().collect();
    let mut problems = Vec::new();
    let mut figures = Vec::new();
    for (id, view) in camera_ids.iter().zip(views) {
        if view.is_none() {
            problems.push(format!("camera {id} sent no usable frame in this shot"));
        }
    }
    let mut worst_ratio = f64::INFINITY;
    for cam in &present {
        let mut others: Vec<f64> = present
            .iter()
            .filter(|o| o.camera != cam.camera)
            .map(|o| o.body_pixels as f64)
            .collect();
        let reference = median(&mut others).unwrap_or(0.0);
        let ratio = if reference > 0.0 {
            cam.body_pixels as f64 / reference
        } else {
            1.0
        };
        let near_fraction = cam.near_pixels as f64 / cam.total_pixels.max(1) as f64;
        let share_ok = ratio >= options.blocked_ratio;
        let near_ok = near_fraction <= options.near_fraction;
        worst_ratio = worst_ratio.min(ratio);
        figures.push(Figure {
            name: format!("camera {}: body pixels / median of the others", cam.camera),
            value: (ratio * 100.0).round() / 100.0,
            threshold: options.blocked_ratio,
            unit: "ratio".into(),
            ok: share_ok,
        });
        figures.push(Figure {
            name: format!(
                "camera {}: pixels nearer than {:.2} m",
                cam.camera, options.near_m
            ),
            value: round1(100.0 * near_fraction),
            threshold: round1(100.0 * options.near_fraction),
            unit: "%".into(),
            ok: near_ok,
        });
        if share_ok && near_ok {
            continue;
        }
        let what = if !near_ok {
            format!(
                "something {:.0} cm in front of it covers {:.0} % of the image",
                100.0 * cam.near_median_m.unwrap_or(options.near_m),
                100.0 * near_fraction
            )
        } else {
            let zero = cam.zero_pixels as f64 / cam.total_pixels.max(1) as f64;
            format!(
                "it sees {:.0} % of the body the other cameras see; {:.0} % of its image has no depth: something nearer than its {:.0} cm minimum range, or the lens is covered",
                100.0 * ratio,
                100.0 * zero,
                100.0 * cam.depth_min_m
            )
        };
        problems.push(format!("camera {} is blocked ({what})", cam.camera));
    }
    if problems.is_empty() {
        Check {
            id: CheckId::CamerasClear,
            verdict: Verdict::Pass,
            message: format!(
                "all {} cameras see the customer (least: {:.0} % of the others' median)",
                present.len(),
                100.0
                    * if worst_ratio.is_finite() {
                        worst_ratio
                    } else {
                        1.0
                    }
            ),
            retake: None,
            figures,
        }
    } else {
        Check {
            id: CheckId::CamerasClear,
            verdict: Verdict::Fail,
            message: problems.join("; "),
            retake: Some(
                "remove what is in front of the camera (a bag, a coat, a hand), check its cable, then retake"
                    .into(),
            ),
            figures,
        }
    }
}
