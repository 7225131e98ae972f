//! The fit's plausibility self-check: before a fit is accepted (and any
//! output written) its result is held against what the scan itself says.
//!
//! | check | measured | fails when |
//! |---|---|---|
//! | `residuals` | scan → model mean, inlier fraction | mean > [`ResidualBound::mean`] or inliers < [`ResidualBound::inliers`] (the fit's `plausible_mean`, `plausible_inliers`) |
//! | `stature` | `top(fit) − top(scan)` | the fit's top lies more than [`CheckOptions::short_m`] below the scan's or more than [`CheckOptions::tall_m`] above it |
//! | `floor` | lowest vertex of the fit − floor | more than [`CheckOptions::floor_m`] above or below the floor |
//! | `facing` | the fitted hips' facing against the feet's | apart by more than [`CheckOptions::facing_deg`] (only with feet that agree within [`FEET_AGREEMENT_DEG`]) |
//! | `left_right` | each hand's and foot's offset along the hips' left axis | a left hand or foot right of its partner by more than [`CheckOptions::swap_m`] |
//! | `limbs_on_scan` | per limb segment (upper arm, forearm, thigh, shin), the median distance of its skin to the scan | above [`CheckOptions::limb_m`] plus the whole body's median distance to the scan (the sensor's noise: a limb inside the trunk or in the air) |
//! | `scan_explained` | share of the scan's points above the feet band ([`super::evidence::FEET_HIGH_M`]) farther than [`CheckOptions::unexplained_m`] from every vertex of the fit | above [`CheckOptions::unexplained_share`] (a raised arm the fit left against the trunk: its skin lies on the scan, but the arm's points have no body near them) |
//!
//! `top(scan)` is a robust maximum: the height below which all but
//! [`TOP_IGNORED`] of the scan's points (at least 3) lie, so a stray point
//! above the head does not count. The fit's top is its highest vertex. A
//! check that cannot be made on this scan (no feet seen, unreliable feet)
//! is `not_checked` with the reason, never `pass`.
//!
//! The hips' frame: `left = c(LeftUpLeg) − c(RightUpLeg)` (centroids of the
//! vertices each thigh bone dominates), taken horizontally; the body faces
//! `±left × up`, the sign fixed on the canonical mesh, which faces +Z. Its
//! yaw is degrees about +Y from +Z, positive towards +X, as the facing
//! trials count it.
//!
//! Frames and units: booth world (m, +Y up, floor at y = 0); degrees.

use super::FitModel;
use super::evidence::FeetEvidence;
use super::evidence::{FEET_AGREEMENT_DEG, wrap_deg};
use super::stats::ResidualStats;
use crate::geom::KdTree;
use glam::{DVec3, Vec3};
use serde::Serialize;

/// Share of the scan's highest points ignored by its robust top.
pub const TOP_IGNORED: f64 = 0.0005;
/// The scan shows feet when at least this many points lie in the feet band
/// (between [`super::evidence::FEET_LOW_M`] and
/// [`super::evidence::FEET_HIGH_M`] above the floor).
pub const MIN_FEET_POINTS: usize = 40;

/// The self-check's bounds and what a failed check leads to.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckOptions {
    /// The fit's top more than this below the scan's top fails (m).
    pub short_m: f64,
    /// The fit's top more than this above the scan's top fails (m): the
    /// top of a tall customer's head may be out of every camera's view, so
    /// this side is looser.
    pub tall_m: f64,
    /// The fit's lowest vertex further than this from the floor fails (m).
    pub floor_m: f64,
    /// The hips' facing further than this from the feet's fails (degrees).
    pub facing_deg: f64,
    /// A left hand or foot further than this on the right of its partner
    /// (along the hips' left axis) fails (m).
    pub swap_m: f64,
    /// A limb whose skin lies further than this from the scan, median over
    /// its vertices, beyond the whole body's median (the model → scan
    /// median: what the sensor's noise puts between any skin and the scan)
    /// fails (m).
    pub limb_m: f64,
    /// Fits from other facings tried when a check fails, or when the
    /// facing is uncertain ([`CheckOptions::rival_margin`]); 0: none.
    pub retries: usize,
    /// With no reliable feet, a facing trial at least 90° from the kept one
    /// whose score is within this fraction of the kept one's is fitted too,
    /// and the better fit that passes is kept.
    pub rival_margin: f64,
    /// A first fit holding less than this share of the scan within the
    /// inlier distance has its half turn fitted too (its facing is in
    /// doubt).
    pub rival_inliers: f64,
    /// A scan point above the feet band farther than this from every vertex
    /// of the fitted body is unexplained (m).
    pub unexplained_m: f64,
    /// More than this share of the scan's points above the feet band
    /// unexplained fails (0-1).
    pub unexplained_share: f64,
    /// A fit that passes every check is kept only when its
    /// [`crate::fit::fit_score`] is within this fraction of the best fit
    /// tried, passing or not: a retry that passes but explains the scan
    /// much worse than a failed fit is more likely a wrong facing than the
    /// body (docs/quality.md, "Retries").
    pub keep_margin: f64,
}

impl Default for CheckOptions {
    /// Measured on the accuracy benchmark's evaluation population and the
    /// robustness sweep (docs/quality.md, "The fit's self-check").
    fn default() -> Self {
        CheckOptions {
            short_m: 0.04,
            tall_m: 0.08,
            floor_m: 0.035,
            facing_deg: 60.0,
            swap_m: 0.03,
            limb_m: 0.03,
            retries: 2,
            rival_margin: 0.10,
            rival_inliers: 0.7,
            unexplained_m: 0.08,
            unexplained_share: 0.0025,
            keep_margin: 0.25,
        }
    }
}

/// A check's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckVerdict {
    /// Within its bound.
    Pass,
    /// Outside its bound.
    Fail,
    /// Could not be made on this scan (the message says why).
    NotChecked,
}

/// One check of a fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitCheck {
    /// `residuals`, `stature`, `floor`, `facing`, `left_right`,
    /// `limbs_on_scan`, `scan_explained`.
    pub id: &'static str,
    /// The outcome.
    pub verdict: CheckVerdict,
    /// What was measured (mm, degrees or %, see `unit`), when measured.
    pub measured: Option<f64>,
    /// The bound it was held against (same unit).
    pub bound: Option<f64>,
    /// `mm`, `deg` or `%`.
    pub unit: &'static str,
    /// In the operator's words.
    pub message: String,
}

/// Every check of one fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitChecks {
    /// In the order of the module table.
    pub checks: Vec<FitCheck>,
    /// No check failed.
    pub passed: bool,
    /// Wall time of the checks, part labels included (ms; set by the fit).
    pub time_ms: f64,
}

impl FitChecks {
    /// The failed checks' messages, joined for an error.
    pub fn failures(&self) -> String {
        self.checks
            .iter()
            .filter(|c| c.verdict == CheckVerdict::Fail)
            .map(|c| format!("{}: {}", c.id, c.message))
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// Ids of the failed checks.
    pub fn failed_ids(&self) -> Vec<&'static str> {
        self.checks
            .iter()
            .filter(|c| c.verdict == CheckVerdict::Fail)
            .map(|c| c.id)
            .collect()
    }
}

/// Which part of the body a vertex belongs to, for the checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Arm(Side),
    Leg(Side),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Left,
    Right,
}

/// Per vertex: the limb it belongs to, and whether it is hand / foot /
/// thigh skin (by its dominant bone's ancestry).
#[derive(Debug, Clone, Default)]
pub struct PartLabels {
    limb: Vec<Option<(Part, Tip)>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tip {
    /// The limb's end (hand or foot).
    End,
    /// The limb's root bone itself (upper arm or thigh).
    Root,
    /// Between.
    Middle,
}

impl PartLabels {
    /// Labels from the model's skin weights and skeleton.
    pub fn new(model: &FitModel<'_>) -> PartLabels {
        let enc = model.encoding;
        let names = &enc.embedding().bone_names;
        let parents = &enc.embedding().parents;
        let find = |n: &str| names.iter().position(|b| b == n);
        let roots = [
            (Part::Arm(Side::Left), find("LeftArm"), find("LeftHand")),
            (Part::Arm(Side::Right), find("RightArm"), find("RightHand")),
            (Part::Leg(Side::Left), find("LeftUpLeg"), find("LeftFoot")),
            (
                Part::Leg(Side::Right),
                find("RightUpLeg"),
                find("RightFoot"),
            ),
        ];
        let is_under = |mut b: usize, top: usize| loop {
            if b == top {
                return true;
            }
            match parents.get(b).copied().flatten() {
                Some(p) => b = p as usize,
                None => return false,
            }
        };
        let n = enc.weights().vertex_count();
        let limb = (0..n)
            .map(|i| {
                let dominant = enc
                    .weights()
                    .vertex(i)
                    .iter()
                    .max_by(|a, b| a.weight.total_cmp(&b.weight))
                    .map(|w| w.bone as usize)?;
                roots.iter().find_map(|&(part, root, end)| {
                    let root = root?;
                    if !is_under(dominant, root) {
                        return None;
                    }
                    let tip = if dominant == root {
                        Tip::Root
                    } else if end.is_some_and(|e| is_under(dominant, e)) {
                        Tip::End
                    } else {
                        Tip::Middle
                    };
                    Some((part, tip))
                })
            })
            .collect();
        PartLabels { limb }
    }

    fn centroid(&self, v: &[DVec3], part: Part, tip: Tip) -> Option<DVec3> {
        let (sum, n) = self
            .limb
            .iter()
            .zip(v)
            .filter(|(l, _)| **l == Some((part, tip)))
            .fold((DVec3::ZERO, 0usize), |(s, n), (_, p)| (s + *p, n + 1));
        (n > 0).then(|| sum / n as f64)
    }

    /// The hips' horizontal left axis (unit) of a body.
    fn left_axis(&self, v: &[DVec3]) -> Option<DVec3> {
        let l = self.centroid(v, Part::Leg(Side::Left), Tip::Root)?;
        let r = self.centroid(v, Part::Leg(Side::Right), Tip::Root)?;
        let d = DVec3::new(l.x - r.x, 0.0, l.z - r.z);
        (d.length() > 1e-6).then(|| d.normalize())
    }
}

/// What the checks look at.
pub struct CheckInput<'a> {
    /// The scan's points (world m).
    pub scan: &'a [Vec3],
    /// A kd-tree over (a subsample of) the scan.
    pub tree: &'a KdTree,
    /// The fitted body in the scan pose (world m).
    pub posed: &'a [DVec3],
    /// The same body in the canonical pose (faces +Z).
    pub canonical: &'a [DVec3],
    /// The fit's residuals.
    pub residuals: &'a ResidualStats,
    /// The feet's evidence, when the scan showed feet.
    pub feet: Option<&'a FeetEvidence>,
    /// The parts of the model's vertices.
    pub labels: &'a PartLabels,
}

/// Whether the scan shows feet: at least [`MIN_FEET_POINTS`] points in the
/// feet band above the floor (y = 0).
pub fn feet_shown(scan: &[Vec3]) -> bool {
    scan.iter()
        .filter(|p| {
            (super::evidence::FEET_LOW_M..super::evidence::FEET_HIGH_M).contains(&f64::from(p.y))
        })
        .take(MIN_FEET_POINTS)
        .count()
        >= MIN_FEET_POINTS
}

/// The robust top of `points` (module docs), or `None` for no points.
pub fn robust_top(points: &[Vec3]) -> Option<f64> {
    let mut ys: Vec<f64> = points
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| f64::from(p.y))
        .collect();
    if ys.is_empty() {
        return None;
    }
    let skip = ((ys.len() as f64 * TOP_IGNORED).ceil() as usize)
        .max(3)
        .min(ys.len() - 1);
    let k = ys.len() - 1 - skip;
    ys.select_nth_unstable_by(k, f64::total_cmp);
    Some(ys[k])
}

/// The yaw (degrees about +Y from +Z, positive towards +X) a body faces,
/// from its hips (module docs); `sign` fixed on the canonical body.
fn hips_yaw(labels: &PartLabels, v: &[DVec3], sign: f64) -> Option<f64> {
    let left = labels.left_axis(v)?;
    let forward = sign * left.cross(DVec3::Y);
    Some(forward.x.atan2(forward.z).to_degrees())
}

fn check(
    id: &'static str,
    fail: bool,
    measured: f64,
    bound: f64,
    unit: &'static str,
    message: String,
) -> FitCheck {
    FitCheck {
        id,
        verdict: if fail {
            CheckVerdict::Fail
        } else {
            CheckVerdict::Pass
        },
        measured: Some(measured),
        bound: Some(bound),
        unit,
        message,
    }
}

fn not_checked(id: &'static str, unit: &'static str, why: &str) -> FitCheck {
    FitCheck {
        id,
        verdict: CheckVerdict::NotChecked,
        measured: None,
        bound: None,
        unit,
        message: why.to_string(),
    }
}

/// The residual bound of the `residuals` check: the fit's
/// `plausible_mean` (m) and `plausible_inliers` (share).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualBound {
    /// Largest scan → model mean (m).
    pub mean: f64,
    /// Smallest inlier fraction.
    pub inliers: f64,
}

/// Runs every check of the module table on one fit.
pub fn self_check(input: &CheckInput<'_>, bound: ResidualBound, o: &CheckOptions) -> FitChecks {
    let mut checks = Vec::with_capacity(7);
    let r = input.residuals;
    let residual_ok = r.scan_to_model_mean <= bound.mean && r.inlier_fraction >= bound.inliers;
    checks.push(check(
        "residuals",
        !residual_ok,
        r.scan_to_model_mean * 1e3,
        bound.mean * 1e3,
        "mm",
        format!(
            "scan → model mean {:.1} mm (bound {:.1} mm), inlier fraction {:.2} within {:.0} mm (bound {:.2})",
            r.scan_to_model_mean * 1e3,
            bound.mean * 1e3,
            r.inlier_fraction,
            r.inlier_threshold * 1e3,
            bound.inliers
        ),
    ));
    let fit_top = input.posed.iter().map(|p| p.y).fold(f64::NAN, f64::max);
    checks.push(match robust_top(input.scan) {
        Some(scan_top) if fit_top.is_finite() => {
            let d = fit_top - scan_top;
            let (fail, bound) = if d < 0.0 {
                (-d > o.short_m, o.short_m)
            } else {
                (d > o.tall_m, o.tall_m)
            };
            check(
                "stature",
                fail,
                d * 1e3,
                bound * 1e3,
                "mm",
                format!(
                    "the fitted body's top is {:.0} mm {} the scan's (bound {:.0} mm)",
                    d.abs() * 1e3,
                    if d < 0.0 { "below" } else { "above" },
                    bound * 1e3
                ),
            )
        }
        _ => not_checked("stature", "mm", "the scan or the fit has no points"),
    });
    let soles = input.posed.iter().map(|p| p.y).fold(f64::NAN, f64::min);
    checks.push(if !feet_shown(input.scan) {
        not_checked(
            "floor",
            "mm",
            "the scan shows no feet near the floor, so the soles cannot be held to it",
        )
    } else {
        check(
            "floor",
            soles.abs() > o.floor_m,
            soles * 1e3,
            o.floor_m * 1e3,
            "mm",
            format!(
                "the fitted soles are {:.0} mm {} the floor (bound {:.0} mm)",
                soles.abs() * 1e3,
                if soles < 0.0 { "below" } else { "above" },
                o.floor_m * 1e3
            ),
        )
    });
    // The hips' sign: the canonical body faces +Z.
    let sign = input
        .labels
        .left_axis(input.canonical)
        .map(|l| l.cross(DVec3::Y).z.signum());
    let yaw = sign.and_then(|s| hips_yaw(input.labels, input.posed, s));
    checks.push(match (input.feet, yaw) {
        (Some(f), Some(yaw)) if f.disagreement_deg <= FEET_AGREEMENT_DEG => {
            let d = wrap_deg(yaw - f.yaw_deg).abs();
            check(
                "facing",
                d > o.facing_deg,
                d,
                o.facing_deg,
                "deg",
                format!(
                    "the fitted body faces {yaw:.0}°, the feet point {:.0}°: {d:.0}° apart (bound {:.0}°)",
                    f.yaw_deg, o.facing_deg
                ),
            )
        }
        (_, None) => not_checked("facing", "deg", "the model has no thigh bones to face by"),
        _ => not_checked(
            "facing",
            "deg",
            "the scan's feet give no firm facing (too few points, or more than 35° apart)",
        ),
    });
    checks.push(left_right(input, o));
    checks.push(limbs_on_scan(input, o));
    checks.push(scan_explained(input, o));
    let passed = checks.iter().all(|c| c.verdict != CheckVerdict::Fail);
    FitChecks {
        checks,
        passed,
        time_ms: 0.0,
    }
}

fn left_right(input: &CheckInput<'_>, o: &CheckOptions) -> FitCheck {
    let labels = input.labels;
    // The canonical body's left is +left_axis by construction; a swapped
    // pair sits on the wrong side along the posed hips' left axis.
    let Some(left) = labels.left_axis(input.posed) else {
        return not_checked("left_right", "mm", "the model has no thigh bones");
    };
    let mut worst: Option<(f64, &'static str)> = None;
    for (name, l, r) in [
        ("hand", Part::Arm(Side::Left), Part::Arm(Side::Right)),
        ("foot", Part::Leg(Side::Left), Part::Leg(Side::Right)),
    ] {
        let (Some(cl), Some(cr)) = (
            labels.centroid(input.posed, l, Tip::End),
            labels.centroid(input.posed, r, Tip::End),
        ) else {
            continue;
        };
        let offset = (cl - cr).dot(left);
        if worst.is_none_or(|(w, _)| offset < w) {
            worst = Some((offset, name));
        }
    }
    match worst {
        Some((offset, name)) => check(
            "left_right",
            offset < -o.swap_m,
            offset * 1e3,
            -o.swap_m * 1e3,
            "mm",
            if offset < -o.swap_m {
                format!(
                    "the fitted left and right {name} are swapped: the left one lies {:.0} mm right of the right one",
                    -offset * 1e3
                )
            } else {
                format!(
                    "each hand and foot on its own side (the left {name} {:.0} mm left of the right one, the least of them)",
                    offset * 1e3
                )
            },
        ),
        None => not_checked("left_right", "mm", "the model has no hand or foot bones"),
    }
}

fn limbs_on_scan(input: &CheckInput<'_>, o: &CheckOptions) -> FitCheck {
    let mut worst: Option<(f64, &'static str)> = None;
    // Per segment (upper arm, forearm, thigh, shin), without the limb's end:
    // the finely tessellated hand holds most of an arm's vertices, and a
    // forearm off the scan hides in the median of a whole arm whose upper
    // arm is on it.
    for (name, part, tip) in [
        ("left upper arm", Part::Arm(Side::Left), Tip::Root),
        ("left forearm", Part::Arm(Side::Left), Tip::Middle),
        ("right upper arm", Part::Arm(Side::Right), Tip::Root),
        ("right forearm", Part::Arm(Side::Right), Tip::Middle),
        ("left thigh", Part::Leg(Side::Left), Tip::Root),
        ("left shin", Part::Leg(Side::Left), Tip::Middle),
        ("right thigh", Part::Leg(Side::Right), Tip::Root),
        ("right shin", Part::Leg(Side::Right), Tip::Middle),
    ] {
        let mut d: Vec<f64> = input
            .labels
            .limb
            .iter()
            .zip(input.posed)
            .filter(|(l, _)| **l == Some((part, tip)))
            .filter_map(|(_, v)| {
                input
                    .tree
                    .nearest(v.as_vec3())
                    .map(|nb| f64::from(nb.dist_sq).sqrt())
            })
            .collect();
        if d.is_empty() {
            continue;
        }
        let k = d.len() / 2;
        d.select_nth_unstable_by(k, f64::total_cmp);
        let median = d[k];
        if worst.is_none_or(|(w, _)| median > w) {
            worst = Some((median, name));
        }
    }
    let bound = o.limb_m + input.residuals.model_to_scan_median.max(0.0);
    match worst {
        Some((median, name)) => check(
            "limbs_on_scan",
            median > bound,
            median * 1e3,
            bound * 1e3,
            "mm",
            format!(
                "the {name}'s skin lies {:.0} mm from the scan (median; bound {:.0} mm){}",
                median * 1e3,
                bound * 1e3,
                if median > bound {
                    ": the limb was fitted inside the trunk or in the air"
                } else {
                    ""
                }
            ),
        ),
        None => not_checked("limbs_on_scan", "mm", "the model has no limb bones"),
    }
}

/// At most this many scan points are held against the fit by
/// `scan_explained` (an even subsample).
pub const EXPLAINED_SAMPLES: usize = 20_000;

fn scan_explained(input: &CheckInput<'_>, o: &CheckOptions) -> FitCheck {
    let is_above = |p: &&Vec3| p.is_finite() && f64::from(p.y) > super::evidence::FEET_HIGH_M;
    let above = input.scan.iter().filter(is_above).count();
    let body: Vec<Vec3> = input
        .posed
        .iter()
        .map(|v| v.as_vec3())
        .filter(|v| v.is_finite())
        .collect();
    if above == 0 || body.is_empty() {
        return not_checked(
            "scan_explained",
            "%",
            "the scan has no points above the feet, or the fit no vertices",
        );
    }
    let stride = above.div_ceil(EXPLAINED_SAMPLES).max(1);
    let queries: Vec<Vec3> = input
        .scan
        .iter()
        .filter(is_above)
        .step_by(stride)
        .copied()
        .collect();
    let tree = KdTree::build(&body);
    let far_sq = (o.unexplained_m * o.unexplained_m) as f32;
    let far = tree
        .nearest_batch(&queries)
        .iter()
        .filter(|nb| nb.is_none_or(|nb| nb.dist_sq > far_sq))
        .count();
    let share = far as f64 / queries.len() as f64;
    check(
        "scan_explained",
        share > o.unexplained_share,
        share * 100.0,
        o.unexplained_share * 100.0,
        "%",
        format!(
            "{:.2} % of the scan above the feet lies more than {:.0} mm from the fitted body (bound {:.2} %){}",
            share * 100.0,
            o.unexplained_m * 1e3,
            o.unexplained_share * 100.0,
            if share > o.unexplained_share {
                ": part of the body (a raised arm?) was not followed by the fit"
            } else {
                ""
            }
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::jacobian::{Evaluator, FitState};
    use crate::model::Model;
    use glam::DQuat;

    fn mean_body() -> (PartLabels, Vec<DVec3>) {
        let model = Model::embedded_default().expect("the embedded model loads");
        let fm = FitModel {
            encoding: model.local().expect("a local-encoding model"),
            pca: model.pca(),
            triangles: model.triangles(),
        };
        let ev = Evaluator::new(&fm, 4).expect("evaluator");
        let state = FitState {
            pose: fm.encoding.embedding().canonical_pose(),
            beta: vec![0.0; 4],
        };
        let v = ev.vertices(&ev.pose(&state).expect("pose"));
        (PartLabels::new(&fm), v)
    }

    #[test]
    fn the_hips_give_the_facing_and_each_side_its_limbs() {
        let (labels, canonical) = mean_body();
        let sign = labels
            .left_axis(&canonical)
            .map(|l| l.cross(DVec3::Y).z.signum())
            .expect("thighs");
        let yaw0 = hips_yaw(&labels, &canonical, sign).expect("yaw");
        assert!(yaw0.abs() < 1.0, "canonical yaw {yaw0}");
        // Turned 30° about +Y (towards +X): the hips say 30°.
        let turn = DQuat::from_rotation_y(30f64.to_radians());
        let turned: Vec<DVec3> = canonical.iter().map(|p| turn * *p).collect();
        let yaw = hips_yaw(&labels, &turned, sign).expect("yaw");
        assert!((yaw - yaw0 - 30.0).abs() < 1e-6, "turned yaw {yaw}");
        // Hands and feet on their sides: the feet 0.1-0.4 m apart, the hands
        // further.
        let left = labels.left_axis(&canonical).expect("left axis");
        let apart = |part_l, part_r| {
            let l = labels.centroid(&canonical, part_l, Tip::End).expect("left");
            let r = labels
                .centroid(&canonical, part_r, Tip::End)
                .expect("right");
            (l - r).dot(left)
        };
        let feet = apart(Part::Leg(Side::Left), Part::Leg(Side::Right));
        let hands = apart(Part::Arm(Side::Left), Part::Arm(Side::Right));
        assert!((0.1..0.6).contains(&feet), "feet {feet} hands {hands}");
        assert!(hands > feet, "hands {hands} feet {feet}");
    }

    #[test]
    fn crossed_hands_fail_and_name_the_pair() {
        let (labels, mut posed) = mean_body();
        let left = labels
            .centroid(&posed, Part::Arm(Side::Left), Tip::End)
            .unwrap();
        let right = labels
            .centroid(&posed, Part::Arm(Side::Right), Tip::End)
            .unwrap();
        // Each hand carried past the other (arms crossed in front).
        for (l, p) in labels.limb.iter().zip(posed.iter_mut()) {
            match l {
                Some((Part::Arm(Side::Left), Tip::End)) => *p += (right - left) * 1.2,
                Some((Part::Arm(Side::Right), Tip::End)) => *p += (left - right) * 1.2,
                _ => {}
            }
        }
        let tree = KdTree::build(&[Vec3::ZERO]);
        let input = CheckInput {
            scan: &[],
            tree: &tree,
            posed: &posed,
            canonical: &posed,
            residuals: &ResidualStats::default(),
            feet: None,
            labels: &labels,
        };
        let c = left_right(&input, &CheckOptions::default());
        assert_eq!(c.verdict, CheckVerdict::Fail);
        assert!(
            c.message.contains("right hand are swapped"),
            "{}",
            c.message
        );
        assert!(c.measured.unwrap() < -100.0, "{:?}", c.measured);
    }

    #[test]
    fn scan_the_body_does_not_explain_fails_with_its_share() {
        let (labels, mut posed) = mean_body();
        let floor = posed.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let right = posed.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
        for p in &mut posed {
            p.y -= floor;
        }
        // The scan: the body's own skin (every vertex) ...
        let scan: Vec<Vec3> = posed.iter().map(|p| p.as_vec3()).collect();
        let above = scan
            .iter()
            .filter(|p| f64::from(p.y) > crate::fit::evidence::FEET_HIGH_M)
            .count();
        // (The scan's tree is not used by this check.)
        let tree = KdTree::build(&[Vec3::ZERO]);
        let residuals = ResidualStats::default();
        let o = CheckOptions::default();
        let input = CheckInput {
            scan: &scan,
            tree: &tree,
            posed: &posed,
            canonical: &posed,
            residuals: &residuals,
            feet: None,
            labels: &labels,
        };
        let clean = scan_explained(&input, &o);
        assert_eq!(clean.verdict, CheckVerdict::Pass, "{}", clean.message);
        assert!(clean.measured.unwrap() < 0.01, "{:?}", clean.measured);
        // ... and an arm the fit did not follow: 2 % more points 30 cm right
        // of the body at shoulder height.
        let extra = above / 50;
        let mut with_arm = scan.clone();
        with_arm.extend((0..extra).map(|i| {
            Vec3::new(
                (right + 0.3) as f32 + (i % 10) as f32 * 0.01,
                1.4 + (i / 10) as f32 * 1e-3,
                0.0,
            )
        }));
        let input = CheckInput {
            scan: &with_arm,
            ..input
        };
        let arm = scan_explained(&input, &o);
        assert_eq!(arm.verdict, CheckVerdict::Fail, "{}", arm.message);
        let share = 100.0 * extra as f64 / (above + extra) as f64;
        assert!(
            (arm.measured.unwrap() - share).abs() < 0.1,
            "{:?} against {share}",
            arm.measured
        );
        assert!(arm.message.contains("more than 80 mm"), "{}", arm.message);
    }

    #[test]
    fn the_robust_top_ignores_stray_points() {
        let mut pts: Vec<Vec3> = (0..10_000)
            .map(|i| Vec3::new(0.0, i as f32 * 1e-4, 0.0))
            .collect();
        pts.push(Vec3::new(0.0, 3.0, 0.0));
        pts.push(Vec3::new(0.0, f32::NAN, 0.0));
        let top = robust_top(&pts).unwrap();
        // 10,001 finite points, 6 ignored: the 7th highest.
        assert!((top - 0.9994).abs() < 1e-6, "{top}");
        assert_eq!(robust_top(&[]), None);
    }
}
