//! Which cameras of a shot the merge can trust: a camera whose image or
//! processed view is implausible beside the others' is left out of the merge
//! (as if it had sent no frame) with the likely cause in the operator's
//! words, so one bad camera degrades a replay instead of stopping it.
//!
//! Per camera the screen looks at three figures of its shot:
//! - the share of pixels holding any depth (raw sample ≠ 0);
//! - the median depth of those pixels, decoded with the rig file's
//!   `depth_scale` (m), whether or not it lies in the camera's range;
//! - the points its processed view keeps on the body: in the booth volume,
//!   off the floor, before voxel downsampling.
//!
//! The rules, in this order (the first that fires names the cause), each
//! against the other usable cameras of the same shot:
//! 1. **no depth**: under [`ScreenOptions::min_depth_share`] of the pixels
//!    hold depth — a lens cap or a cover, or a failing sensor;
//! 2. **scale**: the median depth is more than [`ScreenOptions::max_depth_ratio`]
//!    times larger or smaller than the median of the others' medians — in a
//!    booth every camera stands 1-3 m from the customer, so a factor of 5 or
//!    10 is a `depth_scale` that does not match the sensor (judged only when
//!    at least two other cameras have depth);
//! 3. **off the body**: its view keeps fewer than
//!    [`ScreenOptions::min_points_share`] of the median of the others' kept
//!    points (and fewer than [`ScreenOptions::min_points`] counts as that
//!    too) — the camera has moved or turned, or its `camera_to_world` is
//!    wrong.
//!
//! The thresholds are wide on purpose: a camera that sees less of the body
//! (an arm in front of it, a bag on the floor) stays in the merge and the
//! capture quality gate reports it ("no camera blocked"); the screen only
//! removes views that would corrupt the merge or that hold nothing.

use serde::{Deserialize, Serialize};

use crate::io::depth_png::DepthImage;

/// The screen's thresholds (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScreenOptions {
    /// Smallest share of an image's pixels holding depth (default 0.01).
    pub min_depth_share: f64,
    /// Largest factor between a camera's median depth and the others'
    /// (default 2.5: booth cameras differ by well under 2×; a wrong
    /// `depth_scale` is off by 5× or 10×).
    pub max_depth_ratio: f64,
    /// Smallest share of the others' median of kept points (default 0.1).
    pub min_points_share: f64,
    /// Fewest kept points of a usable view, whatever the others keep
    /// (default 50).
    pub min_points: usize,
    /// Fewest usable cameras for a body: at least this share of the rig's
    /// cameras, rounded up (default 0.5: three of six) …
    pub min_camera_share: f64,
    /// … and never fewer than this many (default 2).
    pub min_cameras: usize,
}

impl Default for ScreenOptions {
    fn default() -> Self {
        ScreenOptions {
            min_depth_share: 0.01,
            max_depth_ratio: 2.5,
            min_points_share: 0.1,
            min_points: 50,
            min_camera_share: 0.5,
            min_cameras: 2,
        }
    }
}

impl ScreenOptions {
    /// Usable cameras a rig of `cameras` needs for a body (never more than
    /// it has).
    pub fn cameras_needed(&self, cameras: usize) -> usize {
        let share = (self.min_camera_share.clamp(0.0, 1.0) * cameras as f64).ceil() as usize;
        share.max(self.min_cameras).min(cameras)
    }
}

/// What the screen looks at of one camera's shot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewFigures {
    /// Camera id.
    pub camera: u16,
    /// The rig file's raw units per metre.
    pub depth_scale: f64,
    /// Pixels of the image.
    pub pixels: usize,
    /// Pixels holding depth (raw ≠ 0).
    pub depth_pixels: usize,
    /// Median depth of those pixels (m, decoded with `depth_scale`); `None`
    /// when none holds depth.
    pub median_depth_m: Option<f64>,
    /// Points the processed view keeps on the body (in the volume, off the
    /// floor, before voxel downsampling).
    pub kept_points: usize,
}

impl ViewFigures {
    /// The image's figures; `kept_points` is the processed view's.
    pub fn of_image(camera: u16, depth_scale: f64, image: &DepthImage, kept_points: usize) -> Self {
        let mut raw: Vec<u16> = image.data.iter().copied().filter(|&d| d != 0).collect();
        let median_depth_m = if raw.is_empty() || depth_scale.is_nan() || depth_scale <= 0.0 {
            None
        } else {
            let mid = raw.len() / 2;
            let (_, m, _) = raw.select_nth_unstable(mid);
            Some(f64::from(*m) / depth_scale)
        };
        ViewFigures {
            camera,
            depth_scale,
            pixels: image.data.len(),
            depth_pixels: raw.len(),
            median_depth_m,
            kept_points,
        }
    }
}

/// Why a camera was left out (module docs, rules 1-3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cause", rename_all = "snake_case")]
pub enum Unusable {
    /// Rule 1: (almost) no pixel holds depth.
    NoDepth {
        /// Share of the pixels holding depth.
        depth_share: f64,
    },
    /// Rule 2: the depths are a factor off the other cameras'.
    DepthScale {
        /// This camera's median depth (m).
        median_m: f64,
        /// The median of the other cameras' medians (m).
        others_m: f64,
        /// The rig file's `depth_scale` of this camera.
        depth_scale: f64,
    },
    /// Rule 3: the view keeps (almost) nothing of the body.
    OffBody {
        /// Points kept.
        kept: usize,
        /// The median of the other cameras' kept points.
        others: usize,
    },
}

impl Unusable {
    /// The cause and what to check, in the operator's words.
    pub fn explain(&self) -> String {
        match *self {
            Unusable::NoDepth { depth_share } => format!(
                "its image holds no depth ({:.1} % of the pixels): a lens cap or a cover on the camera, or a failing sensor; uncover it or check its cable",
                100.0 * depth_share
            ),
            Unusable::DepthScale {
                median_m,
                others_m,
                depth_scale,
            } => {
                let (ratio, way) = if median_m < others_m {
                    (others_m / median_m, "small")
                } else {
                    (median_m / others_m, "large")
                };
                format!(
                    "depths are {} too {way} (median {median_m:.2} m, the other cameras {others_m:.2} m): check depth_scale in the rig file (it says {depth_scale} raw units per metre)",
                    scale_factor(ratio)
                )
            }
            Unusable::OffBody { kept, others } => format!(
                "its view keeps {kept} points on the body, the other cameras a median of {others}: the camera has moved or turned, or its camera_to_world in the rig file is wrong; run `scanbooth rig check`"
            ),
        }
    }
}

/// The factor a wrong `depth_scale` most likely is, in words: the nearest of
/// the usual mistakes (2, 5, 10, 100, 1000: another unit, another raw
/// resolution) within 1.5× of `ratio` (cameras stand at somewhat different
/// distances, so the ratio of medians is not the factor itself), else the
/// ratio to one decimal.
fn scale_factor(ratio: f64) -> String {
    const USUAL: [f64; 5] = [2.0, 5.0, 10.0, 100.0, 1000.0];
    let nearest = USUAL
        .into_iter()
        .min_by(|a, b| (ratio / a).ln().abs().total_cmp(&(ratio / b).ln().abs()));
    match nearest {
        Some(f) if (ratio / f).ln().abs() < 1.5f64.ln() => format!("{f:.0}×"),
        _ => format!("{ratio:.1}×"),
    }
}

/// Screens the views of one shot (module docs): per entry of `figures`,
/// `None` when usable or why not. Each camera is judged against the others
/// that pass rule 1 (a camera with no depth does not pull the others'
/// median down).
pub fn screen_views(figures: &[ViewFigures], options: &ScreenOptions) -> Vec<Option<Unusable>> {
    let no_depth = |f: &ViewFigures| {
        let share = f.depth_pixels as f64 / f.pixels.max(1) as f64;
        (share < options.min_depth_share || f.median_depth_m.is_none()).then_some(share)
    };
    figures
        .iter()
        .enumerate()
        .map(|(i, f)| {
            if let Some(depth_share) = no_depth(f) {
                return Some(Unusable::NoDepth { depth_share });
            }
            let others: Vec<&ViewFigures> = figures
                .iter()
                .enumerate()
                .filter(|&(j, o)| j != i && no_depth(o).is_none())
                .map(|(_, o)| o)
                .collect();
            let median_m = f.median_depth_m?;
            let mut medians: Vec<f64> = others.iter().filter_map(|o| o.median_depth_m).collect();
            if medians.len() >= 2 {
                let others_m = median_f64(&mut medians);
                let ratio = median_m / others_m;
                if others_m > 0.0
                    && !(ratio <= options.max_depth_ratio && ratio >= 1.0 / options.max_depth_ratio)
                {
                    return Some(Unusable::DepthScale {
                        median_m,
                        others_m,
                        depth_scale: f.depth_scale,
                    });
                }
            }
            let mut kept: Vec<f64> = others.iter().map(|o| o.kept_points as f64).collect();
            let others_kept = if kept.is_empty() {
                0.0
            } else {
                median_f64(&mut kept)
            };
            let enough = (options.min_points_share * others_kept).max(options.min_points as f64);
            ((f.kept_points as f64) < enough).then_some(Unusable::OffBody {
                kept: f.kept_points,
                others: others_kept.round() as usize,
            })
        })
        .collect()
}

/// The median of a non-empty slice (the upper one of an even count).
fn median_f64(values: &mut [f64]) -> f64 {
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figures(camera: u16, median_m: f64, kept: usize) -> ViewFigures {
        ViewFigures {
            camera,
            depth_scale: 1000.0,
            pixels: 76_800,
            depth_pixels: 30_000,
            median_depth_m: Some(median_m),
            kept_points: kept,
        }
    }

    fn booth() -> Vec<ViewFigures> {
        (0..6)
            .map(|c| figures(c, 1.6 + 0.1 * f64::from(c), 9_000 + 300 * usize::from(c)))
            .collect()
    }

    #[test]
    fn a_sound_booth_passes_every_camera() {
        let verdicts = screen_views(&booth(), &ScreenOptions::default());
        assert_eq!(verdicts, vec![None; 6]);
    }

    #[test]
    fn a_depth_scale_ten_times_too_large_is_named_with_its_factor() {
        let mut views = booth();
        // depth_scale 10 000 instead of 1 000: every depth reads 10× smaller.
        views[1].depth_scale = 10_000.0;
        views[1].median_depth_m = Some(0.19);
        views[1].kept_points = 0;
        let verdicts = screen_views(&views, &ScreenOptions::default());
        let why = verdicts[1].as_ref().unwrap();
        assert!(matches!(why, Unusable::DepthScale { .. }), "{why:?}");
        let text = why.explain();
        assert!(
            text.starts_with("depths are 10× too small (median 0.19 m, the other cameras 1.90 m)"),
            "{text}"
        );
        assert!(text.contains("check depth_scale in the rig file (it says 10000"));
        assert!(
            verdicts
                .iter()
                .enumerate()
                .all(|(i, v)| i == 1 || v.is_none())
        );
    }

    #[test]
    fn depths_five_times_too_large_are_named() {
        let mut views = booth();
        views[4].median_depth_m = Some(5.0 * 1.8);
        let text = screen_views(&views, &ScreenOptions::default())[4]
            .as_ref()
            .unwrap()
            .explain();
        assert!(
            text.starts_with("depths are 5× too large (median 9.00 m, the other cameras 1.80 m)"),
            "{text}"
        );
    }

    #[test]
    fn a_lens_cap_is_no_depth_and_does_not_pull_the_others_down() {
        let mut views = booth();
        views[0].depth_pixels = 0;
        views[0].median_depth_m = None;
        views[0].kept_points = 0;
        let verdicts = screen_views(&views, &ScreenOptions::default());
        assert_eq!(verdicts[0], Some(Unusable::NoDepth { depth_share: 0.0 }));
        assert!(verdicts[0].as_ref().unwrap().explain().contains("lens cap"));
        assert!(verdicts[1..].iter().all(Option::is_none));
    }

    #[test]
    fn a_turned_camera_keeps_no_body_and_is_told_to_run_rig_check() {
        let mut views = booth();
        views[3].kept_points = 120;
        let verdicts = screen_views(&views, &ScreenOptions::default());
        let Some(Unusable::OffBody { kept, others }) = verdicts[3] else {
            panic!("{:?}", verdicts[3]);
        };
        assert_eq!((kept, others), (120, 9_600));
        assert!(
            verdicts[3]
                .as_ref()
                .unwrap()
                .explain()
                .contains("run `scanbooth rig check`")
        );
        // A camera that sees a third of what the others see stays.
        views[3].kept_points = 3_000;
        assert_eq!(screen_views(&views, &ScreenOptions::default())[3], None);
    }

    #[test]
    fn the_factor_is_the_usual_mistake_nearest_the_ratio() {
        let words: Vec<String> = [9.0, 11.5, 4.2, 6.1, 1.9, 3.3, 130.0, 30.0]
            .into_iter()
            .map(scale_factor)
            .collect();
        assert_eq!(
            words,
            ["10×", "10×", "5×", "5×", "2×", "3.3×", "100×", "30.0×"]
        );
    }

    #[test]
    fn cameras_needed_is_half_the_rig_and_at_least_two() {
        let o = ScreenOptions::default();
        assert_eq!(
            [1, 2, 3, 4, 5, 6, 8].map(|n| o.cameras_needed(n)),
            [1, 2, 2, 2, 3, 3, 4]
        );
    }
}
