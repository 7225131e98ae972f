//! The merge of a rig calibrated by the target: the calibration is trusted
//! over a customer's body, which corrects a camera only when its evidence is
//! strong.
//!
//! **Why.** The ball calibration puts every camera within a millimetre
//! (docs/calibration.md); the body-only joint refinement is biased by each
//! sensor's surface offsets and by the weakly constrained turn of the
//! towers about the vertical, by 1.5-5 mm and up to 0.35° at 640×480 and
//! 13 mm at 320×240 (docs/registration.md). Letting it move calibrated
//! cameras would make them worse.
//!
//! **The rule.** The pinned cameras are those whose pose in the rig is
//! still the one recorded by the target calibration
//! ([`crate::calib::Rig::target_calibrated_camera`]). With at least two of
//! them the merge runs the body-only refinement as usual (but without its
//! keep-the-input test, `min_rmse_gain`, which compares the 1 cm inliers'
//! RMSE and would hide a camera knocked by degrees), then reads its
//! corrections `Δ_k` (left, world) as a drift detector:
//! 1. the *consensus* is the largest set of pinned cameras whose
//!    corrections agree with one reference camera r's within the drift
//!    limits (`D_k = Δ_r⁻¹Δ_k` turns by at most [`PinOptions::drift_deg`]
//!    and moves camera k's centre by at most [`PinOptions::drift_m`]); of
//!    equal sets the one containing the fixed camera, then the lowest r;
//!    the consensus shares one common motion, which no body can tell from
//!    the gauge, so it is dropped;
//! 2. a pinned camera in the consensus keeps its calibrated pose exactly;
//! 3. a pinned camera outside it has moved since the calibration — if its
//!    evidence is strong: the body sees it beyond the limits *and* at
//!    least [`PinOptions::min_overlap_fraction`] of its points have a
//!    counterpart in another view. It then gets the body's pose relative to
//!    the consensus (`D_k` applied to its calibrated pose) and is reported
//!    `corrected`, with a call to recalibrate. With weaker evidence it keeps
//!    its calibrated pose and is reported `kept_weak_evidence`;
//! 4. a camera that is not pinned (added or edited after the calibration)
//!    gets the body's pose relative to the consensus, `refined`.
//!
//! The limits default to 0.5° and 20 mm: beyond anything the body-only
//! merge does on its own at the booth's resolutions (its worst measured
//! errors above), well below a knocked camera (docs/rig-check.md: degrees).

use crate::geom::RigidTransform;
use serde::{Deserialize, Serialize};

/// The limits of the rule (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinOptions {
    /// Largest turn the body may see on a pinned camera without correcting
    /// it (degrees, default 0.5).
    pub drift_deg: f64,
    /// Largest camera-centre shift likewise (m, default 0.02).
    pub drift_m: f64,
    /// Smallest overlap fraction of a camera the body may correct (default 0.05).
    pub min_overlap_fraction: f64,
}

impl Default for PinOptions {
    fn default() -> Self {
        PinOptions {
            drift_deg: 0.5,
            drift_m: 0.02,
            min_overlap_fraction: 0.05,
        }
    }
}

/// What the rule did to one camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PinVerdict {
    /// Pinned and in the consensus: the calibrated pose, unchanged.
    Kept,
    /// Pinned, outside the consensus, strong evidence: moved since the
    /// calibration, corrected by the body.
    Corrected,
    /// Pinned, outside the consensus, too little overlap: kept.
    KeptWeakEvidence,
    /// Not pinned: the body's pose relative to the consensus.
    Refined,
}

/// One camera's line of the rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraPin {
    /// Camera id.
    pub camera: u16,
    /// Whether its pose is the target-calibrated one.
    pub pinned: bool,
    /// The body's correction relative to the consensus: turn (degrees).
    pub body_deg: f64,
    /// The same: camera-centre shift (mm).
    pub body_mm: f64,
    /// What the rule did.
    pub verdict: PinVerdict,
}

/// The rule's report (in the merge report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PinReport {
    /// The reference camera of the consensus.
    pub reference: u16,
    /// The limits used.
    pub options: PinOptions,
    /// Per camera, in view order.
    pub cameras: Vec<CameraPin>,
}

/// Applies the rule (module docs). `poses` are the views' calibrated poses,
/// `deltas` the body-only refinement's corrections, `pinned` and `overlap`
/// per view, `fixed_index` the refinement's fixed view. Returns the
/// corrections to apply (identity for kept cameras) and the report; `None`
/// when fewer than two views are pinned (the rule does not apply).
pub fn pin_corrections(
    cameras: &[u16],
    poses: &[RigidTransform],
    deltas: &[RigidTransform],
    pinned: &[bool],
    overlap: &[f64],
    fixed_index: usize,
    options: &PinOptions,
) -> Option<(Vec<RigidTransform>, PinReport)> {
    let n = poses.len();
    if deltas.len() != n || pinned.len() != n || overlap.len() != n || cameras.len() != n {
        return None;
    }
    if pinned.iter().filter(|&&p| p).count() < 2 {
        return None;
    }
    let relative = |r: usize, k: usize| {
        let d = deltas[r].inverse().compose(&deltas[k]);
        let c = poses[k].translation;
        (
            d,
            d.rotation_angle().to_degrees(),
            (d.apply_point_f64(c) - c).length(),
        )
    };
    let agrees = |r: usize, k: usize| {
        let (_, deg, m) = relative(r, k);
        deg <= options.drift_deg && m <= options.drift_m
    };
    let mut best: Option<(usize, usize, bool)> = None;
    for r in (0..n).filter(|&r| pinned[r]) {
        let size = (0..n).filter(|&k| pinned[k] && agrees(r, k)).count();
        let has_fixed = pinned[fixed_index] && agrees(r, fixed_index);
        let better = match best {
            None => true,
            Some((_, s, f)) => size > s || (size == s && has_fixed && !f),
        };
        if better {
            best = Some((r, size, has_fixed));
        }
    }
    let (reference, _, _) = best?;
    let mut out = Vec::with_capacity(n);
    let mut lines = Vec::with_capacity(n);
    for k in 0..n {
        let (d, deg, m) = relative(reference, k);
        let verdict = if !pinned[k] {
            PinVerdict::Refined
        } else if agrees(reference, k) {
            PinVerdict::Kept
        } else if overlap[k] >= options.min_overlap_fraction {
            PinVerdict::Corrected
        } else {
            PinVerdict::KeptWeakEvidence
        };
        out.push(match verdict {
            PinVerdict::Kept | PinVerdict::KeptWeakEvidence => RigidTransform::IDENTITY,
            PinVerdict::Corrected | PinVerdict::Refined => d,
        });
        lines.push(CameraPin {
            camera: cameras[k],
            pinned: pinned[k],
            body_deg: deg,
            body_mm: m * 1e3,
            verdict,
        });
    }
    Some((
        out,
        PinReport {
            reference: cameras[reference],
            options: *options,
            cameras: lines,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn ring() -> Vec<RigidTransform> {
        (0..6)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 6.0;
                RigidTransform::new(
                    glam::DMat3::IDENTITY,
                    DVec3::new(1.5 * a.sin(), 1.0, 1.5 * a.cos()),
                )
            })
            .collect()
    }

    fn turn(deg: f64, about: DVec3) -> RigidTransform {
        // A turn about the camera centre `about`, expressed as a left
        // correction in the world.
        let r =
            glam::DMat3::from_axis_angle(DVec3::new(0.3, 1.0, -0.2).normalize(), deg.to_radians());
        RigidTransform::new(r, about - r * about)
    }

    /// Small body corrections (the body-only merge's bias, 0.2° and a few
    /// mm) on a calibrated rig leave every pose exactly as calibrated.
    #[test]
    fn small_body_corrections_keep_the_calibration() {
        let poses = ring();
        let deltas: Vec<RigidTransform> = poses
            .iter()
            .enumerate()
            .map(|(k, p)| turn(0.04 * k as f64, p.translation))
            .collect();
        let ids: Vec<u16> = (0..6).collect();
        let (out, report) = pin_corrections(
            &ids,
            &poses,
            &deltas,
            &[true; 6],
            &[0.3; 6],
            0,
            &PinOptions::default(),
        )
        .unwrap();
        assert!(out.iter().all(|d| *d == RigidTransform::IDENTITY));
        assert!(report.cameras.iter().all(|c| c.verdict == PinVerdict::Kept));
    }

    /// A camera knocked by 2° after the calibration is the one corrected,
    /// with the body's relative pose; a 2° knock with 1 % overlap is kept.
    #[test]
    fn a_knocked_camera_is_corrected_only_with_strong_evidence() {
        let poses = ring();
        let mut deltas = vec![RigidTransform::IDENTITY; 6];
        deltas[3] = turn(2.0, poses[3].translation);
        let ids: Vec<u16> = (0..6).collect();
        let mut overlap = [0.3; 6];
        let (out, report) = pin_corrections(
            &ids,
            &poses,
            &deltas,
            &[true; 6],
            &overlap,
            0,
            &PinOptions::default(),
        )
        .unwrap();
        assert_eq!(report.cameras[3].verdict, PinVerdict::Corrected);
        assert!((report.cameras[3].body_deg - 2.0).abs() < 1e-9);
        let (angle, dist) = out[3].difference(&deltas[3]);
        assert!(angle < 1e-12 && dist < 1e-12);
        assert!(
            out.iter()
                .enumerate()
                .all(|(k, d)| k == 3 || *d == RigidTransform::IDENTITY)
        );
        overlap[3] = 0.01;
        let (out, report) = pin_corrections(
            &ids,
            &poses,
            &deltas,
            &[true; 6],
            &overlap,
            0,
            &PinOptions::default(),
        )
        .unwrap();
        assert_eq!(report.cameras[3].verdict, PinVerdict::KeptWeakEvidence);
        assert_eq!(out[3], RigidTransform::IDENTITY);
    }

    /// When the fixed camera itself was knocked, every other camera shows
    /// the same correction: the consensus is the others, and the fixed
    /// camera is the one corrected.
    #[test]
    fn a_knocked_fixed_camera_is_found_by_the_consensus() {
        let poses = ring();
        // The refinement holds camera 0 still: the others all appear moved
        // by the inverse of camera 0's knock.
        let knock = turn(1.5, poses[0].translation);
        let deltas: Vec<RigidTransform> = (0..6)
            .map(|k| {
                if k == 0 {
                    RigidTransform::IDENTITY
                } else {
                    knock
                }
            })
            .collect();
        let ids: Vec<u16> = (0..6).collect();
        let (out, report) = pin_corrections(
            &ids,
            &poses,
            &deltas,
            &[true; 6],
            &[0.3; 6],
            0,
            &PinOptions::default(),
        )
        .unwrap();
        assert_eq!(report.cameras[0].verdict, PinVerdict::Corrected);
        assert!((1..6).all(|k| report.cameras[k].verdict == PinVerdict::Kept));
        let (angle, dist) = out[0].difference(&knock.inverse());
        assert!(angle < 1e-12 && dist < 1e-12, "{angle} {dist}");
        // One pinned camera only: the rule does not apply.
        let mut pinned = [false; 6];
        pinned[2] = true;
        assert!(
            pin_corrections(
                &ids,
                &poses,
                &deltas,
                &pinned,
                &[0.3; 6],
                0,
                &PinOptions::default()
            )
            .is_none()
        );
    }
}
