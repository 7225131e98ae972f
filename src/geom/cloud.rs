use super::{Aabb, GeomError, RigidTransform};
use glam::Vec3;

/// A point cloud in metres. Optional attributes, when present, have exactly
/// one entry per point (checked by [`PointCloud::validate`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Point positions (m).
    pub positions: Vec<Vec3>,
    /// Unit normals, same frame as the positions.
    pub normals: Option<Vec<Vec3>>,
    /// RGB colours, 8 bits per channel.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Id of the camera that saw each point (rig camera id).
    pub camera_ids: Option<Vec<u16>>,
}

impl PointCloud {
    /// A cloud with positions only.
    pub fn from_positions(positions: Vec<Vec3>) -> Self {
        PointCloud {
            positions,
            ..Default::default()
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Checks that every attribute has one entry per point and that every
    /// coordinate is finite.
    pub fn validate(&self) -> Result<(), GeomError> {
        let n = self.positions.len();
        check_len("normals", self.normals.as_ref().map(Vec::len), n)?;
        check_len("colors", self.colors.as_ref().map(Vec::len), n)?;
        check_len("camera_ids", self.camera_ids.as_ref().map(Vec::len), n)?;
        if let Some((count, first)) = super::non_finite(&self.positions) {
            return Err(GeomError::NonFinite { count, first });
        }
        Ok(())
    }

    /// Bounding box of the positions (`None` when empty).
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(&self.positions)
    }

    /// Applies a rigid transform to positions and normals, in place.
    pub fn transform(&mut self, t: &RigidTransform) {
        for p in &mut self.positions {
            *p = t.apply_point(*p);
        }
        if let Some(normals) = &mut self.normals {
            for n in normals {
                *n = t.apply_vector(*n);
            }
        }
    }

    /// Appends another cloud. Attributes present in only one of the two are
    /// dropped (a merged cloud cannot claim colours for half its points).
    pub fn append(&mut self, other: &PointCloud) {
        fn join<T: Clone>(a: &mut Option<Vec<T>>, b: &Option<Vec<T>>, a_empty: bool) {
            match (a.as_mut(), b) {
                (Some(a), Some(b)) => a.extend_from_slice(b),
                (None, Some(b)) if a_empty => *a = Some(b.clone()),
                _ => *a = None,
            }
        }
        let empty = self.positions.is_empty();
        join(&mut self.normals, &other.normals, empty);
        join(&mut self.colors, &other.colors, empty);
        join(&mut self.camera_ids, &other.camera_ids, empty);
        self.positions.extend_from_slice(&other.positions);
    }
}

fn check_len(
    attribute: &'static str,
    got: Option<usize>,
    expected: usize,
) -> Result<(), GeomError> {
    match got {
        Some(got) if got != expected => Err(GeomError::AttributeLength {
            attribute,
            got,
            expected,
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_names_the_attribute() {
        let mut c = PointCloud::from_positions(vec![Vec3::ZERO, Vec3::X]);
        c.normals = Some(vec![Vec3::Y]);
        assert_eq!(
            c.validate(),
            Err(GeomError::AttributeLength {
                attribute: "normals",
                got: 1,
                expected: 2
            })
        );
        c.normals = None;
        c.positions[1].y = f32::NAN;
        assert_eq!(
            c.validate(),
            Err(GeomError::NonFinite { count: 1, first: 1 })
        );
    }

    #[test]
    fn append_keeps_only_shared_attributes() {
        let mut a = PointCloud::from_positions(vec![Vec3::ZERO]);
        a.camera_ids = Some(vec![3]);
        a.colors = Some(vec![[1, 2, 3]]);
        let mut b = PointCloud::from_positions(vec![Vec3::X]);
        b.camera_ids = Some(vec![4]);
        a.append(&b);
        assert_eq!(a.len(), 2);
        assert_eq!(a.camera_ids, Some(vec![3, 4]));
        assert_eq!(a.colors, None);
        a.validate().unwrap();

        let mut empty = PointCloud::default();
        empty.append(&b);
        assert_eq!(empty.camera_ids, Some(vec![4]));
    }
}
