//! Voxel downsampling (DESIGN.md §5, "Depth to points").
//!
//! Space is cut into cubes of side `size` (m) aligned with the frame's
//! origin: point `p` falls in voxel `floor(p / size)` (per axis). Points of
//! one voxel *and one camera* (when the cloud has camera ids; a merged cloud
//! keeps each camera's points apart for multi-view registration) become one
//! point: the mean position (accumulated in f64), the mean normal
//! renormalised (a voxel whose normals cancel gets the first point's normal),
//! the mean colour (rounded). Output order is deterministic: sorted by
//! `(camera, ix, iy, iz)`.

use crate::geom::PointCloud;
use glam::{DVec3, Vec3};

/// A valid voxel size (m): positive and finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelGrid {
    size: f64,
}

/// The key of a voxel: camera id (0 when the cloud has none) and cell.
pub type VoxelKey = (u16, [i64; 3]);

impl VoxelGrid {
    /// A grid of cubes of side `size` (m); `None` unless `size` is positive
    /// and finite.
    pub fn new(size: f64) -> Option<VoxelGrid> {
        (size.is_finite() && size > 0.0).then_some(VoxelGrid { size })
    }

    /// The voxel side (m).
    pub fn size(&self) -> f64 {
        self.size
    }

    /// The cell `floor(p / size)` of a point (m).
    pub fn cell(&self, p: Vec3) -> [i64; 3] {
        let q = (p.as_dvec3() / self.size).floor();
        [q.x as i64, q.y as i64, q.z as i64]
    }

    /// Downsamples `cloud` (module docs). An attribute whose length is not
    /// the number of points is dropped from the output.
    pub fn downsample(&self, cloud: &PointCloud) -> PointCloud {
        let n = cloud.len();
        let fits = |len: Option<usize>| len == Some(n);
        let cloud = &PointCloud {
            positions: cloud.positions.clone(),
            normals: cloud.normals.clone().filter(|v| fits(Some(v.len()))),
            colors: cloud.colors.clone().filter(|v| fits(Some(v.len()))),
            camera_ids: cloud.camera_ids.clone().filter(|v| fits(Some(v.len()))),
        };
        let key = |i: usize| -> VoxelKey {
            let cam = cloud
                .camera_ids
                .as_ref()
                .and_then(|c| c.get(i).copied())
                .unwrap_or(0);
            (cam, self.cell(cloud.positions[i]))
        };
        let keys: Vec<VoxelKey> = (0..cloud.len()).map(key).collect();
        let mut order: Vec<usize> = (0..cloud.len()).collect();
        order.sort_by_key(|&i| keys[i]);
        let mut out = PointCloud {
            positions: Vec::new(),
            normals: cloud.normals.as_ref().map(|_| Vec::new()),
            colors: cloud.colors.as_ref().map(|_| Vec::new()),
            camera_ids: cloud.camera_ids.as_ref().map(|_| Vec::new()),
        };
        let mut start = 0;
        while start < order.len() {
            let k = keys[order[start]];
            let mut end = start;
            while end < order.len() && keys[order[end]] == k {
                end += 1;
            }
            let group = &order[start..end];
            let m = group.len() as f64;
            let p = group
                .iter()
                .fold(DVec3::ZERO, |s, &i| s + cloud.positions[i].as_dvec3())
                / m;
            out.positions.push(p.as_vec3());
            if let (Some(src), Some(dst)) = (&cloud.normals, &mut out.normals) {
                let sum = group
                    .iter()
                    .fold(DVec3::ZERO, |s, &i| s + src[i].as_dvec3());
                let n = sum.normalize_or_zero();
                dst.push(if n == DVec3::ZERO {
                    src[group[0]]
                } else {
                    n.as_vec3()
                });
            }
            if let (Some(src), Some(dst)) = (&cloud.colors, &mut out.colors) {
                let mut s = [0.0f64; 3];
                for &i in group {
                    for (a, c) in s.iter_mut().zip(src[i]) {
                        *a += f64::from(c);
                    }
                }
                dst.push(s.map(|a| (a / m).round().clamp(0.0, 255.0) as u8));
            }
            if let Some(dst) = &mut out.camera_ids {
                dst.push(k.0);
            }
            start = end;
        }
        out
    }
}
