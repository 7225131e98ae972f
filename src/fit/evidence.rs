//! Evidence in the scan itself of which way the customer faces: the feet.
//!
//! A foot stands on the floor with the ankle above its back third and the
//! toes ahead of it, so on each foot the points near the floor lie ahead of
//! the points at ankle height. [`feet_facing`] takes the scan's points between
//! [`FEET_LOW_M`] and [`FEET_HIGH_M`] above the floor (the floor band itself
//! is removed by the depth processing), splits them into two feet by 2-means
//! in the horizontal plane (started from the two sides of the points' median
//! x), and per foot takes the horizontal offset
//!
//! ```text
//! d_f = mean(points of foot f below ANKLE_LOW_M) − mean(points of foot f above ANKLE_HIGH_M)
//! ```
//!
//! The facing is the direction of `d_0 + d_1` (degrees about +Y from +Z, the
//! yaw [`crate::fit::FitOptions::facings_deg`] uses: positive turns towards
//! +X). It is reported with how far the two feet agree; it is unusable (None)
//! when a foot has too few points or the offset is too short to mean anything.
//! On the accuracy benchmark's bodies it lies within about 5° of the truth
//! when both feet are on the floor (docs/fit.md, "Facing").
//!
//! Frames and units: booth world (m, +Y up), floor at `floor_y`.

use glam::{DVec2, Vec3};
use serde::Serialize;

/// Lowest point height above the floor counted as foot (m).
pub const FEET_LOW_M: f64 = 0.012;
/// Highest point height above the floor counted as foot or ankle (m).
pub const FEET_HIGH_M: f64 = 0.16;
/// Points below this height are the front of the foot (m).
pub const ANKLE_LOW_M: f64 = 0.06;
/// Points above this height are the ankle (m).
pub const ANKLE_HIGH_M: f64 = 0.09;
/// Fewest points per foot and part.
pub const MIN_POINTS: usize = 20;
/// Shortest horizontal offset of a usable foot (m).
pub const MIN_OFFSET_M: f64 = 0.02;

/// Feet whose directions differ by more than this (degrees) widen the facing
/// trials to ± twice [`crate::fit::FitOptions::facing_spread_deg`].
pub const FEET_AGREEMENT_DEG: f64 = 35.0;

/// Feet whose directions differ by more than this (degrees) are no evidence
/// of the facing: the trials fan out to ± twice
/// [`crate::fit::FitOptions::facing_spread_deg`] around the booth's front (0°) instead.
pub const FEET_UNRELIABLE_DEG: f64 = 70.0;

/// Feet of at least this many points (both together) whose directions
/// differ by more than [`FEET_AGREEMENT_DEG`] but no more than
/// [`FEET_UNRELIABLE_DEG`] are a natural splayed stance, not a doubt about
/// the facing: no half turn is fitted for them (docs/quality.md,
/// "Retries"). Fewer points can point backwards.
pub const FEET_FIRM_POINTS: usize = 1000;

/// `deg` wrapped into (−180°, 180°].
pub fn wrap_deg(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    if w > 180.0 { w - 360.0 } else { w }
}

/// Which way the feet point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FeetEvidence {
    /// Facing of the feet: degrees about +Y from +Z (positive towards +X).
    pub yaw_deg: f64,
    /// Angle between the two feet's directions (degrees).
    pub disagreement_deg: f64,
    /// Length of the mean offset (m).
    pub offset_m: f64,
    /// Points counted (both feet).
    pub points: usize,
}

/// The feet's facing in `positions` (module docs), or `None` when the scan
/// does not show two usable feet.
pub fn feet_facing(positions: &[Vec3], floor_y: f64) -> Option<FeetEvidence> {
    let low: Vec<(DVec2, f64)> = positions
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| {
            let p = p.as_dvec3();
            (DVec2::new(p.x, p.z), p.y - floor_y)
        })
        .filter(|(_, h)| (FEET_LOW_M..FEET_HIGH_M).contains(h))
        .collect();
    if low.len() < 4 * MIN_POINTS {
        return None;
    }
    let mut xs: Vec<f64> = low.iter().map(|(q, _)| q.x).collect();
    xs.sort_by(f64::total_cmp);
    let median_x = xs[xs.len() / 2];
    let mean_of = |pick: &dyn Fn(&(DVec2, f64)) -> bool| -> Option<DVec2> {
        let (sum, n) = low
            .iter()
            .filter(|p| pick(p))
            .fold((DVec2::ZERO, 0usize), |(s, n), (q, _)| (s + *q, n + 1));
        (n > 0).then(|| sum / n as f64)
    };
    let mut centres = [
        mean_of(&|(q, _)| q.x >= median_x)?,
        mean_of(&|(q, _)| q.x < median_x)?,
    ];
    let side =
        |q: DVec2, c: &[DVec2; 2]| usize::from(q.distance_squared(c[1]) < q.distance_squared(c[0]));
    for _ in 0..10 {
        let c = centres;
        for (k, centre) in centres.iter_mut().enumerate() {
            if let Some(m) = mean_of(&|(q, _)| side(*q, &c) == k) {
                *centre = m;
            }
        }
    }
    let mut offsets = Vec::with_capacity(2);
    for k in 0..2 {
        let front = low
            .iter()
            .filter(|(q, h)| side(*q, &centres) == k && *h < ANKLE_LOW_M);
        let ankle = low
            .iter()
            .filter(|(q, h)| side(*q, &centres) == k && *h > ANKLE_HIGH_M);
        let (fs, fnn) = front.fold((DVec2::ZERO, 0usize), |(s, n), (q, _)| (s + *q, n + 1));
        let (a_s, an) = ankle.fold((DVec2::ZERO, 0usize), |(s, n), (q, _)| (s + *q, n + 1));
        if fnn < MIN_POINTS || an < MIN_POINTS {
            return None;
        }
        let d = fs / fnn as f64 - a_s / an as f64;
        if d.length() < MIN_OFFSET_M {
            return None;
        }
        offsets.push(d);
    }
    let mean = 0.5 * (offsets[0] + offsets[1]);
    let cos = offsets[0]
        .normalize()
        .dot(offsets[1].normalize())
        .clamp(-1.0, 1.0);
    Some(FeetEvidence {
        yaw_deg: mean.x.atan2(mean.y).to_degrees(),
        disagreement_deg: cos.acos().to_degrees(),
        offset_m: mean.length(),
        points: low.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two boxes of points shaped like feet: an ankle column over the heel
    /// and a sole reaching forward along `dir` (unit, horizontal).
    fn feet(dir: DVec2, apart: f64) -> Vec<Vec3> {
        let side = DVec2::new(dir.y, -dir.x);
        let mut pts = Vec::new();
        for f in [-1.0, 1.0] {
            let heel = side * (f * apart / 2.0);
            for i in 0..12 {
                for j in 0..6 {
                    // Sole: 0-22 cm forward, 2-5 cm high.
                    let a = heel + dir * (0.22 * i as f64 / 11.0) + side * (0.01 * j as f64);
                    pts.push(Vec3::new(
                        a.x as f32,
                        (0.02 + 0.005 * j as f64) as f32,
                        a.y as f32,
                    ));
                    // Ankle: 2-7 cm forward, 10-15 cm high.
                    let b = heel + dir * (0.02 + 0.05 * i as f64 / 11.0) + side * (0.01 * j as f64);
                    pts.push(Vec3::new(
                        b.x as f32,
                        (0.10 + 0.004 * i as f64) as f32,
                        b.y as f32,
                    ));
                }
            }
        }
        pts
    }

    #[test]
    fn finds_the_direction_the_feet_point() {
        for yaw in [0.0f64, 35.0, -60.0, 180.0, 100.0] {
            let r = yaw.to_radians();
            let e = feet_facing(&feet(DVec2::new(r.sin(), r.cos()), 0.2), 0.0).unwrap();
            let diff = (e.yaw_deg - yaw + 540.0).rem_euclid(360.0) - 180.0;
            assert!(diff.abs() < 1e-6, "{yaw}: {e:?}");
            assert!(e.disagreement_deg < 1e-6);
        }
    }

    #[test]
    fn no_feet_no_evidence() {
        assert_eq!(feet_facing(&[], 0.0), None);
        // Points only above the ankle band.
        let high: Vec<Vec3> = (0..500)
            .map(|i| Vec3::new(0.0, 0.5 + i as f32 * 1e-3, 0.0))
            .collect();
        assert_eq!(feet_facing(&high, 0.0), None);
    }
}
