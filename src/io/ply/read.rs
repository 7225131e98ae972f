//! Reading PLY: header checks, typed element structs, triangulation.
use super::{PlyData, PlyEncoding, PlyError, PlyErrorKind, ReadOptions};
use crate::geom::PointCloud;
use glam::Vec3;
use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{
    ElementDef, Encoding, Header, PropertyAccess, PropertyAccessResult, PropertyType, ScalarType,
};
use std::path::Path;

/// Reads a PLY file with default options (non-finite coordinates refused).
pub fn read_ply(path: &Path) -> Result<PlyData, PlyError> {
    read_ply_with(path, &ReadOptions::default())
}

/// Reads a PLY file.
pub fn read_ply_with(path: &Path, options: &ReadOptions) -> Result<PlyData, PlyError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| PlyError::new(&name, PlyErrorKind::Io(e)))?;
    parse_ply_with(&bytes, &name, options)
}

/// Parses PLY bytes with default options; `source` names the data in errors.
pub fn parse_ply(bytes: &[u8], source: &str) -> Result<PlyData, PlyError> {
    parse_ply_with(bytes, source, &ReadOptions::default())
}

/// Parses PLY bytes; `source` names the data in errors.
pub fn parse_ply_with(
    bytes: &[u8],
    source: &str,
    options: &ReadOptions,
) -> Result<PlyData, PlyError> {
    let err = |kind| PlyError::new(source, kind);
    if bytes.is_empty() {
        return Err(err(PlyErrorKind::Empty));
    }
    let mut reader = Reader::new(bytes);
    let header = Parser::<SkipElement>::new()
        .read_header(&mut reader)
        .map_err(|e| err(PlyErrorKind::Header(e.to_string())))?;
    check_sizes(&header, reader.get_ref().len()).map_err(err)?;
    let layout = Layout::of(&header).map_err(err)?;

    let mut vertices: Vec<VertexIn> = Vec::new();
    let mut faces: Vec<FaceIn> = Vec::new();
    for (name, def) in &header.elements {
        let read_err = |e: ParseError| err(payload_error(name, e));
        if name == "vertex" {
            vertices = Parser::<VertexIn>::new()
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(read_err)?;
        } else if name == "face" {
            faces = Parser::<FaceIn>::new()
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(read_err)?;
        } else {
            Parser::<SkipElement>::new()
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(read_err)?;
        }
    }

    let cloud = layout.cloud(&vertices);
    if !options.allow_non_finite
        && let Some((count, first)) = crate::geom::non_finite(&cloud.positions)
    {
        return Err(err(PlyErrorKind::NonFinite { count, first }));
    }
    drop(vertices);
    let (triangles, polygons_triangulated) = triangulate(&faces, cloud.len()).map_err(err)?;
    Ok(PlyData {
        cloud,
        triangles,
        encoding: match header.encoding {
            Encoding::Ascii => PlyEncoding::Ascii,
            Encoding::BinaryLittleEndian => PlyEncoding::BinaryLittleEndian,
            Encoding::BinaryBigEndian => PlyEncoding::BinaryBigEndian,
        },
        polygons_triangulated,
    })
}

fn payload_error(element: &str, e: ParseError) -> PlyErrorKind {
    let element = element.to_owned();
    let detail = e.to_string();
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        PlyErrorKind::Truncated { element, detail }
    } else {
        PlyErrorKind::Payload { element, detail }
    }
}

/// Size in bytes of a binary scalar.
fn scalar_size(t: &ScalarType) -> u128 {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// The fewest bytes one element can take: binary, every scalar plus every
/// list count (lists may be empty); ascii, one digit and one separator per
/// scalar or list count. At least one byte, so that a property-less element
/// cannot claim 10¹² iterations for free.
fn min_element_bytes(def: &ElementDef, encoding: Encoding) -> u128 {
    let bytes: u128 = def
        .properties
        .values()
        .map(|p| match (&p.data_type, encoding) {
            (_, Encoding::Ascii) => 2,
            (PropertyType::Scalar(t), _) => scalar_size(t),
            (PropertyType::List(count, _), _) => scalar_size(count),
        })
        .sum();
    bytes.max(1)
}

/// Checks the declared element counts against the bytes that follow the
/// header, before anything is allocated.
fn check_sizes(header: &Header, available: usize) -> Result<(), PlyErrorKind> {
    let mut needed: u128 = 0;
    for (name, def) in &header.elements {
        needed += def.count as u128 * min_element_bytes(def, header.encoding);
        // The last ascii line may lack its newline.
        let slack = u128::from(header.encoding == Encoding::Ascii);
        if needed.saturating_sub(slack) > available as u128 {
            return Err(PlyErrorKind::TooShort {
                element: name.clone(),
                count: def.count,
                needed_bytes: needed.saturating_sub(slack),
                available_bytes: available,
            });
        }
    }
    Ok(())
}

fn type_name(t: &PropertyType) -> String {
    fn scalar(t: &ScalarType) -> &'static str {
        match t {
            ScalarType::Char => "char",
            ScalarType::UChar => "uchar",
            ScalarType::Short => "short",
            ScalarType::UShort => "ushort",
            ScalarType::Int => "int",
            ScalarType::UInt => "uint",
            ScalarType::Float => "float",
            ScalarType::Double => "double",
        }
    }
    match t {
        PropertyType::Scalar(s) => scalar(s).to_owned(),
        PropertyType::List(c, i) => format!("list {} {}", scalar(c), scalar(i)),
    }
}

/// Which optional vertex attributes the file declares (types checked).
struct Layout {
    normals: bool,
    colors: bool,
    camera_ids: bool,
}

impl Layout {
    fn of(header: &Header) -> Result<Layout, PlyErrorKind> {
        let vertex = header
            .elements
            .get("vertex")
            .ok_or(PlyErrorKind::MissingElement("vertex"))?;
        if vertex.count > u32::MAX as usize {
            return Err(PlyErrorKind::TooManyVertices {
                count: vertex.count,
                max: u32::MAX as usize,
            });
        }
        let group = |names: [&'static str; 3], accept: &[ScalarType], expected: &'static str| {
            let mut present = 0;
            for name in names {
                if let Some(p) = vertex.properties.get(name) {
                    present += 1;
                    let ok = matches!(&p.data_type, PropertyType::Scalar(s) if accept.contains(s));
                    if !ok {
                        return Err(PlyErrorKind::PropertyType {
                            element: "vertex".into(),
                            property: name.into(),
                            found: type_name(&p.data_type),
                            expected,
                        });
                    }
                }
            }
            match present {
                0 => Ok(false),
                3 => Ok(true),
                _ => Err(PlyErrorKind::MissingProperty {
                    element: "vertex".into(),
                    property: names
                        .into_iter()
                        .find(|n| !vertex.properties.contains_key(*n))
                        .unwrap_or(names[0]),
                }),
            }
        };
        let float = [ScalarType::Float, ScalarType::Double];
        if !group(["x", "y", "z"], &float, "float or double")? {
            return Err(PlyErrorKind::MissingProperty {
                element: "vertex".into(),
                property: "x",
            });
        }
        let normals = group(["nx", "ny", "nz"], &float, "float or double")?;
        let colors = group(["red", "green", "blue"], &[ScalarType::UChar], "uchar")?;
        let camera_ids = match vertex.properties.get("camera_id") {
            None => false,
            Some(p) if p.data_type == PropertyType::Scalar(ScalarType::UShort) => true,
            Some(p) => {
                return Err(PlyErrorKind::PropertyType {
                    element: "vertex".into(),
                    property: "camera_id".into(),
                    found: type_name(&p.data_type),
                    expected: "ushort",
                });
            }
        };
        if let Some(face) = header.elements.get("face") {
            let lists: Vec<_> = ["vertex_indices", "vertex_index"]
                .into_iter()
                .filter_map(|n| face.properties.get(n).map(|p| (n, p)))
                .collect();
            let (name, prop) = match lists.as_slice() {
                [one] => *one,
                [] => {
                    return Err(PlyErrorKind::MissingProperty {
                        element: "face".into(),
                        property: "vertex_indices",
                    });
                }
                [_, (name, prop), ..] => {
                    return Err(PlyErrorKind::PropertyType {
                        element: "face".into(),
                        property: (*name).into(),
                        found: format!("{} next to vertex_indices", type_name(&prop.data_type)),
                        expected: "only one of vertex_indices and vertex_index",
                    });
                }
            };
            let ok = matches!(
                &prop.data_type,
                PropertyType::List(
                    ScalarType::UChar
                        | ScalarType::Char
                        | ScalarType::UShort
                        | ScalarType::Short
                        | ScalarType::Int
                        | ScalarType::UInt,
                    ScalarType::Int | ScalarType::UInt
                )
            );
            if !ok {
                return Err(PlyErrorKind::PropertyType {
                    element: "face".into(),
                    property: name.into(),
                    found: type_name(&prop.data_type),
                    expected: "a list with an integer count and int or uint indices",
                });
            }
        }
        Ok(Layout {
            normals,
            colors,
            camera_ids,
        })
    }

    fn cloud(&self, vertices: &[VertexIn]) -> PointCloud {
        PointCloud {
            positions: vertices.iter().map(|v| Vec3::from_array(v.p)).collect(),
            normals: self
                .normals
                .then(|| vertices.iter().map(|v| Vec3::from_array(v.n)).collect()),
            colors: self.colors.then(|| vertices.iter().map(|v| v.c).collect()),
            camera_ids: self
                .camera_ids
                .then(|| vertices.iter().map(|v| v.cam).collect()),
        }
    }
}

/// Fan-triangulates the faces, checking every index against `vertex_count`.
/// Returns the triangles and how many faces had more than three vertices.
fn triangulate(
    faces: &[FaceIn],
    vertex_count: usize,
) -> Result<(Vec<[u32; 3]>, usize), PlyErrorKind> {
    let mut triangles = Vec::with_capacity(faces.len());
    let mut polygons = 0;
    let mut face_indices: Vec<u32> = Vec::new();
    for (face, f) in faces.iter().enumerate() {
        face_indices.clear();
        let bad = |index: i64| PlyErrorKind::FaceIndex {
            face,
            index,
            vertex_count,
        };
        for &i in f.indices() {
            match u32::try_from(i) {
                Ok(u) if (u as usize) < vertex_count => face_indices.push(u),
                _ => return Err(bad(i)),
            }
        }
        match face_indices.as_slice() {
            [a, rest @ ..] if rest.len() >= 2 => {
                if rest.len() > 2 {
                    polygons += 1;
                }
                for pair in rest.windows(2) {
                    triangles.push([*a, pair[0], pair[1]]);
                }
            }
            short => {
                return Err(PlyErrorKind::FaceTooShort {
                    face,
                    len: short.len(),
                });
            }
        }
    }
    Ok((triangles, polygons))
}

/// One vertex as parsed (attributes the file lacks stay zero and are not
/// used).
#[derive(Default)]
struct VertexIn {
    p: [f32; 3],
    n: [f32; 3],
    c: [u8; 3],
    cam: u16,
}

impl PropertyAccess for VertexIn {
    fn new() -> Self {
        VertexIn::default()
    }

    fn set_float(&mut self, name: &str, value: f32) -> PropertyAccessResult {
        match name {
            "x" => self.p[0] = value,
            "y" => self.p[1] = value,
            "z" => self.p[2] = value,
            "nx" => self.n[0] = value,
            "ny" => self.n[1] = value,
            "nz" => self.n[2] = value,
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }

    fn set_double(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        // Coordinates are f32 in the library (sub-micrometre in a booth).
        self.set_float(name, value as f32)
    }

    fn set_uchar(&mut self, name: &str, value: u8) -> PropertyAccessResult {
        match name {
            "red" => self.c[0] = value,
            "green" => self.c[1] = value,
            "blue" => self.c[2] = value,
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }

    fn set_ushort(&mut self, name: &str, value: u16) -> PropertyAccessResult {
        if name == "camera_id" {
            self.cam = value;
            PropertyAccessResult::Set
        } else {
            PropertyAccessResult::Ignored
        }
    }
}

/// One face as parsed: its index list, converted to `i64` so that both
/// `int` and `uint` files are checked the same way. Triangles and quads (all
/// but a few faces of real files) stay inline; longer polygons spill to the
/// heap.
#[derive(Default)]
struct FaceIn {
    len: u8,
    inline: [i64; 4],
    spill: Vec<i64>,
}

impl FaceIn {
    fn indices(&self) -> &[i64] {
        if self.spill.is_empty() {
            &self.inline[..usize::from(self.len)]
        } else {
            &self.spill
        }
    }

    fn store(&mut self, values: impl ExactSizeIterator<Item = i64>) {
        if values.len() <= self.inline.len() {
            self.len = values.len() as u8;
            for (slot, v) in self.inline.iter_mut().zip(values) {
                *slot = v;
            }
        } else {
            self.spill = values.collect();
        }
    }
}

fn is_index_list(name: &str) -> bool {
    name == "vertex_indices" || name == "vertex_index"
}

impl PropertyAccess for FaceIn {
    fn new() -> Self {
        FaceIn::default()
    }

    fn set_list_int(&mut self, name: &str, value: Vec<i32>) -> PropertyAccessResult {
        if !is_index_list(name) {
            return PropertyAccessResult::Ignored;
        }
        self.store(value.into_iter().map(i64::from));
        PropertyAccessResult::Set
    }

    fn set_list_uint(&mut self, name: &str, value: Vec<u32>) -> PropertyAccessResult {
        if !is_index_list(name) {
            return PropertyAccessResult::Ignored;
        }
        self.store(value.into_iter().map(i64::from));
        PropertyAccessResult::Set
    }
}

/// An element we do not use: every property is read and dropped.
struct SkipElement;

impl PropertyAccess for SkipElement {
    fn new() -> Self {
        SkipElement
    }
}
