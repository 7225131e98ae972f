//! "Arms away from the torso": horizontal slices of the merged cloud at
//! waist to lower-chest height, clustered in the floor plane; the largest
//! cluster is the torso, the clusters beside it along its widest axis are
//! the arms, and each arm's gap to the torso must be wide enough for the
//! fit and the girths to tell arm from body.

use super::{Check, CheckId, Figure, QualityOptions, Verdict, round1};
use crate::geom::PointCloud;

/// One slice's clusters: the torso and the arm gaps on each side.
#[derive(Debug, Clone, PartialEq)]
pub struct SliceArms {
    /// Slice height (m, world y).
    pub height_m: f64,
    /// Points in the slice.
    pub points: usize,
    /// Clusters with at least [`QualityOptions::arm_min_points`] points.
    pub clusters: usize,
    /// Largest gap (m) of an arm cluster to the torso on the torso's +axis
    /// side and on its −axis side (`None`: no arm cluster there).
    pub gaps_m: [Option<f64>; 2],
}

/// Clusters of `points` (floor-plane x, z; m) under single linkage at
/// `link_m`: per point, its cluster label (0-based, dense). Brute force:
/// slices hold a few thousand points at most.
pub fn single_linkage(points: &[[f64; 2]], link_m: f64) -> Vec<usize> {
    let n = points.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let link_sq = link_m * link_m;
    for i in 0..n {
        for j in i + 1..n {
            let dx = points[i][0] - points[j][0];
            let dz = points[i][1] - points[j][1];
            if dx * dx + dz * dz <= link_sq {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                if a != b {
                    parent[a] = b;
                }
            }
        }
    }
    let mut label = vec![usize::MAX; n];
    let mut next = 0;
    (0..n)
        .map(|i| {
            let r = find(&mut parent, i);
            if label[r] == usize::MAX {
                label[r] = next;
                next += 1;
            }
            label[r]
        })
        .collect()
}

/// The arms of one slice `|y − height_m| ≤ half_m` of `cloud`.
pub fn slice_arms(cloud: &PointCloud, height_m: f64, options: &QualityOptions) -> SliceArms {
    let points: Vec<[f64; 2]> = cloud
        .positions
        .iter()
        .filter(|p| (f64::from(p.y) - height_m).abs() <= options.arm_slice_half_m)
        .map(|p| [f64::from(p.x), f64::from(p.z)])
        .collect();
    let labels = single_linkage(&points, options.arm_link_m);
    let n_clusters = labels.iter().max().map_or(0, |m| m + 1);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_clusters];
    for (i, &l) in labels.iter().enumerate() {
        members[l].push(i);
    }
    members.retain(|m| m.len() >= options.arm_min_points);
    members.sort_by_key(|m| std::cmp::Reverse(m.len()));
    let mut out = SliceArms {
        height_m,
        points: points.len(),
        clusters: members.len(),
        gaps_m: [None, None],
    };
    let Some(torso) = members.first() else {
        return out;
    };
    // The torso's centroid and widest axis (principal axis in x, z).
    let n = torso.len() as f64;
    let (mut cx, mut cz) = (0.0, 0.0);
    for &i in torso {
        cx += points[i][0];
        cz += points[i][1];
    }
    let (cx, cz) = (cx / n, cz / n);
    let (mut sxx, mut sxz, mut szz) = (0.0, 0.0, 0.0);
    for &i in torso {
        let (dx, dz) = (points[i][0] - cx, points[i][1] - cz);
        sxx += dx * dx;
        sxz += dx * dz;
        szz += dz * dz;
    }
    let angle = 0.5 * (2.0 * sxz).atan2(sxx - szz);
    let axis = [angle.cos(), angle.sin()];
    for arm in &members[1..] {
        let (mut ax, mut az) = (0.0, 0.0);
        for &i in arm {
            ax += points[i][0];
            az += points[i][1];
        }
        let m = arm.len() as f64;
        let side = (ax / m - cx) * axis[0] + (az / m - cz) * axis[1];
        let mut gap_sq = f64::INFINITY;
        for &i in arm {
            for &j in torso {
                let dx = points[i][0] - points[j][0];
                let dz = points[i][1] - points[j][1];
                gap_sq = gap_sq.min(dx * dx + dz * dz);
            }
        }
        let gap = gap_sq.sqrt();
        let k = usize::from(side < 0.0);
        out.gaps_m[k] = Some(out.gaps_m[k].map_or(gap, |g: f64| g.max(gap)));
    }
    out
}

/// The check (module docs of [`super`] give the thresholds): slices at
/// [`QualityOptions::arm_slices`] of the body's top height (the 6th highest
/// merged point above y = 0).
pub fn check_arms(merged: &PointCloud, options: &QualityOptions) -> Check {
    let mut heights: Vec<f32> = merged.positions.iter().map(|p| p.y).collect();
    heights.sort_by(f32::total_cmp);
    let top = heights
        .len()
        .checked_sub(6)
        .map_or(0.0, |k| f64::from(heights[k]));
    let slices: Vec<SliceArms> = options
        .arm_slices
        .iter()
        .map(|f| slice_arms(merged, f * top, options))
        .collect();
    let best = |k: usize| {
        slices
            .iter()
            .filter_map(|s| s.gaps_m[k])
            .fold(0.0f64, f64::max)
    };
    let gaps = [best(0), best(1)];
    let smaller = gaps[0].min(gaps[1]);
    let figures = vec![
        Figure {
            name: "gap between one arm and the torso".into(),
            value: round1(1e3 * gaps[0]),
            threshold: round1(1e3 * options.arm_gap_m),
            unit: "mm".into(),
            ok: gaps[0] >= options.arm_gap_m,
        },
        Figure {
            name: "gap between the other arm and the torso".into(),
            value: round1(1e3 * gaps[1]),
            threshold: round1(1e3 * options.arm_gap_m),
            unit: "mm".into(),
            ok: gaps[1] >= options.arm_gap_m,
        },
    ];
    let heights_mm: Vec<String> = slices
        .iter()
        .map(|s| format!("{:.0}", 1e3 * s.height_m))
        .collect();
    if smaller >= options.arm_gap_m {
        Check {
            id: CheckId::ArmsAway,
            verdict: Verdict::Pass,
            message: format!(
                "both arms clear of the torso (gaps {:.0} and {:.0} mm at heights {} mm)",
                1e3 * gaps[0],
                1e3 * gaps[1],
                heights_mm.join("/")
            ),
            retake: None,
            figures,
        }
    } else {
        let touching = gaps.iter().filter(|g| **g < options.arm_gap_m).count();
        Check {
            id: CheckId::ArmsAway,
            verdict: Verdict::Fail,
            message: format!(
                "{} against the torso (gap {:.0} mm, at least {:.0} mm needed, slices at {} mm)",
                if touching == 2 { "both arms are" } else { "one arm is" },
                1e3 * smaller,
                1e3 * options.arm_gap_m,
                heights_mm.join("/")
            ),
            retake: Some(
                "ask the customer to hold the arms slightly away from the body (A-pose), then retake"
                    .into(),
            ),
            figures,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// Brute-force oracle: two points are in the same cluster iff a chain
    /// of links ≤ `link` joins them; on a line with one 9 cm hole at
    /// 1 cm spacing that is exactly two clusters.
    #[test]
    fn single_linkage_splits_at_the_gap_only() {
        let mut pts: Vec<[f64; 2]> = (0..11).map(|i| [i as f64 * 0.01, 0.0]).collect();
        pts.extend((0..11).map(|i| [0.19 + i as f64 * 0.01, 0.0]));
        let labels = single_linkage(&pts, 0.015);
        assert_eq!(&labels[..11], &[0; 11]);
        assert_eq!(&labels[11..], &[1; 11]);
        // A link longer than the hole joins everything.
        assert!(single_linkage(&pts, 0.1).iter().all(|&l| l == 0));
    }

    fn ring(centre: [f32; 2], rx: f32, rz: f32, y: f32, n: usize) -> Vec<Vec3> {
        (0..n)
            .map(|k| {
                let a = k as f32 / n as f32 * std::f32::consts::TAU;
                Vec3::new(centre[0] + rx * a.cos(), y, centre[1] + rz * a.sin())
            })
            .collect()
    }

    /// A torso ellipse (half-axes 15 × 10 cm) with two arm circles (4 cm
    /// radius) 6 cm and 3 cm from it along x (beyond the 2.5 cm link): the
    /// gaps come out 60 and 30 mm, on opposite sides.
    #[test]
    fn slice_gaps_are_the_distances_from_each_arm_to_the_torso() {
        let mut p = ring([0.0, 0.0], 0.15, 0.10, 1.0, 720);
        p.extend(ring([0.25, 0.0], 0.04, 0.04, 1.0, 360));
        p.extend(ring([-0.22, 0.0], 0.04, 0.04, 1.0, 360));
        let cloud = PointCloud::from_positions(p);
        let options = QualityOptions::default();
        let s = slice_arms(&cloud, 1.0, &options);
        assert_eq!(s.clusters, 3);
        let mut gaps: Vec<f64> = s.gaps_m.iter().map(|g| g.unwrap()).collect();
        gaps.sort_by(f64::total_cmp);
        assert!((gaps[0] - 0.03).abs() < 1e-5, "{gaps:?}");
        assert!((gaps[1] - 0.06).abs() < 1e-5, "{gaps:?}");
        // Off the slice: nothing.
        assert_eq!(slice_arms(&cloud, 1.5, &options).points, 0);
    }
}
