//! A kd-tree over a fixed set of points (kiddo's `ImmutableKdTree<f32, 3>`).
//!
//! All distances are squared Euclidean distances in m² (`dist_sq`); radii
//! passed in are plain distances in metres and are squared here. The tree is
//! immutable: rebuild it when the points change (DESIGN §7: kiddo's mutable
//! tree fails on depth data, which is raster-ordered, mm-quantised and full of
//! duplicates and flat walls).
use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use std::num::NonZeroUsize;

/// A nearest-neighbour hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the point in the slice the tree was built from.
    pub index: usize,
    /// Squared distance (m²).
    pub dist_sq: f32,
}

/// kd-tree over a fixed set of points (positions in metres, any one frame;
/// queries must be in the same frame).
///
/// Points with a NaN or infinite coordinate are left out of the tree (they
/// have no meaningful distance); every other point keeps the index it had in
/// the slice given to [`KdTree::build`], so results index that slice
/// directly. [`KdTree::skipped`] says how many were left out.
pub struct KdTree {
    /// `None` when no point made it into the tree (kiddo is not asked to
    /// build or query an empty tree).
    tree: Option<ImmutableKdTree<f32, 3>>,
    len: usize,
    skipped: usize,
}

impl KdTree {
    /// Builds the tree from `points` (m).
    ///
    /// Non-finite points are skipped (counted in [`KdTree::skipped`]), as are
    /// points whose index does not fit in `u32` (kiddo's item type; more than
    /// 4·10⁹ points). An empty slice gives a tree whose queries return `None`
    /// or nothing.
    pub fn build(points: &[Vec3]) -> Self {
        let entries: Vec<(u32, [f32; 3])> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.is_finite())
            .filter_map(|(i, p)| u32::try_from(i).ok().map(|i| (i, p.to_array())))
            .collect();
        let skipped = points.len() - entries.len();
        let len = entries.len();
        let tree = if entries.is_empty() {
            None
        } else {
            // Items are given explicitly, so the only construction error
            // (auto-generated index overflow) cannot happen; should kiddo
            // still refuse, the tree is empty rather than a panic.
            ImmutableKdTree::<f32, 3>::new_from_entries(&entries).ok()
        };
        let len = if tree.is_some() { len } else { 0 };
        KdTree {
            tree,
            len,
            skipped: skipped + (entries.len() - len),
        }
    }

    /// Number of points in the tree (finite points of the input).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Input points left out of the tree (non-finite, or beyond `u32` range).
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// The nearest point to `q` (m). `None` if the tree is empty or `q` is
    /// not finite. Among equidistant points any one may be returned.
    pub fn nearest(&self, q: Vec3) -> Option<Neighbour> {
        let tree = self.tree.as_ref()?;
        if !q.is_finite() {
            return None;
        }
        let hit = tree
            .query(&q.to_array())
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
        Some(Neighbour {
            index: hit.item as usize,
            dist_sq: hit.distance,
        })
    }

    /// The `k` nearest points to `q` (m), nearest first (fewer if the tree
    /// holds fewer than `k`). Empty if `k == 0`, the tree is empty or `q` is
    /// not finite.
    pub fn k_nearest(&self, q: Vec3, k: usize) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZeroUsize::new(k)) else {
            return Vec::new();
        };
        if !q.is_finite() {
            return Vec::new();
        }
        sorted_hits(
            tree.query(&q.to_array())
                .nearest_n::<SquaredEuclidean<f32>>(k)
                .execute()
                .into_iter()
                .map(|h| (h.item, h.distance)),
        )
    }

    /// Every point within `radius` (m, inclusive) of `q`, nearest first.
    /// Empty if the radius is negative or NaN, the tree is empty or `q` is
    /// not finite.
    pub fn within_radius(&self, q: Vec3, radius: f32) -> Vec<Neighbour> {
        let Some(tree) = self.tree.as_ref() else {
            return Vec::new();
        };
        // NaN fails `>= 0.0` and is rejected with the negative radii.
        let radius_ok = radius >= 0.0;
        if !q.is_finite() || !radius_ok {
            return Vec::new();
        }
        let radius_sq = radius * radius;
        sorted_hits(
            tree.query(&q.to_array())
                .within::<SquaredEuclidean<f32>>(radius_sq)
                .execute()
                .into_iter()
                .map(|h| (h.item, h.distance)),
        )
    }

    /// [`KdTree::nearest`] for every query (m), in parallel (rayon); result
    /// `i` belongs to `queries[i]`.
    pub fn nearest_batch(&self, queries: &[Vec3]) -> Vec<Option<Neighbour>> {
        queries.par_iter().map(|&q| self.nearest(q)).collect()
    }
}

/// Nearest first; ties by index so the order is deterministic.
/// `(item, squared distance)` pairs as neighbours, nearest first.
fn sorted_hits<I: Into<u64>>(items: impl Iterator<Item = (I, f32)>) -> Vec<Neighbour> {
    let mut hits: Vec<Neighbour> = items
        .map(|(item, dist_sq)| Neighbour {
            index: item.into() as usize,
            dist_sq,
        })
        .collect();
    sort_by_distance(&mut hits);
    hits
}

fn sort_by_distance(hits: &mut [Neighbour]) {
    hits.sort_unstable_by(|a, b| a.dist_sq.total_cmp(&b.dist_sq).then(a.index.cmp(&b.index)));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64: a seeded generator for test clouds.
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in [lo, hi).
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
            lo + (hi - lo) * u
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next_u64() % n as u64) as usize
        }
        fn vec3(&mut self, half: f32) -> Vec3 {
            Vec3::new(
                self.range(-half, half),
                self.range(-half, half),
                self.range(-half, half),
            )
        }
    }

    fn brute(points: &[Vec3], q: Vec3) -> Vec<Neighbour> {
        let mut all: Vec<Neighbour> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.is_finite())
            .map(|(index, p)| Neighbour {
                index,
                dist_sq: p.distance_squared(q),
            })
            .collect();
        sort_by_distance(&mut all);
        all
    }

    /// Uniform cloud with about 10% exact duplicates.
    fn random_cloud(seed: u64, n: usize) -> Vec<Vec3> {
        let mut rng = Rng(seed);
        let mut pts: Vec<Vec3> = (0..n).map(|_| rng.vec3(1.0)).collect();
        for _ in 0..n / 10 {
            let (a, b) = (rng.below(n), rng.below(n));
            pts[a] = pts[b];
        }
        pts
    }

    /// A flat wall at z = 1.5 m on a 1 mm grid, raster order, with the
    /// depth quantised to mm (two depth levels) and duplicated rows: what
    /// depth cameras produce.
    fn depth_like_cloud() -> Vec<Vec3> {
        let mut pts = Vec::new();
        for row in 0..60 {
            for col in 0..80 {
                let z = if col < 40 { 1.500 } else { 1.501 };
                let p = Vec3::new(col as f32 * 0.001, row as f32 * 0.001, z);
                pts.push(p);
                if row % 7 == 0 {
                    pts.push(p);
                }
            }
        }
        pts
    }

    /// Checks the four queries against the oracle for `queries`.
    fn check_against_oracle(points: &[Vec3], queries: &[Vec3]) {
        let tree = KdTree::build(points);
        let tol = |d: f32| 1e-6 * d.max(1e-6);
        let batch = tree.nearest_batch(queries);
        for (qi, &q) in queries.iter().enumerate() {
            let oracle = brute(points, q);
            // nearest: the distance must be the minimum; the index must be a
            // point at that distance (duplicates make the index ambiguous).
            let hit = tree.nearest(q).unwrap();
            assert!((hit.dist_sq - oracle[0].dist_sq).abs() <= tol(oracle[0].dist_sq));
            assert!(
                (points[hit.index].distance_squared(q) - hit.dist_sq).abs() <= tol(hit.dist_sq)
            );
            assert_eq!(batch[qi].map(|h| h.dist_sq), Some(hit.dist_sq));

            // k nearest: same sorted distances as the oracle's first k.
            for k in [1, 5, 17] {
                let hits = tree.k_nearest(q, k);
                assert_eq!(hits.len(), k.min(oracle.len()));
                for (h, o) in hits.iter().zip(&oracle) {
                    assert!((h.dist_sq - o.dist_sq).abs() <= tol(o.dist_sq));
                    assert!(
                        (points[h.index].distance_squared(q) - h.dist_sq).abs() <= tol(h.dist_sq)
                    );
                }
                assert!(hits.windows(2).all(|w| w[0].dist_sq <= w[1].dist_sq));
            }

            // within: the same set of indices, except points on the boundary
            // (within rounding of r²), which either side may count.
            for radius in [0.0005_f32, 0.003, 0.2] {
                let r_sq = radius * radius;
                let hits = tree.within_radius(q, radius);
                assert!(hits.windows(2).all(|w| w[0].dist_sq <= w[1].dist_sq));
                let mut got: Vec<usize> = hits.iter().map(|h| h.index).collect();
                got.sort_unstable();
                let got_set: std::collections::HashSet<usize> = got.iter().copied().collect();
                assert_eq!(got.len(), got_set.len(), "duplicate index in within");
                for o in &oracle {
                    let boundary = (o.dist_sq - r_sq).abs() <= tol(r_sq);
                    if boundary {
                        continue;
                    }
                    assert_eq!(
                        got_set.contains(&o.index),
                        o.dist_sq < r_sq,
                        "point {}",
                        o.index
                    );
                }
            }
        }
    }

    #[test]
    fn random_cloud_with_duplicates_matches_brute_force() {
        let points = random_cloud(42, 3000);
        let mut rng = Rng(7);
        let mut queries: Vec<Vec3> = (0..60).map(|_| rng.vec3(1.2)).collect();
        // Queries exactly on points (distance 0, often duplicated).
        queries.extend(points.iter().step_by(300).copied());
        check_against_oracle(&points, &queries);
    }

    #[test]
    fn depth_like_grid_matches_brute_force() {
        let points = depth_like_cloud();
        let mut rng = Rng(11);
        let mut queries: Vec<Vec3> = (0..60)
            .map(|_| {
                Vec3::new(
                    rng.range(-0.01, 0.09),
                    rng.range(-0.01, 0.07),
                    rng.range(1.49, 1.51),
                )
            })
            .collect();
        queries.extend(points.iter().step_by(500).copied());
        check_against_oracle(&points, &queries);
    }

    #[test]
    fn all_identical_points() {
        let points = vec![Vec3::new(0.1, 0.2, 0.3); 500];
        let tree = KdTree::build(&points);
        assert_eq!(tree.len(), 500);
        let hits = tree.within_radius(Vec3::new(0.1, 0.2, 0.3), 0.0);
        assert_eq!(hits.len(), 500);
        assert_eq!(tree.k_nearest(Vec3::ZERO, 600).len(), 500);
    }

    #[test]
    fn empty_tree_answers_nothing() {
        let tree = KdTree::build(&[]);
        assert!(tree.is_empty());
        assert_eq!(tree.nearest(Vec3::ZERO), None);
        assert!(tree.k_nearest(Vec3::ZERO, 3).is_empty());
        assert!(tree.within_radius(Vec3::ZERO, 10.0).is_empty());
        assert_eq!(tree.nearest_batch(&[Vec3::ZERO, Vec3::X]), vec![None, None]);
    }

    #[test]
    fn non_finite_points_are_skipped_and_indices_kept() {
        let points = vec![
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::new(5.0, 0.0, 0.0),
            Vec3::new(0.0, f32::INFINITY, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
        ];
        let tree = KdTree::build(&points);
        assert_eq!(tree.len(), 2);
        assert_eq!(tree.skipped(), 2);
        let hit = tree.nearest(Vec3::ZERO).unwrap();
        assert_eq!(
            hit,
            Neighbour {
                index: 3,
                dist_sq: 1.0
            }
        );
        let all: Vec<usize> = tree
            .k_nearest(Vec3::ZERO, 4)
            .iter()
            .map(|h| h.index)
            .collect();
        assert_eq!(all, vec![3, 1]);
        // Only non-finite points: an empty tree, not a panic.
        let tree = KdTree::build(&[Vec3::splat(f32::NAN)]);
        assert!(tree.is_empty());
        assert_eq!(tree.nearest(Vec3::ZERO), None);
    }

    #[test]
    fn degenerate_queries_return_nothing() {
        let tree = KdTree::build(&[Vec3::ZERO, Vec3::X]);
        assert_eq!(tree.nearest(Vec3::splat(f32::NAN)), None);
        assert!(tree.k_nearest(Vec3::ZERO, 0).is_empty());
        assert!(tree.within_radius(Vec3::ZERO, -1.0).is_empty());
        assert!(tree.within_radius(Vec3::ZERO, f32::NAN).is_empty());
        assert_eq!(tree.within_radius(Vec3::ZERO, 1.0).len(), 2);
    }
}
