//! Do neighbouring views agree where the rig says they overlap? (The
//! health module's check 4; thresholds and the culprit rule are in the
//! module docs of [`crate::health`].)
//!
//! **Prediction (rig only).** The floor plane `y = h` is cut into
//! [`CELL_M`] (10 cm) square cells over `|x|, |z| ≤` the largest horizontal
//! camera distance from the axis plus the largest `depth_max` (at most
//! [`MAX_GRID_HALF_M`]). A camera sees a cell when the cell centre, in its
//! frame (`world_to_camera = camera_to_world⁻¹`), lies within its depth
//! range, projects inside its image (pinhole, distortion ignored: a cell is
//! coarser than the lens' displacement) and is seen at an incidence below
//! [`MAX_INCIDENCE_DEG`] (sensors drop grazing pixels). Two cameras sharing
//! at least [`MIN_SHARED_CELLS`] cells should overlap.
//!
//! **Measurement (data).** Each camera's floor points (world frame, through
//! its recorded pose) in the shared cells; for every point of one camera
//! (at most [`MAX_QUERIES`], evenly strided), its height above the mean of
//! its [`NEIGHBOURS`] nearest points of the other camera, kept when the
//! nearest is within [`MAX_NEIGHBOUR_M`]. The pair's *gap* is the mean of
//! the two directions' medians (a → b, and minus b → a), when each has at
//! least [`MIN_POINTS`] values (one direction alone otherwise).

use std::collections::{BTreeMap, BTreeSet, HashSet};

use glam::{DVec3, Vec3};
use serde::Serialize;

use super::{CheckKind, Finding, Verdict};
use crate::calib::{Camera, Rig};
use crate::geom::{KdTree, RigidTransform};

/// Edge of a floor cell (m).
pub const CELL_M: f64 = 0.1;
/// Largest half-size of the floor grid (m).
pub const MAX_GRID_HALF_M: f64 = 10.0;
/// A cell seen at a larger incidence (from the floor normal) does not count.
pub const MAX_INCIDENCE_DEG: f64 = 70.0;
/// Cells two cameras must share to be predicted to overlap (0.25 m²).
pub const MIN_SHARED_CELLS: usize = 25;
/// Neighbours averaged for a point's height above the other view.
pub const NEIGHBOURS: usize = 8;
/// A point whose nearest neighbour in the other view is further is skipped (m).
pub const MAX_NEIGHBOUR_M: f32 = 0.25;
/// Fewest points (per direction) for a gap.
pub const MIN_POINTS: usize = 50;
/// Most query points per direction.
pub const MAX_QUERIES: usize = 4000;
/// A gap above this is a disagreement (m).
pub const GAP_FAIL_M: f64 = 0.03;
/// A camera with at most this many floor points where a neighbour sees the
/// floor (and the rig predicts overlap) gets a warning.
pub const FEW_POINTS: usize = 10;

type Cell = (i32, i32);

/// A camera pair the rig predicts to overlap on the floor.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictedOverlap {
    /// The smaller camera id.
    pub a: u16,
    /// The larger camera id.
    pub b: u16,
    /// The floor cells both see.
    pub cells: HashSet<Cell>,
}

/// What was measured for one predicted pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairCheck {
    /// The smaller camera id.
    pub a: u16,
    /// The larger camera id.
    pub b: u16,
    /// Floor cells both should see (10 cm squares).
    pub predicted_cells: usize,
    /// Floor points of `a` in those cells.
    pub points_a: usize,
    /// Floor points of `b` in those cells.
    pub points_b: usize,
    /// Height of `a`'s floor above `b`'s there (mm); `None` when not
    /// measurable.
    pub gap_mm: Option<f64>,
    /// Whether the gap is within the tolerance; `None` when not measured.
    pub agree: Option<bool>,
}

fn cell_of(x: f64, z: f64) -> Cell {
    (
        (x / CELL_M).floor().clamp(-1e6, 1e6) as i32,
        (z / CELL_M).floor().clamp(-1e6, 1e6) as i32,
    )
}

/// The floor cells `camera` (at `pose`) sees (module docs).
pub fn cells_seen(
    camera: &Camera,
    pose: &RigidTransform,
    floor_height: f64,
    half: f64,
) -> HashSet<Cell> {
    let world_to_camera = pose.inverse();
    let n = (half / CELL_M).ceil() as i32;
    let cos_max = MAX_INCIDENCE_DEG.to_radians().cos();
    let mut out = HashSet::new();
    for i in -n..n {
        for k in -n..n {
            let centre = DVec3::new(
                (f64::from(i) + 0.5) * CELL_M,
                floor_height,
                (f64::from(k) + 0.5) * CELL_M,
            );
            let q = world_to_camera.apply_point_f64(centre);
            if !(camera.depth_min..=camera.depth_max).contains(&q.z) {
                continue;
            }
            let u = camera.fx * q.x / q.z + camera.cx;
            let v = camera.fy * q.y / q.z + camera.cy;
            if !((-0.5..f64::from(camera.width) - 0.5).contains(&u)
                && (-0.5..f64::from(camera.height) - 0.5).contains(&v))
            {
                continue;
            }
            let to_camera = pose.translation - centre;
            let cos = to_camera.y / to_camera.length();
            if cos < cos_max {
                continue;
            }
            out.insert((i, k));
        }
    }
    out
}

/// The camera pairs of `cameras` (ascending ids, with their `poses`) the
/// rig predicts to overlap on the floor (module docs).
pub fn predict_overlaps(
    rig: &Rig,
    cameras: &[Camera],
    poses: &[RigidTransform],
) -> Vec<PredictedOverlap> {
    let half = cameras
        .iter()
        .zip(poses)
        .map(|(c, p)| {
            let t = p.translation;
            (t.x * t.x + t.z * t.z).sqrt() + c.depth_max
        })
        .fold(0.0, f64::max)
        .min(MAX_GRID_HALF_M);
    let seen: Vec<HashSet<Cell>> = cameras
        .iter()
        .zip(poses)
        .map(|(c, p)| cells_seen(c, p, rig.floor.height, half))
        .collect();
    let mut out = Vec::new();
    for i in 0..cameras.len() {
        for j in i + 1..cameras.len() {
            let cells: HashSet<Cell> = seen[i].intersection(&seen[j]).copied().collect();
            if cells.len() >= MIN_SHARED_CELLS {
                out.push(PredictedOverlap {
                    a: cameras[i].id,
                    b: cameras[j].id,
                    cells,
                });
            }
        }
    }
    out
}

fn in_cells(points: &[Vec3], cells: &HashSet<Cell>) -> Vec<Vec3> {
    points
        .iter()
        .copied()
        .filter(|p| cells.contains(&cell_of(f64::from(p.x), f64::from(p.z))))
        .collect()
}

/// Median height of `from`'s points above `to`'s local floor (m), with
/// the number of points used; `None` below [`MIN_POINTS`].
fn directed_gap(from: &[Vec3], to: &[Vec3]) -> Option<f64> {
    if from.len() < MIN_POINTS || to.len() < MIN_POINTS {
        return None;
    }
    let tree = KdTree::build(to);
    let stride = from.len().div_ceil(MAX_QUERIES).max(1);
    let max_sq = MAX_NEIGHBOUR_M * MAX_NEIGHBOUR_M;
    let mut gaps: Vec<f64> = from
        .iter()
        .step_by(stride)
        .filter_map(|p| {
            let near = tree.k_nearest(*p, NEIGHBOURS);
            let first = near.first()?;
            if first.dist_sq > max_sq {
                return None;
            }
            let mean_y =
                near.iter().map(|n| f64::from(to[n.index].y)).sum::<f64>() / near.len() as f64;
            Some(f64::from(p.y) - mean_y)
        })
        .collect();
    if gaps.len() < MIN_POINTS {
        return None;
    }
    gaps.sort_unstable_by(f64::total_cmp);
    Some(gaps[gaps.len() / 2])
}

/// Measures one predicted pair from the cameras' floor points (world
/// frame; `None` for a camera whose floor was not found).
pub fn measure_pair(
    pair: &PredictedOverlap,
    floor_a: Option<&Vec<Vec3>>,
    floor_b: Option<&Vec<Vec3>>,
) -> PairCheck {
    let a = floor_a.map_or_else(Vec::new, |p| in_cells(p, &pair.cells));
    let b = floor_b.map_or_else(Vec::new, |p| in_cells(p, &pair.cells));
    let gap = match (directed_gap(&a, &b), directed_gap(&b, &a)) {
        (Some(ab), Some(ba)) => Some((ab - ba) / 2.0),
        (Some(ab), None) => Some(ab),
        (None, Some(ba)) => Some(-ba),
        (None, None) => None,
    };
    PairCheck {
        a: pair.a,
        b: pair.b,
        predicted_cells: pair.cells.len(),
        points_a: a.len(),
        points_b: b.len(),
        gap_mm: gap.map(|g| g * 1000.0),
        agree: gap.map(|g| g.abs() <= GAP_FAIL_M),
    }
}

/// The overlap finding of every camera of `cameras` (culprit rule in the
/// module docs of [`crate::health`]); `floor_points` has the cameras whose
/// floor was found, `failed` those whose own floor check (depth units or
/// pose) failed: a disagreement with one of them is explained by it.
pub fn judge(
    cameras: &[Camera],
    pairs: &[PairCheck],
    floor_points: &BTreeMap<u16, Vec<Vec3>>,
    failed: &BTreeSet<u16>,
) -> BTreeMap<u16, Finding> {
    // (neighbour, gap mm, agree) of every measured pair, per camera.
    let mut measured: BTreeMap<u16, Vec<(u16, f64, bool)>> = BTreeMap::new();
    for p in pairs {
        if let (Some(gap), Some(agree)) = (p.gap_mm, p.agree) {
            measured.entry(p.a).or_default().push((p.b, gap, agree));
            measured.entry(p.b).or_default().push((p.a, -gap, agree));
        }
    }
    let agrees_with_someone = |id: u16| measured.get(&id).is_some_and(|v| v.iter().any(|m| m.2));
    let culprit = |id: u16| -> bool {
        let Some(v) = measured.get(&id) else {
            return false;
        };
        !v.is_empty()
            && v.iter().all(|m| !m.2)
            && (v.len() >= 2 || v.iter().any(|m| agrees_with_someone(m.0)))
    };
    let explained = |id: u16| failed.contains(&id) || culprit(id);
    let list = |v: &[(u16, f64, bool)]| {
        v.iter()
            .map(|(n, gap, _)| format!("camera {n}: {gap:+.0} mm"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = BTreeMap::new();
    for camera in cameras {
        let id = camera.id;
        if !floor_points.contains_key(&id) {
            continue;
        }
        let mine = measured.get(&id).cloned().unwrap_or_default();
        let sparse: Vec<u16> = pairs
            .iter()
            .filter_map(|p| {
                let (me, other, other_id) = if p.a == id {
                    (p.points_a, p.points_b, p.b)
                } else if p.b == id {
                    (p.points_b, p.points_a, p.a)
                } else {
                    return None;
                };
                (me <= FEW_POINTS && other >= MIN_POINTS && !explained(other_id))
                    .then_some(other_id)
            })
            .collect();
        let finding = if culprit(id) {
            Finding::new(
                CheckKind::Overlap,
                Verdict::Fail,
                format!(
                    "its floor disagrees with every neighbour ({}): its pose or depth scale is wrong",
                    list(&mine)
                ),
                "fix the findings above; if none, run `scanbooth calib refine`",
            )
        } else {
            let unexplained: Vec<(u16, f64, bool)> = mine
                .iter()
                .copied()
                .filter(|m| !m.2 && !explained(m.0))
                .collect();
            if !unexplained.is_empty() {
                Finding::new(
                    CheckKind::Overlap,
                    Verdict::Warning,
                    format!("its floor disagrees with {}", list(&unexplained)),
                    "run `scanbooth calib refine`",
                )
            } else if !sparse.is_empty() {
                Finding::new(
                    CheckKind::Overlap,
                    Verdict::Warning,
                    format!(
                        "sees almost no floor where the rig says it overlaps camera(s) {sparse:?}"
                    ),
                    "check what blocks its view and its mounting; then run `scanbooth calib refine`",
                )
            } else if mine.is_empty() {
                Finding::new(
                    CheckKind::Overlap,
                    Verdict::Ok,
                    "no neighbour's floor to compare with".to_string(),
                    "",
                )
            } else {
                let agreeing: Vec<(u16, f64, bool)> =
                    mine.iter().copied().filter(|m| m.2).collect();
                let explained = mine.len() - agreeing.len();
                Finding::new(
                    CheckKind::Overlap,
                    Verdict::Ok,
                    if explained == 0 {
                        format!("floor agrees with {}", list(&agreeing))
                    } else {
                        format!(
                            "floor agrees with {} (the other {explained} neighbour(s) failed)",
                            list(&agreeing)
                        )
                    },
                    "",
                )
            }
        };
        out.insert(id, finding);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::booth::booth6;

    fn plane(y: f32, x0: f32, step: f32, n: usize) -> Vec<Vec3> {
        let mut out = Vec::new();
        for i in 0..n {
            for k in 0..n {
                out.push(Vec3::new(x0 + i as f32 * step, y, x0 + k as f32 * step));
            }
        }
        out
    }

    #[test]
    fn booth6_predicts_overlaps_between_towers() {
        let rig = booth6(160, 120);
        let poses: Vec<RigidTransform> = rig
            .cameras
            .iter()
            .map(|c| c.camera_to_world().unwrap())
            .collect();
        let pairs = predict_overlaps(&rig, &rig.cameras, &poses);
        // The low cameras (0, 2, 4) share the central floor; the high ones
        // see the floor only beyond the axis, where no other camera's view
        // shares 0.25 m² with theirs at an incidence below 70°.
        let ids: Vec<(u16, u16)> = pairs.iter().map(|p| (p.a, p.b)).collect();
        assert_eq!(ids, [(0, 2), (0, 4), (2, 4)]);
        assert!(pairs.iter().all(|p| p.cells.len() >= MIN_SHARED_CELLS));
        // A cell straight below a camera is outside its view.
        let seen = cells_seen(&rig.cameras[0], &poses[0], 0.0, 6.0);
        let t = poses[0].translation;
        assert!(!seen.contains(&cell_of(t.x, t.z)));
    }

    #[test]
    fn gap_is_the_height_difference_not_the_spacing() {
        let cells: HashSet<Cell> = (-10..10)
            .flat_map(|i| (-10..10).map(move |k| (i, k)))
            .collect();
        let pair = PredictedOverlap { a: 0, b: 1, cells };
        // Two samplings of the floor 4 cm apart in x/z (spacing dominates
        // the raw nearest-neighbour distance), 45 mm apart in height.
        let a = plane(0.045, -0.9, 0.04, 45);
        let b = plane(0.0, -0.88, 0.04, 45);
        let m = measure_pair(&pair, Some(&a), Some(&b));
        let gap = m.gap_mm.unwrap();
        assert!((gap - 45.0).abs() < 0.5, "{gap}");
        assert_eq!(m.agree, Some(false));
        let same = measure_pair(&pair, Some(&b), Some(&plane(0.002, -0.9, 0.04, 45)));
        assert!(same.gap_mm.unwrap().abs() < 3.0 && same.agree == Some(true));
        let none = measure_pair(&pair, Some(&a), None);
        assert_eq!((none.gap_mm, none.agree, none.points_b), (None, None, 0));
    }

    #[test]
    fn the_camera_disagreeing_with_all_its_neighbours_is_the_culprit() {
        let rig = booth6(80, 60);
        let pair = |a, b, gap: f64| PairCheck {
            a,
            b,
            predicted_cells: 100,
            points_a: 500,
            points_b: 500,
            gap_mm: Some(gap),
            agree: Some(gap.abs() <= GAP_FAIL_M * 1000.0),
        };
        // Camera 2 is 60 mm high against 0, 1 and 3; the others agree.
        let pairs = [
            pair(0, 1, 2.0),
            pair(0, 2, -60.0),
            pair(1, 2, -61.0),
            pair(2, 3, 59.0),
            pair(1, 3, 1.0),
        ];
        let floors: BTreeMap<u16, Vec<Vec3>> = (0..4).map(|c| (c, Vec::new())).collect();
        let found = judge(&rig.cameras, &pairs, &floors, &BTreeSet::new());
        let verdicts: Vec<(u16, Verdict)> = found.iter().map(|(c, f)| (*c, f.verdict)).collect();
        assert_eq!(
            verdicts,
            [
                (0, Verdict::Ok),
                (1, Verdict::Ok),
                (2, Verdict::Fail),
                (3, Verdict::Ok)
            ]
        );
        assert!(
            found[&2].message.contains("camera 0: +60 mm"),
            "{}",
            found[&2].message
        );
        assert!(
            found[&0]
                .message
                .contains("the other 1 neighbour(s) failed")
        );
    }
}
