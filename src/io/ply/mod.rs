//! PLY point clouds and meshes (Stanford polygon format), through `ply-rs-bw`
//! with typed element structs.
//!
//! Reading accepts `ascii`, `binary_little_endian` and `binary_big_endian`;
//! vertex `x y z` as `float` or `double` (metres, whatever frame the file is
//! in), optional `nx ny nz` (`float`/`double`), optional `red green blue`
//! (`uchar`), optional `camera_id` (`ushort`, written by us for merged
//! clouds); faces as a `vertex_indices` or `vertex_index` list with an
//! integer count and `int`/`uint` indices. Polygons with more than three
//! vertices are fan-triangulated and counted. Other elements and properties
//! are legal PLY and are skipped.
//!
//! Writing produces `ascii` or `binary_little_endian` (big endian too, since
//! the library offers it): float `x y z`, optional float normals, uchar
//! colours, ushort `camera_id`, and faces as `vertex_indices` with a uchar
//! count and int indices. Ascii floats are printed in Rust's shortest
//! round-trip form, so an ascii round trip is exact as well.
//!
//! ```
//! use scanbooth::geom::TriMesh;
//! use scanbooth::io::ply::{encode_mesh_ply, parse_ply, PlyEncoding};
//! use glam::Vec3;
//!
//! let mesh = TriMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]]);
//! let bytes = encode_mesh_ply(&mesh, PlyEncoding::BinaryLittleEndian).unwrap();
//! let back = parse_ply(&bytes, "tri.ply").unwrap().into_mesh();
//! assert_eq!(back, mesh);
//! ```

mod error;
mod read;
mod write;

pub use error::{PlyError, PlyErrorKind};
pub use read::{parse_ply, parse_ply_with, read_ply, read_ply_with};
pub use write::{encode_cloud_ply, encode_mesh_ply, write_cloud_ply, write_mesh_ply};

use crate::geom::{PointCloud, TriMesh};

/// The three PLY encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Text, one element per line.
    Ascii,
    /// Binary, little-endian (what we write for speed).
    BinaryLittleEndian,
    /// Binary, big-endian (read for compatibility).
    BinaryBigEndian,
}

/// What a PLY file held.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyData {
    /// The vertices with whichever attributes the file declared (m).
    pub cloud: PointCloud,
    /// Triangles (faces fan-triangulated), indices into `cloud.positions`;
    /// empty for a point cloud.
    pub triangles: Vec<[u32; 3]>,
    /// The file's encoding.
    pub encoding: PlyEncoding,
    /// How many faces had more than three vertices and were fan-triangulated.
    pub polygons_triangulated: usize,
}

impl PlyData {
    /// The data as a mesh (positions, normals, colours, triangles; camera ids
    /// are dropped: a mesh has none).
    pub fn into_mesh(self) -> TriMesh {
        TriMesh {
            positions: self.cloud.positions,
            normals: self.cloud.normals,
            colors: self.cloud.colors,
            triangles: self.triangles,
        }
    }
}

/// Options of [`read_ply_with`] / [`parse_ply_with`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Accept vertices with NaN or infinite coordinates (default: such a file
    /// is an error naming how many there are).
    pub allow_non_finite: bool,
}

impl PlyEncoding {
    /// The name used in a PLY header's `format` line.
    pub fn name(self) -> &'static str {
        match self {
            PlyEncoding::Ascii => "ascii",
            PlyEncoding::BinaryLittleEndian => "binary_little_endian",
            PlyEncoding::BinaryBigEndian => "binary_big_endian",
        }
    }
}
