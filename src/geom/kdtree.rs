//! SKELETON: kd-tree wrapper over kiddo (being written).
use glam::Vec3;

/// A nearest-neighbour hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the point in the slice the tree was built from.
    pub index: usize,
    /// Squared distance (m²).
    pub dist_sq: f32,
}

/// kd-tree over a fixed set of points.
pub struct KdTree {
    points: Vec<Vec3>,
}

impl KdTree {
    /// Builds the tree.
    pub fn build(points: &[Vec3]) -> Self {
        KdTree {
            points: points.to_vec(),
        }
    }
    /// Nearest point.
    pub fn nearest(&self, q: Vec3) -> Option<Neighbour> {
        self.points
            .iter()
            .enumerate()
            .map(|(index, p)| Neighbour {
                index,
                dist_sq: p.distance_squared(q),
            })
            .min_by(|a, b| a.dist_sq.total_cmp(&b.dist_sq))
    }
}
