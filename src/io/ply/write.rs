//! Writing PLY: our fixed layout through typed element structs.
use super::{PlyEncoding, PlyError, PlyErrorKind};
use crate::geom::{PointCloud, TriMesh};
use ply_rs_bw::ply::{
    Addable, ElementDef, Encoding, Header, PropertyAccess, PropertyDef, PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;
use std::path::Path;

/// Writes a point cloud (positions, and normals, colours, camera ids when
/// present) to `path`. The cloud is validated first.
pub fn write_cloud_ply(
    path: &Path,
    cloud: &PointCloud,
    encoding: PlyEncoding,
) -> Result<(), PlyError> {
    let name = path.display().to_string();
    let bytes = encode(&name, cloud_parts(cloud), encoding)?;
    std::fs::write(path, bytes).map_err(|e| PlyError::new(&name, PlyErrorKind::Io(e)))
}

/// Writes a triangle mesh (positions, triangles, and normals and colours
/// when present) to `path`. The mesh is validated first.
pub fn write_mesh_ply(path: &Path, mesh: &TriMesh, encoding: PlyEncoding) -> Result<(), PlyError> {
    let name = path.display().to_string();
    let bytes = encode(&name, mesh_parts(mesh), encoding)?;
    std::fs::write(path, bytes).map_err(|e| PlyError::new(&name, PlyErrorKind::Io(e)))
}

/// A point cloud as PLY bytes (see [`write_cloud_ply`]).
pub fn encode_cloud_ply(cloud: &PointCloud, encoding: PlyEncoding) -> Result<Vec<u8>, PlyError> {
    encode("point cloud", cloud_parts(cloud), encoding)
}

/// A triangle mesh as PLY bytes (see [`write_mesh_ply`]).
pub fn encode_mesh_ply(mesh: &TriMesh, encoding: PlyEncoding) -> Result<Vec<u8>, PlyError> {
    encode("mesh", mesh_parts(mesh), encoding)
}

/// Borrowed view of what is written.
struct Parts<'a> {
    valid: Result<(), crate::geom::GeomError>,
    positions: &'a [glam::Vec3],
    normals: Option<&'a [glam::Vec3]>,
    colors: Option<&'a [[u8; 3]]>,
    camera_ids: Option<&'a [u16]>,
    triangles: Option<&'a [[u32; 3]]>,
}

fn cloud_parts(c: &PointCloud) -> Parts<'_> {
    Parts {
        valid: c.validate(),
        positions: &c.positions,
        normals: c.normals.as_deref(),
        colors: c.colors.as_deref(),
        camera_ids: c.camera_ids.as_deref(),
        triangles: None,
    }
}

fn mesh_parts(m: &TriMesh) -> Parts<'_> {
    Parts {
        valid: m.validate(),
        positions: &m.positions,
        normals: m.normals.as_deref(),
        colors: m.colors.as_deref(),
        camera_ids: None,
        triangles: Some(&m.triangles),
    }
}

fn scalar(name: &str, t: ScalarType) -> PropertyDef {
    PropertyDef::new(name.to_owned(), PropertyType::Scalar(t))
}

fn encode(name: &str, parts: Parts<'_>, encoding: PlyEncoding) -> Result<Vec<u8>, PlyError> {
    let err = |kind| PlyError::new(name, kind);
    parts.valid.map_err(|e| err(PlyErrorKind::Invalid(e)))?;
    // Indices are written as `int`.
    if parts.triangles.is_some() && parts.positions.len() > i32::MAX as usize {
        return Err(err(PlyErrorKind::TooManyVertices {
            count: parts.positions.len(),
            max: i32::MAX as usize,
        }));
    }

    let mut header = Header::new();
    header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian => Encoding::BinaryBigEndian,
    };
    header
        .comments
        .push("written by scanbooth; units: metres".to_owned());
    let mut vertex = ElementDef::new("vertex".to_owned());
    vertex.count = parts.positions.len();
    for n in ["x", "y", "z"] {
        vertex.properties.add(scalar(n, ScalarType::Float));
    }
    if parts.normals.is_some() {
        for n in ["nx", "ny", "nz"] {
            vertex.properties.add(scalar(n, ScalarType::Float));
        }
    }
    if parts.colors.is_some() {
        for n in ["red", "green", "blue"] {
            vertex.properties.add(scalar(n, ScalarType::UChar));
        }
    }
    if parts.camera_ids.is_some() {
        vertex
            .properties
            .add(scalar("camera_id", ScalarType::UShort));
    }
    header.elements.add(vertex);
    if let Some(tris) = parts.triangles {
        let mut face = ElementDef::new("face".to_owned());
        face.count = tris.len();
        face.properties.add(PropertyDef::new(
            "vertex_indices".to_owned(),
            PropertyType::List(ScalarType::UChar, ScalarType::Int),
        ));
        header.elements.add(face);
    }

    let vertices: Vec<VertexOut> = (0..parts.positions.len())
        .map(|i| VertexOut {
            p: parts.positions[i].to_array(),
            n: parts.normals.map_or([0.0; 3], |n| n[i].to_array()),
            c: parts.colors.map_or([0; 3], |c| c[i]),
            cam: parts.camera_ids.map_or(0, |c| c[i]),
        })
        .collect();
    let per_vertex = 12 + 12 * usize::from(parts.normals.is_some()) + 5;
    let mut out = Vec::with_capacity(
        256 + vertices.len() * per_vertex + parts.triangles.map_or(0, |t| t.len() * 13),
    );
    let io = |e| err(PlyErrorKind::Io(e));
    let vertex_writer = Writer::<VertexOut>::new();
    vertex_writer.write_header(&mut out, &header).map_err(io)?;
    for (key, def) in &header.elements {
        if key == "vertex" {
            vertex_writer
                .write_payload_of_element(&mut out, &vertices, def, &header)
                .map_err(io)?;
        } else if let Some(tris) = parts.triangles {
            // Validated above: every index < vertex count <= i32::MAX.
            let faces: Vec<FaceOut> = tris
                .iter()
                .map(|t| FaceOut {
                    idx: t.map(|i| i as i32),
                })
                .collect();
            Writer::<FaceOut>::new()
                .write_payload_of_element(&mut out, &faces, def, &header)
                .map_err(io)?;
        }
    }
    Ok(out)
}

/// One vertex as written (attributes not declared in the header are not
/// asked for by the writer).
#[derive(Default)]
struct VertexOut {
    p: [f32; 3],
    n: [f32; 3],
    c: [u8; 3],
    cam: u16,
}

impl PropertyAccess for VertexOut {
    fn new() -> Self {
        VertexOut::default()
    }

    fn get_float(&self, name: &str) -> Option<f32> {
        Some(match name {
            "x" => self.p[0],
            "y" => self.p[1],
            "z" => self.p[2],
            "nx" => self.n[0],
            "ny" => self.n[1],
            "nz" => self.n[2],
            _ => return None,
        })
    }

    fn get_uchar(&self, name: &str) -> Option<u8> {
        Some(match name {
            "red" => self.c[0],
            "green" => self.c[1],
            "blue" => self.c[2],
            _ => return None,
        })
    }

    fn get_ushort(&self, name: &str) -> Option<u16> {
        (name == "camera_id").then_some(self.cam)
    }
}

/// One triangle as written.
#[derive(Default)]
struct FaceOut {
    idx: [i32; 3],
}

impl PropertyAccess for FaceOut {
    fn new() -> Self {
        FaceOut::default()
    }

    fn get_list_int(&self, name: &str) -> Option<&[i32]> {
        (name == "vertex_indices").then_some(&self.idx[..])
    }
}
