//! Wavefront OBJ meshes: `v`, `vt`, `vn`, `f` (all slash forms, negative
//! relative indices, polygons fan-triangulated) and groups `g`; `o`,
//! `usemtl`, `mtllib`, `s`, `l`, `p` and unknown statements are ignored.
//!
//! The body template (the `body` group of MakeHuman's `base.obj`, DESIGN
//! §4.1) comes through here, so groups are recorded exactly: for each group
//! name, the triangle ranges its faces produced and the sorted set of vertex
//! indices they use. Faces before any `g` line belong to no group.
//!
//! Positions are returned as the file has them (MakeHuman: decimetres, +Y
//! up); converting to metres is the caller's job. Normals (`vn`) and the
//! per-corner texture/normal indices are checked but not kept: a mesh gets
//! its normals from [`TriMesh::vertex_normals`].
//!
//! ```
//! use scanbooth::io::obj::parse_obj;
//! let obj = parse_obj(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\ng quad\nf 1 2 3 4\n", "q.obj").unwrap();
//! assert_eq!(obj.triangles, vec![[0, 1, 2], [0, 2, 3]]);
//! assert_eq!(obj.group("quad").unwrap().vertices, vec![0, 1, 2, 3]);
//! ```
use crate::error::{Classify, ErrorClass, classify_io};
use crate::geom::TriMesh;
use glam::Vec3;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::ops::Range;
use std::path::Path;

/// The most vertices one face may have; a longer face is refused.
pub const MAX_FACE_VERTICES: usize = 65_536;

/// What an OBJ file held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjData {
    /// `v` positions, in file units and frame.
    pub positions: Vec<Vec3>,
    /// `vt` texture coordinates (u, v), in file order.
    pub texcoords: Vec<[f32; 2]>,
    /// Number of `vn` normals in the file (checked, not kept).
    pub normal_count: usize,
    /// Triangles, 0-based indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Groups in order of first appearance.
    pub groups: Vec<ObjGroup>,
    /// How many faces had more than three vertices and were fan-triangulated.
    pub polygons_triangulated: usize,
}

/// One group name's share of the mesh.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ObjGroup {
    /// The name given after `g`.
    pub name: String,
    /// Ranges of `ObjData::triangles` made by this group's faces, in order
    /// (one range per stretch of the file where the group was current;
    /// adjacent stretches are merged).
    pub triangle_ranges: Vec<Range<usize>>,
    /// Sorted, distinct 0-based vertex indices used by those faces.
    pub vertices: Vec<u32>,
}

impl ObjGroup {
    /// Number of triangles in the group.
    pub fn triangle_count(&self) -> usize {
        self.triangle_ranges.iter().map(|r| r.len()).sum()
    }
}

impl ObjData {
    /// The group with this name.
    pub fn group(&self, name: &str) -> Option<&ObjGroup> {
        self.groups.iter().find(|g| g.name == name)
    }

    /// Positions and triangles as a mesh (file units).
    pub fn to_mesh(&self) -> TriMesh {
        TriMesh::new(self.positions.clone(), self.triangles.clone())
    }
}

/// An OBJ read or write failure, naming the file and the line.
#[derive(Debug, thiserror::Error)]
#[error("{file}{}: {kind}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct ObjError {
    /// Path or source name.
    pub file: String,
    /// 1-based line number, when the error is about a line.
    pub line: Option<usize>,
    /// What went wrong.
    pub kind: ObjErrorKind,
}

/// What went wrong with an OBJ file.
#[derive(Debug, thiserror::Error)]
pub enum ObjErrorKind {
    /// The file could not be read or written.
    #[error("{0}")]
    Io(#[source] std::io::Error),
    /// A statement has too few values or a value that is not a number.
    #[error("`{statement}` expects {expected}, found `{found}`")]
    BadValue {
        /// `v`, `vt`, `vn`, `f`.
        statement: &'static str,
        /// What was expected.
        expected: &'static str,
        /// What was there (truncated to 40 characters).
        found: String,
    },
    /// A coordinate is NaN or infinite.
    #[error("`{statement}` has a NaN or infinite coordinate")]
    NonFinite {
        /// `v`, `vt`, `vn`.
        statement: &'static str,
    },
    /// An index of 0 (OBJ indices start at 1; negative ones count back).
    #[error("{what} index 0 is invalid (OBJ indices start at 1)")]
    ZeroIndex {
        /// `face`, `texture coordinate`, `normal`.
        what: &'static str,
    },
    /// An index that refers to nothing defined so far.
    #[error("{what} index {index} refers to nothing: {defined} defined before this line")]
    IndexOutOfRange {
        /// `face` (positions), `texture coordinate`, `normal`.
        what: &'static str,
        /// The index as written.
        index: i64,
        /// How many were defined so far.
        defined: usize,
    },
    /// A face with fewer than three vertices.
    #[error("face has {0} vertices, expected at least 3")]
    FaceTooShort(usize),
    /// A face with more than [`MAX_FACE_VERTICES`] vertices.
    #[error("face has more than {MAX_FACE_VERTICES} vertices")]
    FaceTooLong,
    /// More positions than 32-bit triangle indices can address.
    #[error("more than {} vertices", u32::MAX)]
    TooManyVertices,
    /// The mesh given to the writer is inconsistent.
    #[error("cannot write: {0}")]
    Invalid(#[source] crate::geom::GeomError),
}

impl Classify for ObjError {
    fn class(&self) -> ErrorClass {
        match &self.kind {
            ObjErrorKind::Io(e) => classify_io(e),
            _ => ErrorClass::BadInput,
        }
    }
}

/// Reads an OBJ file.
pub fn read_obj(path: &Path) -> Result<ObjData, ObjError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ObjError {
        file: name.clone(),
        line: None,
        kind: ObjErrorKind::Io(e),
    })?;
    parse_obj(&bytes, &name)
}

/// Parses OBJ text (bytes or `&str`); `source` names it in errors.
pub fn parse_obj(text: impl AsRef<[u8]>, source: &str) -> Result<ObjData, ObjError> {
    let mut parser = ObjParser::default();
    for (i, line) in text.as_ref().split(|&b| b == b'\n').enumerate() {
        parser.line(line).map_err(|kind| ObjError {
            file: source.to_owned(),
            line: Some(i + 1),
            kind,
        })?;
    }
    Ok(parser.finish())
}

#[derive(Default)]
struct ObjParser {
    data: ObjData,
    /// Group name → index in `data.groups`.
    group_ids: HashMap<String, usize>,
    /// Groups named by the last `g` line, each with the first triangle of its
    /// current stretch.
    current: Vec<(usize, usize)>,
    /// Vertex indices used per group (sorted and deduplicated at the end).
    group_vertices: Vec<Vec<u32>>,
    /// Scratch: the resolved position indices of one face.
    face: Vec<u32>,
}

fn found(token: &[u8]) -> String {
    String::from_utf8_lossy(&token[..token.len().min(40)]).into_owned()
}

fn parse_f32(
    token: Option<&[u8]>,
    statement: &'static str,
    expected: &'static str,
) -> Result<f32, ObjErrorKind> {
    let bad = |t: &[u8]| ObjErrorKind::BadValue {
        statement,
        expected,
        found: found(t),
    };
    let t = token.ok_or_else(|| bad(b"end of line"))?;
    let v: f32 = std::str::from_utf8(t)
        .ok()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad(t))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ObjErrorKind::NonFinite { statement })
    }
}

/// Resolves a 1-based or negative (relative) OBJ index against `defined`
/// elements; returns the 0-based index.
fn resolve(token: &[u8], what: &'static str, defined: usize) -> Result<usize, ObjErrorKind> {
    let index: i64 = std::str::from_utf8(token)
        .ok()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| ObjErrorKind::BadValue {
            statement: "f",
            expected: "vertex references like 1, 1/2, 1//3 or 1/2/3",
            found: found(token),
        })?;
    let out_of_range = || ObjErrorKind::IndexOutOfRange {
        what,
        index,
        defined,
    };
    let zero_based = match index {
        0 => return Err(ObjErrorKind::ZeroIndex { what }),
        i if i > 0 => usize::try_from(i - 1).map_err(|_| out_of_range())?,
        i => {
            let back = usize::try_from(i.unsigned_abs()).map_err(|_| out_of_range())?;
            defined.checked_sub(back).ok_or_else(out_of_range)?
        }
    };
    if zero_based < defined {
        Ok(zero_based)
    } else {
        Err(out_of_range())
    }
}

impl ObjParser {
    fn line(&mut self, line: &[u8]) -> Result<(), ObjErrorKind> {
        let line = match line.iter().position(|&b| b == b'#') {
            Some(hash) => &line[..hash],
            None => line,
        };
        let mut tokens = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|t| !t.is_empty());
        let Some(keyword) = tokens.next() else {
            return Ok(());
        };
        match keyword {
            b"v" => {
                let e = "three numbers x y z";
                let p = Vec3::new(
                    parse_f32(tokens.next(), "v", e)?,
                    parse_f32(tokens.next(), "v", e)?,
                    parse_f32(tokens.next(), "v", e)?,
                );
                if self.data.positions.len() >= u32::MAX as usize {
                    return Err(ObjErrorKind::TooManyVertices);
                }
                self.data.positions.push(p);
            }
            b"vt" => {
                let e = "two numbers u v";
                let t = [
                    parse_f32(tokens.next(), "vt", e)?,
                    parse_f32(tokens.next(), "vt", e)?,
                ];
                self.data.texcoords.push(t);
            }
            b"vn" => {
                let e = "three numbers x y z";
                for _ in 0..3 {
                    parse_f32(tokens.next(), "vn", e)?;
                }
                self.data.normal_count += 1;
            }
            b"f" => self.face(tokens)?,
            b"g" => {
                self.close_groups();
                let names: Vec<String> = tokens
                    .map(|t| String::from_utf8_lossy(t).into_owned())
                    .collect();
                let start = self.data.triangles.len();
                for name in names {
                    let id = match self.group_ids.get(&name) {
                        Some(&id) => id,
                        None => {
                            let id = self.data.groups.len();
                            self.group_ids.insert(name.clone(), id);
                            self.data.groups.push(ObjGroup {
                                name,
                                ..Default::default()
                            });
                            self.group_vertices.push(Vec::new());
                            id
                        }
                    };
                    if !self.current.iter().any(|&(g, _)| g == id) {
                        self.current.push((id, start));
                    }
                }
            }
            // o, usemtl, mtllib, s, l, p and anything unknown: not needed.
            _ => {}
        }
        Ok(())
    }

    fn face<'a>(&mut self, tokens: impl Iterator<Item = &'a [u8]>) -> Result<(), ObjErrorKind> {
        self.face.clear();
        let positions = self.data.positions.len();
        for token in tokens {
            if self.face.len() == MAX_FACE_VERTICES {
                return Err(ObjErrorKind::FaceTooLong);
            }
            let mut parts = token.split(|&b| b == b'/');
            let v = parts.next().unwrap_or_default();
            let p = resolve(v, "face", positions)?;
            if let Some(t) = parts.next().filter(|t| !t.is_empty()) {
                resolve(t, "texture coordinate", self.data.texcoords.len())?;
            }
            if let Some(n) = parts.next().filter(|n| !n.is_empty()) {
                resolve(n, "normal", self.data.normal_count)?;
            }
            if let Some(extra) = parts.next() {
                return Err(ObjErrorKind::BadValue {
                    statement: "f",
                    expected: "at most three /-separated indices per vertex",
                    found: found(extra),
                });
            }
            // < positions <= u32::MAX, checked when the position was added.
            self.face.push(p as u32);
        }
        let [first, rest @ ..] = self.face.as_slice() else {
            return Err(ObjErrorKind::FaceTooShort(0));
        };
        if rest.len() < 2 {
            return Err(ObjErrorKind::FaceTooShort(self.face.len()));
        }
        if rest.len() > 2 {
            self.data.polygons_triangulated += 1;
        }
        for pair in rest.windows(2) {
            self.data.triangles.push([*first, pair[0], pair[1]]);
        }
        for &(g, _) in &self.current {
            self.group_vertices[g].extend_from_slice(&self.face);
        }
        Ok(())
    }

    /// Ends the current stretch of every current group.
    fn close_groups(&mut self) {
        let end = self.data.triangles.len();
        for (g, start) in self.current.drain(..) {
            if end > start {
                let ranges = &mut self.data.groups[g].triangle_ranges;
                // A stretch that continues the previous one extends it.
                match ranges.last_mut() {
                    Some(last) if last.end == start => last.end = end,
                    _ => ranges.push(start..end),
                }
            }
        }
    }

    fn finish(mut self) -> ObjData {
        self.close_groups();
        for (group, mut vertices) in self.data.groups.iter_mut().zip(self.group_vertices) {
            vertices.sort_unstable();
            vertices.dedup();
            group.vertices = vertices;
        }
        self.data
    }
}

/// Writes a mesh as OBJ (`v`, `vn` when the mesh has normals, `f`).
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<(), ObjError> {
    let name = path.display().to_string();
    let err = |kind| ObjError {
        file: name.clone(),
        line: None,
        kind,
    };
    mesh.validate().map_err(|e| err(ObjErrorKind::Invalid(e)))?;
    std::fs::write(path, encode_obj(mesh)).map_err(|e| err(ObjErrorKind::Io(e)))
}

/// A mesh as OBJ text. Floats are printed in Rust's shortest round-trip form,
/// so reading the text back gives the same `f32` values. The mesh should be
/// valid ([`TriMesh::validate`]); [`write_obj`] checks it.
pub fn encode_obj(mesh: &TriMesh) -> String {
    let mut out = String::with_capacity(mesh.positions.len() * 30 + mesh.triangles.len() * 20);
    out.push_str("# written by scanbooth\n");
    // Writing to a String cannot fail.
    for p in &mesh.positions {
        let _ = writeln!(out, "v {} {} {}", p.x, p.y, p.z);
    }
    let normals = mesh
        .normals
        .as_ref()
        .filter(|n| n.len() == mesh.positions.len());
    if let Some(normals) = normals {
        for n in normals {
            let _ = writeln!(out, "vn {} {} {}", n.x, n.y, n.z);
        }
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| u64::from(i) + 1);
        if normals.is_some() {
            let _ = writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}");
        } else {
            let _ = writeln!(out, "f {a} {b} {c}");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_names_file_line_and_problem() {
        let e = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "base.obj").unwrap_err();
        assert_eq!(
            e.to_string(),
            "base.obj:4: face index 0 is invalid (OBJ indices start at 1)"
        );
        assert_eq!(e.class(), ErrorClass::BadInput);
    }

    #[test]
    fn relative_indices_resolve_against_vertices_so_far() {
        assert_eq!(resolve(b"-1", "face", 5).unwrap(), 4);
        assert_eq!(resolve(b"-5", "face", 5).unwrap(), 0);
        assert!(matches!(
            resolve(b"-6", "face", 5),
            Err(ObjErrorKind::IndexOutOfRange {
                index: -6,
                defined: 5,
                ..
            })
        ));
        assert!(matches!(
            resolve(b"-9223372036854775808", "face", 5),
            Err(ObjErrorKind::IndexOutOfRange { .. })
        ));
    }
}
