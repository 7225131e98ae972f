//! Naming depth-unit mix-ups from a scale ratio.
//!
//! The *scale ratio* `r` is the camera-to-floor distance measured from the
//! depth values over the distance the extrinsics predict. A depth value
//! `d` becomes `d / depth_scale` metres, so a rig `depth_scale` `S_rig` for
//! a camera whose true scale is `S` gives `r = S / S_rig`: `r > 1` means the
//! rig's `depth_scale` is too small (the camera's units are finer than the
//! rig says), and the right value is `S_rig · r`.
//!
//! A ratio within [`MIXUP_TOLERANCE`] (8 %, relative; far above the ~1 %
//! scatter of a floor fit, far below the 25 % between the closest factors 4
//! and 5) of a factor of [`MIXUP_FACTORS`] or its inverse is named, and the
//! suggested `depth_scale` is `S_rig` times the exact factor (not the noisy
//! ratio). A rig `depth_scale` below 1 whose corrected value is about its
//! inverse is named as metres per unit (RealSense's `depth_units`, 0.001)
//! written where units per metre are expected.

use serde::Serialize;

/// Relative tolerance around a mix-up factor: `|ln(r / F)| ≤ ln(1.08)`.
pub const MIXUP_TOLERANCE: f64 = 0.08;

/// The common unit mix-ups, as the factor between two units.
pub const MIXUP_FACTORS: [f64; 8] = [
    4.0,           // 1 mm vs 0.25 mm (RealSense L515)
    5.0,           // 1 mm vs 0.2 mm
    8.0,           // 1 mm vs raw Kinect values shifted by 3 bits (1/8 mm)
    10.0,          // 1 mm vs 0.1 mm; 1 cm vs 1 mm
    25.4,          // 1 inch vs 1 mm
    1000.0 / 25.4, // 1 mm vs 0.001 inch; 1 m vs 1 inch
    100.0,         // 1 m vs 1 cm; 1 cm vs 0.1 mm
    1000.0,        // 1 m vs 1 mm
];

/// A named depth-unit mix-up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnitMixup {
    /// The factor between the rig's units and the camera's (> 1).
    pub factor: f64,
    /// True when the rig's `depth_scale` is too small (`r > 1`).
    pub rig_scale_too_small: bool,
    /// The rig's `depth_scale` (units per metre).
    pub rig_depth_scale: f64,
    /// The value to write into the rig file (units per metre).
    pub suggested_depth_scale: f64,
    /// The operator's message ("depth_scale looks 10× too small: …").
    pub message: String,
}

fn within(ratio: f64, factor: f64) -> bool {
    (ratio / factor).ln().abs() <= MIXUP_TOLERANCE.ln_1p()
}

/// A number without trailing zeros (at most 4 decimals).
pub fn plain_number(x: f64) -> String {
    if (x - x.round()).abs() < 1e-6 * x.abs().max(1.0) {
        return format!("{}", x.round());
    }
    let s = format!("{x:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The unit one stored value stands for, as text (`1 mm`, `0.1 mm`,
/// `1 inch`, `1 m`), for a `depth_scale` (units per metre).
pub fn unit_name(depth_scale: f64) -> String {
    let inch = 1000.0 / 25.4;
    if (depth_scale / inch - 1.0).abs() < 1e-3 {
        return "1 inch".to_string();
    }
    if (depth_scale / (inch * 1000.0) - 1.0).abs() < 1e-3 {
        return "0.001 inch".to_string();
    }
    let mm = 1000.0 / depth_scale;
    if mm >= 1000.0 {
        format!("{} m", plain_number(mm / 1000.0))
    } else {
        format!("{} mm", plain_number(mm))
    }
}

/// Names the unit mix-up a scale ratio `ratio` points to, for a camera
/// whose rig `depth_scale` is `rig_depth_scale` (module docs); `None` when
/// the ratio is near no common mix-up (a ratio near 1 included).
pub fn diagnose_scale(ratio: f64, rig_depth_scale: f64) -> Option<UnitMixup> {
    if !(ratio.is_finite() && ratio > 0.0 && rig_depth_scale > 0.0) {
        return None;
    }
    if rig_depth_scale < 1.0 {
        let suggested = 1.0 / rig_depth_scale;
        if within(ratio * rig_depth_scale, suggested) {
            return Some(UnitMixup {
                factor: ratio,
                rig_scale_too_small: true,
                rig_depth_scale,
                suggested_depth_scale: suggested,
                message: format!(
                    "depth_scale {} looks like metres per unit (a camera's `depth_units`); the rig file wants units per metre: set depth_scale to {}",
                    plain_number(rig_depth_scale),
                    plain_number(suggested)
                ),
            });
        }
    }
    let (factor, too_small) = MIXUP_FACTORS.iter().find_map(|&f| {
        if within(ratio, f) {
            Some((f, true))
        } else if within(ratio, 1.0 / f) {
            Some((f, false))
        } else {
            None
        }
    })?;
    let suggested = if too_small {
        rig_depth_scale * factor
    } else {
        rig_depth_scale / factor
    };
    let message = format!(
        "depth_scale looks {}× too {}: the camera reports {} units, the rig says {}; set depth_scale to {}",
        plain_number((factor * 100.0).round() / 100.0),
        if too_small { "small" } else { "large" },
        unit_name(suggested),
        unit_name(rig_depth_scale),
        plain_number(suggested)
    );
    Some(UnitMixup {
        factor,
        rig_scale_too_small: too_small,
        rig_depth_scale,
        suggested_depth_scale: suggested,
        message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ten_times_too_small_is_named_with_the_fix() {
        let m = diagnose_scale(9.7, 1000.0).unwrap();
        assert_eq!(m.factor, 10.0);
        assert!(m.rig_scale_too_small);
        assert_eq!(m.suggested_depth_scale, 10000.0);
        assert_eq!(
            m.message,
            "depth_scale looks 10× too small: the camera reports 0.1 mm units, the rig says 1 mm; set depth_scale to 10000"
        );
    }

    #[test]
    fn five_times_too_large_and_other_factors() {
        let m = diagnose_scale(0.205, 1000.0).unwrap();
        assert_eq!((m.factor, m.rig_scale_too_small), (5.0, false));
        assert_eq!(m.suggested_depth_scale, 200.0);
        assert!(
            m.message
                .contains("the camera reports 5 mm units, the rig says 1 mm"),
            "{}",
            m.message
        );
        assert_eq!(diagnose_scale(4.1, 1000.0).unwrap().factor, 4.0);
        assert_eq!(
            diagnose_scale(1000.0 / 25.4, 1000.0).unwrap().factor,
            1000.0 / 25.4
        );
        // The camera reports inches, the rig says mm: r = 39.37 / 1000.
        let inch = diagnose_scale(0.03937, 1000.0).unwrap();
        assert_eq!((inch.factor, inch.rig_scale_too_small), (25.4, false));
        assert!(
            inch.message.contains("the camera reports 1 inch units"),
            "{}",
            inch.message
        );
    }

    #[test]
    fn ratios_near_one_or_between_factors_are_not_named() {
        for r in [1.0, 1.05, 0.95, 1.3, 2.0, 6.5, 0.5] {
            assert_eq!(diagnose_scale(r, 1000.0), None, "{r}");
        }
        assert_eq!(diagnose_scale(f64::NAN, 1000.0), None);
    }

    #[test]
    fn metres_per_unit_is_named() {
        // The rig says 0.001 (metres per unit): depths come out 10^6 too far.
        let m = diagnose_scale(1.0e6, 0.001).unwrap();
        assert_eq!(m.suggested_depth_scale, 1000.0);
        assert!(
            m.message.contains("looks like metres per unit"),
            "{}",
            m.message
        );
    }

    #[test]
    fn unit_names() {
        assert_eq!(unit_name(1000.0), "1 mm");
        assert_eq!(unit_name(10000.0), "0.1 mm");
        assert_eq!(unit_name(4000.0), "0.25 mm");
        assert_eq!(unit_name(100.0), "10 mm");
        assert_eq!(unit_name(1.0), "1 m");
        assert_eq!(unit_name(1000.0 / 25.4), "1 inch");
    }
}
