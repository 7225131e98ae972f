//! Smooth free-form variation of a body's surface: the local fat and muscle
//! that no MakeHuman target (and so no blend-shape model built from targets)
//! holds. It is the part of the accuracy benchmark's population that lies
//! outside every model's span by construction; training bodies never get it.
//!
//! A field is a sum of bumps. Bump `k` has a centre vertex `c_k`, a width
//! `σ_k` (m) and an amplitude `a_k` (m, positive outward); it moves body
//! vertex `i` along the rest body's unit vertex normal `n_i` by
//!
//! ```text
//! δ_i = Σ_k a_k · exp(−d(i, c_k)² / (2 σ_k²))      (d(i, c_k) ≤ 3 σ_k, else 0)
//! ```
//!
//! with `d` the geodesic distance on the skin, approximated by the shortest
//! path along mesh edges (Dijkstra; on this mesh it overestimates the true
//! geodesic by a few per cent). Geodesic, not Euclidean, so that a bump on the
//! inner arm does not leak onto the torso beside it. The field is applied to
//! the shaped body in the rest pose, before posing, so the posed ground truth
//! and its canonical body carry the same variation. Units: metres.

use super::template::Template;
use crate::geom::TriMesh;
use glam::Vec3;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// One bump of a free-form field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    /// Centre: a body vertex index.
    pub centre: u32,
    /// Width σ of the Gaussian profile (m, geodesic).
    pub sigma_m: f32,
    /// Displacement at the centre along the outward normal (m; negative:
    /// inward).
    pub amplitude_m: f32,
}

/// A free-form field: a list of bumps (module docs).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FreeformField {
    /// The bumps, applied in order (the sum does not depend on it).
    pub bumps: Vec<Bump>,
}

/// How to draw a field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FreeformDraw {
    /// Number of bumps, uniform in `[min, max]`.
    pub count: (usize, usize),
    /// Width σ (m), log-uniform in `[min, max]`.
    pub sigma_m: (f32, f32),
    /// |amplitude| (m), log-uniform in `[min, max]`.
    pub amplitude_m: (f32, f32),
    /// Probability that a bump is outward (fat, muscle) rather than inward.
    pub outward_probability: f64,
}

impl Default for FreeformDraw {
    /// 6-18 bumps of σ 2.5-7 cm (a bump is about 2.5 σ wide at half height:
    /// from a few centimetres to a hand's width and more) and 3-15 mm, two
    /// thirds outward.
    fn default() -> Self {
        FreeformDraw {
            count: (6, 18),
            sigma_m: (0.025, 0.07),
            amplitude_m: (0.003, 0.015),
            outward_probability: 0.67,
        }
    }
}

impl FreeformField {
    /// Draws a field on `mesh` (the rest body, template topology) with centres
    /// among the vertices where `eligible` is true, chosen with probability
    /// proportional to their area (a third of each adjacent triangle), so that
    /// finely tessellated regions do not draw more bumps. An empty eligible
    /// set gives an empty field.
    pub fn draw<R: Rng>(
        mesh: &TriMesh,
        eligible: &[bool],
        draw: &FreeformDraw,
        rng: &mut R,
    ) -> FreeformField {
        let areas = vertex_areas(mesh);
        let mut cumulative = Vec::with_capacity(areas.len());
        let mut total = 0.0f64;
        for (i, a) in areas.iter().enumerate() {
            if eligible.get(i).copied().unwrap_or(false) {
                total += a;
            }
            cumulative.push(total);
        }
        if total <= 0.0 {
            return FreeformField::default();
        }
        let (lo, hi) = (
            draw.count.0.min(draw.count.1),
            draw.count.0.max(draw.count.1),
        );
        let count = rng.random_range(lo..=hi);
        let log_uniform = |rng: &mut R, (a, b): (f32, f32)| -> f32 {
            let (a, b) = (a.max(1e-6).ln(), b.max(1e-6).ln());
            if b > a {
                rng.random_range(a..b).exp()
            } else {
                a.exp()
            }
        };
        let bumps = (0..count)
            .map(|_| {
                let u = rng.random_range(0.0..total);
                let centre = cumulative.partition_point(|&c| c <= u).min(areas.len() - 1) as u32;
                let sigma_m = log_uniform(rng, draw.sigma_m);
                let magnitude = log_uniform(rng, draw.amplitude_m);
                let outward = rng.random_bool(draw.outward_probability.clamp(0.0, 1.0));
                Bump {
                    centre,
                    sigma_m,
                    amplitude_m: if outward { magnitude } else { -magnitude },
                }
            })
            .collect();
        FreeformField { bumps }
    }

    /// The displacement of every vertex of `mesh` along its normal (m;
    /// module docs). Bumps whose centre is not a vertex of `mesh` are skipped.
    pub fn displacement(&self, mesh: &TriMesh) -> Vec<f32> {
        let n = mesh.positions.len();
        let mut delta = vec![0.0f32; n];
        if self.bumps.is_empty() {
            return delta;
        }
        let graph = EdgeGraph::new(mesh);
        for bump in &self.bumps {
            if bump.centre as usize >= n || bump.sigma_m.is_nan() || bump.sigma_m <= 0.0 {
                continue;
            }
            let reach = 3.0 * bump.sigma_m;
            let two_s2 = 2.0 * bump.sigma_m * bump.sigma_m;
            for (i, d) in graph.distances_within(bump.centre as usize, reach) {
                delta[i] += bump.amplitude_m * (-(d * d) / two_s2).exp();
            }
        }
        delta
    }

    /// Applies the field to a shaped full mesh (`full_positions`, the
    /// template's full vertex order, rest pose): every skin vertex moves along
    /// the skin's normal by its displacement; helper vertices (joint cubes,
    /// eyes, …) stay, so the skeleton embedded from them does not move.
    /// Returns the largest |displacement| (m).
    pub fn apply_to_full(
        &self,
        template: &Template,
        full_positions: &mut [Vec3],
    ) -> Result<f32, super::assets::BodyError> {
        let body = template.body_mesh(full_positions)?;
        let normals = body.vertex_normals();
        let delta = self.displacement(&body);
        let mut largest = 0.0f32;
        for ((&full, n), d) in template.body_to_full().iter().zip(&normals).zip(&delta) {
            if let Some(p) = full_positions.get_mut(full as usize) {
                *p += *n * *d;
                largest = largest.max(d.abs());
            }
        }
        Ok(largest)
    }
}

/// A third of the area of each triangle at each of its vertices (m²).
fn vertex_areas(mesh: &TriMesh) -> Vec<f64> {
    let mut areas = vec![0.0f64; mesh.positions.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let (Some(pa), Some(pb), Some(pc)) = (
            mesh.positions.get(a),
            mesh.positions.get(b),
            mesh.positions.get(c),
        ) else {
            continue;
        };
        let third = f64::from((*pb - *pa).cross(*pc - *pa).length()) / 6.0;
        areas[a] += third;
        areas[b] += third;
        areas[c] += third;
    }
    areas
}

/// The mesh's vertex adjacency with edge lengths (compressed rows).
struct EdgeGraph {
    start: Vec<usize>,
    neighbours: Vec<(u32, f32)>,
}

#[derive(Clone, Copy, PartialEq)]
struct Entry(f32, u32);

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    /// Reversed on the distance: `BinaryHeap` pops the nearest first.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .0
            .total_cmp(&self.0)
            .then_with(|| other.1.cmp(&self.1))
    }
}

impl EdgeGraph {
    fn new(mesh: &TriMesh) -> EdgeGraph {
        let n = mesh.positions.len();
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(mesh.triangles.len() * 6);
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if (a as usize) < n && (b as usize) < n && a != b {
                    edges.push((a, b));
                    edges.push((b, a));
                }
            }
        }
        edges.sort_unstable();
        edges.dedup();
        let mut start = vec![0usize; n + 1];
        for &(a, _) in &edges {
            start[a as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let neighbours = edges
            .iter()
            .map(|&(a, b)| {
                let d = mesh.positions[a as usize].distance(mesh.positions[b as usize]);
                (b, d)
            })
            .collect();
        EdgeGraph { start, neighbours }
    }

    /// `(vertex, edge-path distance)` of every vertex within `reach` of
    /// `source` (Dijkstra, stopped at `reach`).
    fn distances_within(&self, source: usize, reach: f32) -> Vec<(usize, f32)> {
        let mut best: std::collections::HashMap<u32, f32> = std::collections::HashMap::new();
        let mut heap = BinaryHeap::new();
        let mut out = Vec::new();
        best.insert(source as u32, 0.0);
        heap.push(Entry(0.0, source as u32));
        while let Some(Entry(d, v)) = heap.pop() {
            if best.get(&v).is_some_and(|&b| d > b) {
                continue;
            }
            out.push((v as usize, d));
            let (s, e) = (self.start[v as usize], self.start[v as usize + 1]);
            for &(w, len) in &self.neighbours[s..e] {
                let nd = d + len;
                if nd <= reach && best.get(&w).is_none_or(|&b| nd < b) {
                    best.insert(w, nd);
                    heap.push(Entry(nd, w));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A flat grid of `n × n` vertices, spacing `h`, in the plane z = 0.
    fn grid(n: usize, h: f32) -> TriMesh {
        let mut p = Vec::new();
        for j in 0..n {
            for i in 0..n {
                p.push(Vec3::new(i as f32 * h, j as f32 * h, 0.0));
            }
        }
        let mut t = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
                t.push([a, b, d]);
                t.push([a, d, c]);
            }
        }
        TriMesh::new(p, t)
    }

    #[test]
    fn a_bump_has_its_amplitude_at_the_centre_and_its_gaussian_profile_along_an_edge_line() {
        let mesh = grid(61, 0.005);
        let centre = 30 * 61 + 30;
        let field = FreeformField {
            bumps: vec![Bump {
                centre: centre as u32,
                sigma_m: 0.03,
                amplitude_m: 0.01,
            }],
        };
        let d = field.displacement(&mesh);
        assert!((d[centre] - 0.01).abs() < 1e-7);
        // Along a grid line the edge path is exact: 6 cm = 2σ → a·e^−2.
        let along = d[centre + 12];
        assert!((along - 0.01 * (-2.0f32).exp()).abs() < 1e-6, "{along}");
        // Beyond 3σ nothing moves; the sum over bumps is linear.
        assert_eq!(d[centre - 30], 0.0);
        let twice = FreeformField {
            bumps: vec![field.bumps[0], field.bumps[0]],
        };
        assert!((twice.displacement(&mesh)[centre + 5] - 2.0 * d[centre + 5]).abs() < 1e-7);
    }

    #[test]
    fn draws_are_seeded_and_respect_the_eligible_set_and_ranges() {
        let mesh = grid(41, 0.01);
        let eligible: Vec<bool> = (0..mesh.positions.len()).map(|i| i % 41 < 20).collect();
        let draw = FreeformDraw::default();
        let a = FreeformField::draw(&mesh, &eligible, &draw, &mut ChaCha8Rng::seed_from_u64(3));
        let b = FreeformField::draw(&mesh, &eligible, &draw, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(a, b);
        assert!((6..=18).contains(&a.bumps.len()));
        for bump in &a.bumps {
            assert!(eligible[bump.centre as usize]);
            assert!((0.025..=0.07).contains(&bump.sigma_m));
            assert!((0.003..=0.015).contains(&bump.amplitude_m.abs()));
        }
        let none = FreeformField::draw(&mesh, &[], &draw, &mut ChaCha8Rng::seed_from_u64(3));
        assert!(none.bumps.is_empty());
    }
}
