//! Where the operator holds the ball: positions that cover the booth volume
//! and every camera pair, in an order that is easy to walk.
//!
//! **Candidates** (world frame, m): `levels` heights evenly from
//! `floor + R + low_margin_m` to `volume.max.y − R − high_margin_m`; at each
//! height the booth axis and two rings around it, at `inner_ring` and
//! `outer_ring` of the volume's smaller horizontal half-width, with
//! `azimuths` points each (the outer ring turned by half a step). Azimuths
//! are measured from +Z towards +X about +Y, as in the rig files.
//!
//! **Visibility** of a ball at `c` by a camera (from the rig, no occlusion):
//! `c` in front of it and inside its depth range by a radius, its projected
//! centre inside the image by the projected radius plus `margin_px`, and that
//! radius at least `min_radius_px` (so the ball covers enough pixels).
//!
//! **Selection.** The base plan is the axis and the inner ring at every
//! height, keeping the candidates at least `min_cameras` cameras see. Then,
//! while some camera pair that can see the ball together somewhere has fewer
//! than `min_pair_positions` shared positions, or some camera fewer than
//! `min_camera_positions`, the outer-ring candidate that helps most is
//! added. What still falls short is listed in [`Plan::shortfalls`].
//!
//! **Order**: height by height from the lowest, each height's positions by
//! azimuth (alternating direction), the axis first.

use crate::calib::{Camera, Rig};
use crate::geom::RigidTransform;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Settings of the plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanOptions {
    /// Heights (default 4).
    pub levels: usize,
    /// Points on each ring (default 6).
    pub azimuths: usize,
    /// Inner ring radius over the volume's half-width (default 0.55).
    pub inner_ring: f64,
    /// Outer ring radius over the volume's half-width (default 0.85).
    pub outer_ring: f64,
    /// Lowest ball bottom above the floor (m, default 0.2).
    pub low_margin_m: f64,
    /// Highest ball top below the volume's top (m, default 0.1).
    pub high_margin_m: f64,
    /// Cameras that must see a position (default 3).
    pub min_cameras: usize,
    /// Shared positions wanted per camera pair that can share one (default 3).
    pub min_pair_positions: usize,
    /// Positions wanted per camera (default 8).
    pub min_camera_positions: usize,
    /// Smallest projected ball radius (px, default 8).
    pub min_radius_px: f64,
    /// Margin between the ball's image and the image border (px, default 4).
    pub margin_px: f64,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            levels: 4,
            azimuths: 6,
            inner_ring: 0.55,
            outer_ring: 0.85,
            low_margin_m: 0.2,
            high_margin_m: 0.1,
            min_cameras: 3,
            min_pair_positions: 3,
            min_camera_positions: 8,
            min_radius_px: 8.0,
            margin_px: 4.0,
        }
    }
}

/// One position of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedPosition {
    /// Its place in the plan (0-based).
    pub index: usize,
    /// The ball centre (world, m).
    pub centre: DVec3,
    /// Height of the centre above the floor (m).
    pub height: f64,
    /// Distance from the booth axis (m).
    pub radius: f64,
    /// Azimuth (degrees, from +Z towards +X).
    pub azimuth_deg: f64,
    /// Cameras the rig says will see it.
    pub expected: Vec<u16>,
    /// What to tell the operator.
    pub instruction: String,
}

/// A camera pair's planned shared positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairCoverage {
    /// The pair (ascending ids).
    pub cameras: (u16, u16),
    /// Planned positions both see.
    pub positions: usize,
}

/// The plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The positions, in the order to hold them.
    pub positions: Vec<PlannedPosition>,
    /// Every pair that can see the ball together, with its planned count.
    pub pairs: Vec<PairCoverage>,
    /// Cameras and pairs below the wanted counts (empty: fully covered).
    pub shortfalls: Vec<String>,
    /// Cameras that must see a position.
    pub min_cameras: usize,
}

/// Whether `camera` (at `pose`) sees a ball of `radius` centred at `c`
/// (module docs).
pub fn sees_ball(
    camera: &Camera,
    pose: &RigidTransform,
    c: DVec3,
    radius: f64,
    options: &PlanOptions,
) -> bool {
    let p = pose.inverse().apply_point_f64(c);
    if p.z - radius < camera.depth_min || p.z + radius > camera.depth_max || p.z <= radius {
        return false;
    }
    let r_px = camera.fx.min(camera.fy) * radius / (p.length_squared() - radius * radius).sqrt();
    if r_px < options.min_radius_px {
        return false;
    }
    let u = camera.fx * p.x / p.z + camera.cx;
    let v = camera.fy * p.y / p.z + camera.cy;
    let m = r_px + options.margin_px;
    u >= m
        && v >= m
        && u <= f64::from(camera.width) - 1.0 - m
        && v <= f64::from(camera.height) - 1.0 - m
}

/// The camera whose horizontal direction from the axis is nearest to
/// `azimuth_deg`: (id, its azimuth).
fn nearest_camera(rig: &Rig, poses: &[RigidTransform], azimuth_deg: f64) -> Option<(u16, f64)> {
    rig.cameras
        .iter()
        .zip(poses)
        .map(|(c, p)| {
            let t = p.translation;
            let a = t.x.atan2(t.z).to_degrees().rem_euclid(360.0);
            let d = (a - azimuth_deg).rem_euclid(360.0);
            (c.id, a, d.min(360.0 - d))
        })
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .map(|(id, a, _)| (id, a))
}

/// The plan for `rig` and a ball of `radius` (module docs).
pub fn plan_positions(rig: &Rig, radius: f64, options: &PlanOptions) -> Plan {
    let poses: Vec<RigidTransform> = rig
        .cameras
        .iter()
        .map(|c| c.camera_to_world())
        .filter_map(Result::ok)
        .collect();
    let ids = rig.camera_ids();
    let v = &rig.volume;
    let half = 0.5 * (v.max[0] - v.min[0]).min(v.max[2] - v.min[2]);
    let centre_x = 0.5 * (v.max[0] + v.min[0]);
    let centre_z = 0.5 * (v.max[2] + v.min[2]);
    let y_lo = rig.floor.height.max(v.min[1]) + radius + options.low_margin_m;
    let y_hi = (v.max[1] - radius - options.high_margin_m).max(y_lo);
    let levels = options.levels.max(1);
    let azimuths = options.azimuths.max(1);
    // (level, ring 0/1/2, azimuth index) → candidate.
    let mut candidates: Vec<(usize, usize, f64, DVec3)> = Vec::new();
    for l in 0..levels {
        let y = if levels == 1 {
            0.5 * (y_lo + y_hi)
        } else {
            y_lo + (y_hi - y_lo) * l as f64 / (levels - 1) as f64
        };
        candidates.push((l, 0, 0.0, DVec3::new(centre_x, y, centre_z)));
        for (ring, frac, turn) in [(1, options.inner_ring, 0.0), (2, options.outer_ring, 0.5)] {
            for a in 0..azimuths {
                let az = 360.0 * (a as f64 + turn) / azimuths as f64;
                let (s, c) = az.to_radians().sin_cos();
                let r = frac * half;
                candidates.push((
                    l,
                    ring,
                    az,
                    DVec3::new(centre_x + r * s, y, centre_z + r * c),
                ));
            }
        }
    }
    let seen: Vec<Vec<usize>> = candidates
        .iter()
        .map(|&(_, _, _, c)| {
            (0..rig.cameras.len().min(poses.len()))
                .filter(|&k| sees_ball(&rig.cameras[k], &poses[k], c, radius, options))
                .collect()
        })
        .collect();
    let usable: Vec<bool> = seen
        .iter()
        .map(|s| s.len() >= options.min_cameras)
        .collect();
    let mut chosen: Vec<bool> = candidates
        .iter()
        .zip(&usable)
        .map(|(&(_, ring, _, _), &u)| u && ring <= 1)
        .collect();
    // Pairs that can share a position at all.
    let n = rig.cameras.len();
    let pair_count = |chosen: &[bool]| {
        let mut pairs: BTreeMap<(usize, usize), usize> = BTreeMap::new();
        let mut cams = vec![0usize; n];
        for (i, s) in seen.iter().enumerate() {
            if !chosen[i] {
                continue;
            }
            for &a in s {
                cams[a] += 1;
                for &b in s {
                    if a < b {
                        *pairs.entry((a, b)).or_default() += 1;
                    }
                }
            }
        }
        (pairs, cams)
    };
    let all_usable: Vec<bool> = usable.clone();
    let (possible, _) = pair_count(&all_usable);
    loop {
        let (pairs, cams) = pair_count(&chosen);
        let deficit = |pairs: &BTreeMap<(usize, usize), usize>, cams: &[usize]| -> usize {
            let p: usize = possible
                .keys()
                .map(|k| {
                    options
                        .min_pair_positions
                        .saturating_sub(*pairs.get(k).unwrap_or(&0))
                })
                .sum();
            let c: usize = cams
                .iter()
                .map(|&c| options.min_camera_positions.saturating_sub(c))
                .sum();
            p + c
        };
        let now = deficit(&pairs, &cams);
        if now == 0 {
            break;
        }
        let mut best: Option<(usize, usize)> = None;
        for i in 0..candidates.len() {
            if chosen[i] || !usable[i] {
                continue;
            }
            chosen[i] = true;
            let (p2, c2) = pair_count(&chosen);
            let d = deficit(&p2, &c2);
            chosen[i] = false;
            if d < now && best.is_none_or(|(_, bd)| d < bd) {
                best = Some((i, d));
            }
        }
        match best {
            Some((i, _)) => chosen[i] = true,
            None => break,
        }
    }
    // Order: by level, the axis first, then by azimuth alternating.
    let mut order: Vec<usize> = (0..candidates.len()).filter(|&i| chosen[i]).collect();
    order.sort_by(|&a, &b| {
        let (la, ra, aa, _) = candidates[a];
        let (lb, rb, ab, _) = candidates[b];
        let key = |l: usize, r: usize, az: f64| {
            let az = if l % 2 == 1 { 360.0 - az } else { az };
            (l, r.min(1), az)
        };
        let (ka, kb) = (key(la, ra, aa), key(lb, rb, ab));
        ka.0.cmp(&kb.0)
            .then(ka.1.cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
    });
    let positions: Vec<PlannedPosition> = order
        .iter()
        .enumerate()
        .map(|(index, &i)| {
            let (_, _, _, c) = candidates[i];
            let dx = c.x - centre_x;
            let dz = c.z - centre_z;
            let r = (dx * dx + dz * dz).sqrt();
            let az = dx.atan2(dz).to_degrees().rem_euclid(360.0);
            let height = c.y - rig.floor.height;
            let instruction = if r < 1e-6 {
                format!(
                    "hold the ball's centre {height:.2} m above the floor on the booth's centre line"
                )
            } else {
                let towards = nearest_camera(rig, &poses, az)
                    .map(|(id, a)| format!(" towards camera {id} (at {a:.0}°)"))
                    .unwrap_or_default();
                format!(
                    "hold the ball's centre {height:.2} m above the floor, {r:.2} m from the centre at azimuth {az:.0}°{towards}"
                )
            };
            PlannedPosition {
                index,
                centre: c,
                height,
                radius: r,
                azimuth_deg: az,
                expected: seen[i].iter().map(|&k| ids[k]).collect(),
                instruction,
            }
        })
        .collect();
    let (pairs, cams) = pair_count(&chosen);
    let mut shortfalls = Vec::new();
    for (k, &c) in cams.iter().enumerate() {
        if c < options.min_camera_positions {
            shortfalls.push(format!(
                "camera {}: {c} planned positions (wanted {})",
                ids[k], options.min_camera_positions
            ));
        }
    }
    let mut pair_list = Vec::new();
    for &(a, b) in possible.keys() {
        let count = *pairs.get(&(a, b)).unwrap_or(&0);
        if count < options.min_pair_positions {
            shortfalls.push(format!(
                "cameras {} and {}: {count} shared positions (wanted {})",
                ids[a], ids[b], options.min_pair_positions
            ));
        }
        pair_list.push(PairCoverage {
            cameras: (ids[a], ids[b]),
            positions: count,
        });
    }
    Plan {
        positions,
        pairs: pair_list,
        shortfalls,
        min_cameras: options.min_cameras,
    }
}
