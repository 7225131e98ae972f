//! Fixed-radius neighbourhood moments of every point of a cloud, on a
//! uniform grid (the refinement's normals, denoised surface and outlier test,
//! docs/registration.md).
//!
//! Space is cut into cubes of side `radius` (m): point `p` falls in cell
//! `floor(p / radius)`, so every point within `radius` of `p` lies in one of
//! the 27 cells around `p`'s. The points of one cell share those 27 cells'
//! candidates, gathered once per cell; a candidate `q` is a neighbour of `p`
//! when `Σ (q_i − p_i)² ≤ radius²` evaluated in f32 (the test kiddo's
//! `within` makes, the point itself included). This is the exact set of a
//! kd-tree radius query at a fraction of its cost: no per-query allocation,
//! no sort, and the candidates of a cell sit contiguously in memory.
//!
//! For each point the moments of its neighbours relative to the point itself
//! (`d = q − p` in f64, accumulated in f64): count, `Σ d` and `Σ d dᵀ`, from which
//! the neighbourhood mean `p + Σd/n` and covariance
//! `Σ d dᵀ − (Σ d)(Σ d)ᵀ / n` follow without a second pass (the offsets are
//! at most `radius`, so no cancellation of large coordinates).

use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;

/// Neighbourhood moments of one point (module docs), offsets in metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Moments {
    /// Neighbours within the radius, the point itself included.
    pub count: usize,
    /// Σ d (m).
    pub sum: DVec3,
    /// Σ d dᵀ as (xx, xy, xz, yy, yz, zz) (m²).
    pub outer: [f64; 6],
}

impl Moments {
    /// The neighbourhood mean, given the point `p` the offsets are taken from.
    pub fn mean(&self, p: DVec3) -> DVec3 {
        p + self.sum / self.count.max(1) as f64
    }

    /// The (unnormalised) covariance `Σ (q − mean)(q − mean)ᵀ` (m²).
    pub fn scatter(&self) -> nalgebra::Matrix3<f64> {
        let n = self.count.max(1) as f64;
        let s = self.sum;
        let [xx, xy, xz, yy, yz, zz] = self.outer;
        nalgebra::Matrix3::new(
            xx - s.x * s.x / n,
            xy - s.x * s.y / n,
            xz - s.x * s.z / n,
            xy - s.x * s.y / n,
            yy - s.y * s.y / n,
            yz - s.y * s.z / n,
            xz - s.x * s.z / n,
            yz - s.y * s.z / n,
            zz - s.z * s.z / n,
        )
    }
}

/// The grid cell of a point; `None` for a non-finite point. Coordinates
/// beyond ±2³¹ cells saturate (all such points share border cells; the
/// distance test stays exact, only slower).
fn cell(p: Vec3, inv: f32) -> Option<[i32; 3]> {
    p.is_finite().then(|| {
        let q = (p * inv).floor();
        [q.x as i32, q.y as i32, q.z as i32]
    })
}

/// The moments of every point of `points` (m) over its neighbours within
/// `radius` (m) (module docs); `None` for a non-finite point, and for every
/// point when `radius` is not positive and finite. Parallel over cells.
pub(crate) fn neighbourhood_moments(points: &[Vec3], radius: f64) -> Vec<Option<Moments>> {
    map_candidates(points, radius, |_, p, candidates, r_sq| {
        let pd = p.as_dvec3();
        let mut m = Moments::default();
        for &q in candidates {
            if within(p, q, r_sq) {
                // The offset in f64 from the f32 coordinates (their f32
                // difference would round).
                let d = q.as_dvec3() - pd;
                m.count += 1;
                m.sum += d;
                m.outer[0] += d.x * d.x;
                m.outer[1] += d.x * d.y;
                m.outer[2] += d.x * d.z;
                m.outer[3] += d.y * d.y;
                m.outer[4] += d.y * d.z;
                m.outer[5] += d.z * d.z;
            }
        }
        m
    })
}

/// `f(i, p, neighbours)` for every point `p = points[i]` (m), `neighbours`
/// its neighbours within `radius` (m): exactly the set
/// [`neighbourhood_moments`] sums over, the point itself included, in an
/// unspecified order. `None` for a non-finite point, and for every point
/// when `radius` is not positive and finite. Parallel over cells.
pub(crate) fn map_neighbourhoods<T, F>(points: &[Vec3], radius: f64, f: F) -> Vec<Option<T>>
where
    T: Send + Clone,
    F: Fn(usize, Vec3, &[Vec3]) -> T + Sync,
{
    map_candidates(points, radius, |i, p, candidates, r_sq| {
        let hits: Vec<Vec3> = candidates
            .iter()
            .copied()
            .filter(|&q| within(p, q, r_sq))
            .collect();
        f(i, p, &hits)
    })
}

/// The neighbour test (module docs): `|q − p|² ≤ r²` in f32.
fn within(p: Vec3, q: Vec3, r_sq: f32) -> bool {
    let d = q - p;
    d.x * d.x + d.y * d.y + d.z * d.z <= r_sq
}

/// `per_point(i, p, candidates, r²)` for every finite point `p =
/// points[i]`, `candidates` the points of the 27 grid cells around `p`'s (a
/// superset of its neighbours within `radius`; the caller applies the f32
/// distance test against `r²`, module docs).
fn map_candidates<T, F>(points: &[Vec3], radius: f64, per_point: F) -> Vec<Option<T>>
where
    T: Send + Clone,
    F: Fn(usize, Vec3, &[Vec3], f32) -> T + Sync,
{
    let r = radius as f32;
    if !(r.is_finite() && r > 0.0) {
        return vec![None; points.len()];
    }
    let inv = 1.0 / r;
    let r_sq = r * r;
    let cells: Vec<Option<[i32; 3]>> = points.iter().map(|&p| cell(p, inv)).collect();
    // Points sorted by cell; each cell's range in that order.
    let mut order: Vec<u32> = (0..points.len() as u32)
        .filter(|&i| cells[i as usize].is_some())
        .collect();
    order.sort_unstable_by_key(|&i| cells[i as usize]);
    let mut ranges: Vec<([i32; 3], usize, usize)> = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        let c = cells[i as usize].unwrap_or_default();
        match ranges.last_mut() {
            Some((last, _, end)) if *last == c => *end = k + 1,
            _ => ranges.push((c, k, k + 1)),
        }
    }
    let index: HashMap<[i32; 3], (usize, usize)> =
        ranges.iter().map(|&(c, s, e)| (c, (s, e))).collect();
    let per_cell: Vec<Vec<(u32, T)>> = ranges
        .par_iter()
        .map(|&(c, start, end)| {
            let mut candidates: Vec<Vec3> = Vec::new();
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let key = [
                            c[0].saturating_add(dx),
                            c[1].saturating_add(dy),
                            c[2].saturating_add(dz),
                        ];
                        if let Some(&(s, e)) = index.get(&key) {
                            candidates.extend(order[s..e].iter().map(|&j| points[j as usize]));
                        }
                    }
                }
            }
            order[start..end]
                .iter()
                .map(|&i| {
                    (
                        i,
                        per_point(i as usize, points[i as usize], &candidates, r_sq),
                    )
                })
                .collect()
        })
        .collect();
    let mut out = vec![None; points.len()];
    for (i, m) in per_cell.into_iter().flatten() {
        out[i as usize] = Some(m);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::KdTree;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// On a seeded random cloud (a noisy sphere shell plus uniform clutter,
    /// with duplicates and a NaN), every point's count equals the kd-tree's
    /// radius query and its mean and scatter match the two-pass sums over
    /// those hits to 1e-12 m / 1e-12 m².
    #[test]
    fn moments_match_the_kd_tree_radius_query() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut points: Vec<Vec3> = (0..3000)
            .map(|k| {
                if k % 4 == 0 {
                    Vec3::new(
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                    )
                } else {
                    let v = Vec3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    )
                    .normalize_or(Vec3::X);
                    v * (0.2 + rng.random_range(-0.002..0.002))
                }
            })
            .collect();
        points.push(points[10]);
        points.push(Vec3::new(f32::NAN, 0.0, 0.0));
        let radius = 0.03;
        let moments = neighbourhood_moments(&points, radius);
        assert!(moments.last().unwrap().is_none());
        let tree = KdTree::build(&points);
        let mut total = 0;
        for (p, m) in points.iter().zip(&moments).take(points.len() - 1) {
            let m = m.expect("finite point");
            let hits = tree.within_radius(*p, radius as f32);
            assert_eq!(m.count, hits.len(), "at {p}");
            total += m.count;
            let pd = p.as_dvec3();
            let mean = hits
                .iter()
                .fold(DVec3::ZERO, |s, h| s + points[h.index].as_dvec3())
                / hits.len() as f64;
            assert!((m.mean(pd) - mean).length() < 1e-12);
            let mut cov = nalgebra::Matrix3::<f64>::zeros();
            for h in &hits {
                let d = points[h.index].as_dvec3() - mean;
                let d = nalgebra::Vector3::new(d.x, d.y, d.z);
                cov += d * d.transpose();
            }
            assert!((m.scatter() - cov).abs().max() < 1e-12);
        }
        // Not a trivial cloud: points have many neighbours on average.
        assert!(total > 10 * points.len(), "{total}");
        assert!(
            neighbourhood_moments(&points, 0.0)
                .iter()
                .all(Option::is_none)
        );
    }
}
