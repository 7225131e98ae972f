//! The vertex encoding (Allen et al., paper §2.2): the stacked body vertex
//! positions `[x_0, y_0, z_0, …, x_{N−1}, y_{N−1}, z_{N−1}]` (world, m).
//! Decoding ignores the pose target: the mesh comes back in whatever pose
//! it was encoded (or a PCA model learned) in.

use super::encoding::{
    Encoded, Encoding, EncodingError, PoseTarget, check_finite_features, check_len,
};
use glam::Vec3;

/// The vertex encoding of meshes with `vertex_count` body vertices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VertexEncoding {
    /// Body vertices per mesh.
    pub vertex_count: usize,
}

impl Encoding for VertexEncoding {
    fn name(&self) -> &'static str {
        "vertex"
    }

    fn dim(&self) -> usize {
        3 * self.vertex_count
    }

    fn encode(&self, body_positions: &[Vec3]) -> Result<Encoded, EncodingError> {
        check_len("body positions", self.vertex_count, body_positions.len())?;
        Ok(Encoded {
            features: body_positions
                .iter()
                .flat_map(|p| [f64::from(p.x), f64::from(p.y), f64::from(p.z)])
                .collect(),
            pose: None,
        })
    }

    fn decode(
        &self,
        features: &[f64],
        _target: PoseTarget<'_>,
    ) -> Result<Vec<Vec3>, EncodingError> {
        check_len("features", self.dim(), features.len())?;
        check_finite_features(features)?;
        Ok(features
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_round_trip_is_exact_and_counts_are_checked() {
        let enc = VertexEncoding { vertex_count: 2 };
        let p = [Vec3::new(0.1, -0.2, 1.7), Vec3::new(3.0, 0.0, -1e-3)];
        let e = enc.encode(&p).unwrap();
        assert_eq!(e.features.len(), enc.dim());
        assert_eq!(enc.decode(&e.features, PoseTarget::Canonical).unwrap(), p);
        let err = enc.encode(&p[..1]).unwrap_err().to_string();
        assert!(err.contains("body positions: expected 2, found 1"), "{err}");
        let err = enc
            .decode(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0], PoseTarget::Canonical)
            .unwrap_err()
            .to_string();
        assert!(err.contains("features") && err.contains("index 1"), "{err}");
    }
}
