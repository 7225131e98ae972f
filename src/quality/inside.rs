//! "Whole body in view": the feet reach the floor band, the head has a
//! margin below the volume's top and is not cut by a camera's image border,
//! and the body does not pile up at a side face of the volume.

use super::pixels::CameraPixels;
use super::{Check, CheckId, Figure, QualityOptions, Verdict, round1};
use crate::calib::Rig;
use crate::geom::PointCloud;

/// How many extreme points are skipped before taking the lowest / highest
/// (a stray flying pixel must not decide).
const EXTREME_SKIP: usize = 5;

/// The check (module docs of [`super`] give the thresholds).
pub fn check_inside(
    rig: &Rig,
    views: &[Option<CameraPixels>],
    merged: &PointCloud,
    options: &QualityOptions,
) -> Check {
    // Points below the floor are sensor noise of the floor itself.
    let mut heights: Vec<f64> = merged
        .positions
        .iter()
        .map(|p| f64::from(p.y))
        .filter(|y| *y >= rig.floor.height)
        .collect();
    heights.sort_by(f64::total_cmp);
    if heights.len() <= 2 * EXTREME_SKIP {
        return Check {
            id: CheckId::BodyInView,
            verdict: Verdict::Fail,
            message: format!(
                "the merged cloud has {} points: nobody is standing in the booth volume",
                heights.len()
            ),
            retake: Some(
                "ask the customer to stand on the centre mark facing the front tower, then retake"
                    .into(),
            ),
            figures: Vec::new(),
        };
    }
    let lowest = heights[EXTREME_SKIP] - rig.floor.height;
    let top = heights[heights.len() - 1 - EXTREME_SKIP];
    let volume_top = rig.volume.max[1];
    let head_clearance = volume_top - top;
    // The highest body pixel of all cameras, and whether some camera sees it
    // only at its image border.
    let top_pixels = views
        .iter()
        .flatten()
        .flat_map(|v| [v.top_interior_m, v.top_border_m])
        .flatten()
        .fold(f64::NEG_INFINITY, f64::max);
    let cut_by: Vec<u16> = views
        .iter()
        .flatten()
        .filter(|v| {
            v.top_border_m
                .is_some_and(|t| t >= top_pixels - options.border_top_tolerance_m)
        })
        .map(|v| v.camera)
        .collect();
    let (lo, hi) = (rig.volume.min, rig.volume.max);
    let band = options.side_band_m as f32;
    let at_side = merged
        .positions
        .iter()
        .filter(|p| {
            p.x < lo[0] as f32 + band
                || p.x > hi[0] as f32 - band
                || p.z < lo[2] as f32 + band
                || p.z > hi[2] as f32 - band
        })
        .count();
    let side_fraction = at_side as f64 / merged.positions.len() as f64;

    let feet_ok = lowest <= options.feet_band_m;
    let head_volume_ok = head_clearance >= options.head_margin_m;
    let head_view_ok = cut_by.is_empty();
    let side_ok = side_fraction <= options.side_fraction;
    let figures = vec![
        Figure {
            name: "lowest body point above the floor".into(),
            value: round1(1e3 * lowest),
            threshold: round1(1e3 * options.feet_band_m),
            unit: "mm".into(),
            ok: feet_ok,
        },
        Figure {
            name: "top of the body below the top of the volume".into(),
            value: round1(1e3 * head_clearance),
            threshold: round1(1e3 * options.head_margin_m),
            unit: "mm".into(),
            ok: head_volume_ok,
        },
        Figure {
            name: "cameras whose image border cuts the top of the body".into(),
            value: cut_by.len() as f64,
            threshold: 0.0,
            unit: "cameras".into(),
            ok: head_view_ok,
        },
        Figure {
            name: "merged points at a side of the volume".into(),
            value: round1(100.0 * side_fraction),
            threshold: round1(100.0 * options.side_fraction),
            unit: "%".into(),
            ok: side_ok,
        },
    ];
    let mut found = Vec::new();
    let mut todo = Vec::new();
    if !head_volume_ok || !head_view_ok {
        let mut what = format!(
            "the head is out of view (top of the body {:.0} mm below the volume's top",
            1e3 * head_clearance
        );
        if !head_view_ok {
            let ids: Vec<String> = cut_by.iter().map(|c| c.to_string()).collect();
            what.push_str(&format!(
                "; cut by the image edge of camera {}",
                ids.join(", ")
            ));
        }
        what.push(')');
        found.push(what);
        todo.push("customer too tall for the booth or standing on something: have them stand flat on the floor (shoes off, nothing underfoot)");
    }
    if !feet_ok {
        found.push(format!(
            "the feet are not seen (lowest body point {:.0} mm above the floor)",
            1e3 * lowest
        ));
        todo.push("the customer must stand on the floor on the centre mark, feet inside the booth");
    }
    if !side_ok {
        found.push(format!(
            "the body reaches a side of the booth volume ({:.1} % of the points)",
            100.0 * side_fraction
        ));
        todo.push("step back to the centre mark");
    }
    if found.is_empty() {
        Check {
            id: CheckId::BodyInView,
            verdict: Verdict::Pass,
            message: format!(
                "head and feet seen (body from {:.0} mm to {:.0} mm, {:.0} mm below the volume's top)",
                1e3 * lowest,
                1e3 * top,
                1e3 * head_clearance
            ),
            retake: None,
            figures,
        }
    } else {
        Check {
            id: CheckId::BodyInView,
            verdict: Verdict::Fail,
            message: found.join("; "),
            retake: Some(format!("{}, then retake", todo.join("; "))),
            figures,
        }
    }
}
