//! Drift since the last calibration by the target ([`CheckKind::Drift`]):
//! for a rig marked by `scanbooth calib target`, each camera's floor today
//! against the floor it saw when it was calibrated, with the same estimator
//! ([`crate::calib::target::floor::find_floor`], in the camera's frame,
//! placed by its pose in the rig), averaged over the camera's last
//! [`super::collect::RECENT_FRAMES`] frames.
//!
//! Per camera:
//! - its pose in the rig file is no longer the calibrated one (edited by
//!   hand or by `calib refine`): *warning*, with the difference; the merge
//!   no longer pins it ([`crate::register::pinned`]);
//! - else the angle between today's floor normal and the recorded one (a
//!   camera turned about a horizontal axis turns its floor by as much) and
//!   the change of the floor's height below it (a camera that sank or was
//!   lifted): above [`DRIFT_FAIL_DEG`] or [`DRIFT_FAIL_M`] → *fail* (beyond
//!   what the merge keeps pinned: recalibrate before scanning); above
//!   [`DRIFT_WARN_DEG`] or [`DRIFT_WARN_M`] → *warning* (the millimetre of
//!   the calibration no longer holds: recalibrate soon); else *ok*;
//! - the floor not found today, or not recorded: the drift cannot be
//!   judged (*warning* only when the floor was recorded).
//!
//! A turn about the vertical slides the floor along itself: the floor
//! cannot show it (the ball can).

use super::{CheckKind, Finding, Verdict};
use crate::calib::target::floor::{FloorSearch, find_floor};
use crate::calib::target::points::{RangeNoise, ViewPoints};
use crate::calib::{Camera, Rig, TargetCameraRecord};
use crate::io::depth_png::DepthImage;
use glam::DVec3;
use serde::Serialize;

/// Floor turned by more than this since the calibration: warning (degrees).
pub const DRIFT_WARN_DEG: f64 = 0.1;
/// Floor height changed by more than this: warning (m).
pub const DRIFT_WARN_M: f64 = 0.003;
/// Floor turned by more than this: fail (degrees; the merge's pin limit).
pub const DRIFT_FAIL_DEG: f64 = 0.5;
/// Floor height changed by more than this: fail (m; the merge's pin limit).
pub const DRIFT_FAIL_M: f64 = 0.02;

/// One camera's drift since the target calibration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetDrift {
    /// When the rig was calibrated (RFC 3339 UTC).
    pub calibrated: String,
    /// Days from then to the check (`None` when the date does not parse).
    pub age_days: Option<f64>,
    /// The rig file's pose against the calibrated one, when it differs:
    /// (degrees, mm at the camera centre).
    pub pose_changed: Option<(f64, f64)>,
    /// Angle between today's floor normal and the calibrated one (degrees).
    pub floor_turn_deg: Option<f64>,
    /// Today's floor height below the camera minus the calibrated one (mm).
    pub floor_height_change_mm: Option<f64>,
}

/// Seconds since the Unix epoch of an RFC 3339 UTC time with whole seconds
/// (`2026-12-20T09:30:00Z`), as the session and calibration records write.
pub fn parse_rfc3339_utc(text: &str) -> Option<u64> {
    let b = text.as_bytes();
    if b.len() != 20 || b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[19] != b'Z' {
        return None;
    }
    let num = |r: std::ops::Range<usize>| text.get(r)?.parse::<i64>().ok();
    let (y, m, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (hh, mm, ss) = (num(11..13)?, num(14..16)?, num(17..19)?);
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) || hh > 23 || mm > 59 || ss > 60 {
        return None;
    }
    // H. Hinnant's days_from_civil.
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    u64::try_from(days * 86_400 + hh * 3600 + mm * 60 + ss).ok()
}

/// The drift of `camera` (module docs) from its recent frames `depths`
/// (the floor of each, averaged), and the finding; `None` when the rig was
/// not calibrated by the target or this camera was not part of it. `now`
/// is the check's time (s since the epoch).
pub fn judge_drift(
    rig: &Rig,
    camera: &Camera,
    depths: &[DepthImage],
    seed: u64,
    now: u64,
) -> Option<(TargetDrift, Finding)> {
    let calibration = rig.target_calibration.as_ref()?;
    let record: &TargetCameraRecord = calibration.camera(camera.id)?;
    let age_days =
        parse_rfc3339_utc(&calibration.date).map(|t| now.saturating_sub(t) as f64 / 86_400.0);
    let mut drift = TargetDrift {
        calibrated: calibration.date.clone(),
        age_days,
        pose_changed: None,
        floor_turn_deg: None,
        floor_height_change_mm: None,
    };
    let since = format!("the target calibration of {}", calibration.date);
    if !record.pose_unchanged(&camera.camera_to_world) {
        let diff = match (
            crate::geom::RigidTransform::from_rows(&record.camera_to_world),
            camera.camera_to_world(),
        ) {
            (Ok(a), Ok(b)) => {
                let (angle, dist) = a.difference(&b);
                Some((angle.to_degrees(), dist * 1e3))
            }
            _ => None,
        };
        drift.pose_changed = diff;
        let (deg, mm) = diff.unwrap_or((f64::NAN, f64::NAN));
        return Some((
            drift,
            Finding {
                check: CheckKind::Drift,
                verdict: Verdict::Warning,
                message: format!(
                    "its pose in the rig file is {deg:.2}° / {mm:.1} mm from {since} (edited or refined since): the merge no longer holds it to the calibration"
                ),
                action: "recalibrate with the ball (`scanbooth capture --target ball`, then `scanbooth calib target`)".into(),
            },
        ));
    }
    let (Some(h0), Some(n0)) = (record.floor_height, record.floor_normal) else {
        return Some((
            drift,
            Finding {
                check: CheckKind::Drift,
                verdict: Verdict::Ok,
                message: format!("no floor was recorded at {since}: drift not judged"),
                action: String::new(),
            },
        ));
    };
    let pose = camera.camera_to_world().ok()?;
    let noise = RangeNoise::of_camera(camera);
    let floors: Vec<(f64, DVec3)> = depths
        .iter()
        .enumerate()
        .filter_map(|(i, depth)| {
            let view = ViewPoints::new(depth, camera, 0.03).ok()?;
            let search = FloorSearch {
                seed: seed.wrapping_add(i as u64),
                ..FloorSearch::default()
            };
            let floor = find_floor(&view, &noise, &pose, rig.floor.height, &search).0?;
            Some((floor.height_and_tilt(&pose).0, floor.in_world(&pose).0))
        })
        .collect();
    if floors.is_empty() {
        return Some((
            drift,
            Finding {
                check: CheckKind::Drift,
                verdict: Verdict::Warning,
                message: format!("the floor is not found today: drift since {since} not judged"),
                action: "make sure the booth is empty and the floor is in view".into(),
            },
        ));
    }
    let h = floors.iter().map(|f| f.0).sum::<f64>() / floors.len() as f64;
    let n = floors
        .iter()
        .fold(DVec3::ZERO, |s, f| s + f.1)
        .normalize_or(DVec3::Y);
    let turn = n
        .dot(DVec3::from_array(n0).normalize_or(DVec3::Y))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    let dh = h - h0;
    drift.floor_turn_deg = Some(turn);
    drift.floor_height_change_mm = Some(dh * 1e3);
    let numbers = format!(
        "its floor turned {turn:.2}° and moved {:+.1} mm since {since}",
        dh * 1e3
    );
    let (verdict, action) = if turn > DRIFT_FAIL_DEG || dh.abs() > DRIFT_FAIL_M {
        (
            Verdict::Fail,
            "the camera moved: check its mount, then recalibrate with the ball before scanning",
        )
    } else if turn > DRIFT_WARN_DEG || dh.abs() > DRIFT_WARN_M {
        (
            Verdict::Warning,
            "the camera moved a little: recalibrate with the ball at the next opportunity",
        )
    } else {
        (Verdict::Ok, "")
    };
    Some((
        drift,
        Finding {
            check: CheckKind::Drift,
            verdict,
            message: numbers,
            action: action.into(),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_round_trips_with_the_session_clock() {
        for secs in [0u64, 951_782_400, 1_709_211_909, 1_797_000_000] {
            let text = crate::io::session::rfc3339_utc(secs);
            assert_eq!(parse_rfc3339_utc(&text), Some(secs), "{text}");
        }
        assert_eq!(parse_rfc3339_utc("2026-13-01T00:00:00Z"), None);
        assert_eq!(parse_rfc3339_utc("yesterday"), None);
    }
}
