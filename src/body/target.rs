//! MakeHuman morph targets (`.target.gz`): sparse per-vertex offsets of the
//! full base mesh, and a cache so a population reads each file once.
//!
//! Format (checked on the anny 0.6.2 files): gzip of text lines
//! `vertex_index dx dy dz`, the index 0-based into the full 19158-vertex
//! `base.obj`, the offset in decimetres in the base mesh's frame (+Y up).
//! Empty lines and lines starting with `#` are ignored; some files are empty
//! (the `universal-*-averagemuscle-averageweight` targets: zero offset).
//! Applying a target with weight `w` adds `w × offset × 0.1` metres.
use super::assets::{Assets, BodyError};
use flate2::read::GzDecoder;
use glam::Vec3;
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// Decimetres (MakeHuman's unit) to metres.
pub const DM_TO_M: f32 = 0.1;

/// One morph target: vertex indices (into the full base mesh) and their
/// offsets in decimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    source: String,
    indices: Vec<u32>,
    offsets_dm: Vec<Vec3>,
}

impl Target {
    /// Parses target text (`vertex_index dx dy dz` lines, decimetres);
    /// `source` names the file in errors. A line with another number of
    /// fields, a value that is not a number, or a non-finite offset is an
    /// error naming the source and the 1-based line.
    pub fn parse(text: impl AsRef<[u8]>, source: &str) -> Result<Target, BodyError> {
        let text = text.as_ref();
        let mut indices = Vec::new();
        let mut offsets_dm = Vec::new();
        for (line_no, raw) in text.split(|&b| b == b'\n').enumerate() {
            let err = |message: String| BodyError::TargetParse {
                file: source.to_string(),
                line: line_no + 1,
                message,
            };
            let line = std::str::from_utf8(raw)
                .map_err(|_| err("line is not UTF-8 text".into()))?
                .trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut fields = line.split_ascii_whitespace();
            let (Some(i), Some(x), Some(y), Some(z), None) = (
                fields.next(),
                fields.next(),
                fields.next(),
                fields.next(),
                fields.next(),
            ) else {
                return Err(err(format!(
                    "expected `vertex_index dx dy dz` (4 fields), found `{}`",
                    truncate(line)
                )));
            };
            let index: u32 = i.parse().map_err(|_| {
                err(format!(
                    "vertex index `{}` is not a non-negative integer",
                    truncate(i)
                ))
            })?;
            let mut d = [0f32; 3];
            for (slot, (name, s)) in d.iter_mut().zip([("dx", x), ("dy", y), ("dz", z)]) {
                let v: f32 = s
                    .parse()
                    .map_err(|_| err(format!("{name} `{}` is not a number", truncate(s))))?;
                if !v.is_finite() {
                    return Err(err(format!("{name} `{}` is not finite", truncate(s))));
                }
                *slot = v;
            }
            indices.push(index);
            offsets_dm.push(Vec3::from_array(d));
        }
        Ok(Target {
            source: source.to_string(),
            indices,
            offsets_dm,
        })
    }

    /// Reads and parses a gzip-compressed target file.
    pub fn load_gz(path: &Path) -> Result<Target, BodyError> {
        let io_err = |source| BodyError::Io {
            file: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io_err)?;
        let mut text = Vec::new();
        GzDecoder::new(std::io::BufReader::new(file))
            .read_to_end(&mut text)
            .map_err(io_err)?;
        Target::parse(&text, &path.display().to_string())
    }

    /// Checks every vertex index is below `vertex_count`; the error names
    /// the source, the entry (1-based, = the line in files without comments)
    /// and the index.
    pub fn validate(&self, vertex_count: usize) -> Result<(), BodyError> {
        match self
            .indices
            .iter()
            .position(|&i| i as usize >= vertex_count)
        {
            None => Ok(()),
            Some(k) => Err(BodyError::TargetParse {
                file: self.source.clone(),
                line: k + 1,
                message: format!(
                    "vertex index {} is out of range: the mesh has {vertex_count} vertices (entry {})",
                    self.indices[k],
                    k + 1
                ),
            }),
        }
    }

    /// Adds `weight × offset × 0.1` (metres) to the listed vertices of
    /// `positions` (the full mesh, metres). Call [`Target::validate`] first:
    /// indices outside `positions` are skipped, never a panic.
    pub fn apply(&self, positions: &mut [Vec3], weight: f32) {
        let s = weight * DM_TO_M;
        for (&i, &d) in self.indices.iter().zip(&self.offsets_dm) {
            if let Some(p) = positions.get_mut(i as usize) {
                *p += d * s;
            }
        }
    }

    /// The file (or source name) the target came from.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The moved vertex indices (full mesh), in file order.
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }

    /// The offsets in decimetres, parallel to [`Target::indices`].
    pub fn offsets_dm(&self) -> &[Vec3] {
        &self.offsets_dm
    }

    /// Number of moved vertices.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// Whether the target moves nothing.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

/// Targets loaded on first use, keyed by the name relative to `targets/`
/// without extension (`macrodetails/universal-female-young-averagemuscle-averageweight`),
/// each validated against the mesh's vertex count. Shared by reference
/// across threads (a mutex guards the map; loading happens outside it).
#[derive(Debug)]
pub struct TargetCache {
    assets: Assets,
    vertex_count: usize,
    loaded: Mutex<HashMap<String, Arc<Target>>>,
}

impl TargetCache {
    /// An empty cache over `assets` for a mesh of `vertex_count` vertices
    /// (19158 for the full base mesh).
    pub fn new(assets: Assets, vertex_count: usize) -> TargetCache {
        TargetCache {
            assets,
            vertex_count,
            loaded: Mutex::new(HashMap::new()),
        }
    }

    /// The target `rel` (see [`Assets::target`]), read and validated on the
    /// first call, shared afterwards.
    pub fn get(&self, rel: &str) -> Result<Arc<Target>, BodyError> {
        if let Some(t) = self.lock().get(rel) {
            return Ok(Arc::clone(t));
        }
        let target = Target::load_gz(&self.assets.target(rel))?;
        target.validate(self.vertex_count)?;
        let target = Arc::new(target);
        self.lock()
            .entry(rel.to_string())
            .or_insert_with(|| Arc::clone(&target));
        Ok(target)
    }

    /// Number of targets loaded so far.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// Whether nothing is loaded yet.
    pub fn is_empty(&self) -> bool {
        self.lock().is_empty()
    }

    /// The asset folder.
    pub fn assets(&self) -> &Assets {
        &self.assets
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<Target>>> {
        // A panic while holding the lock cannot leave the map inconsistent
        // (inserts are single calls), so a poisoned lock is still usable.
        self.loaded
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lines_comments_and_blank_lines() {
        let t = Target::parse("# a comment\n3 1 -2 0.5\n\n0 .026 -.5 -.131\n", "t").unwrap();
        assert_eq!(t.indices(), &[3, 0]);
        assert_eq!(t.offsets_dm()[0], Vec3::new(1.0, -2.0, 0.5));
        assert_eq!(t.offsets_dm()[1], Vec3::new(0.026, -0.5, -0.131));
    }

    #[test]
    fn apply_adds_weight_times_offset_in_metres() {
        let t = Target::parse("1 2 0 -4\n", "t").unwrap();
        let mut p = vec![Vec3::ZERO, Vec3::new(1.0, 1.0, 1.0)];
        t.apply(&mut p, 0.5);
        assert_eq!(p[0], Vec3::ZERO);
        assert!(
            (p[1] - Vec3::new(1.1, 1.0, 0.8)).length() < 1e-6,
            "{:?}",
            p[1]
        );
    }

    #[test]
    fn bad_field_count_names_file_and_line() {
        let e = Target::parse("0 1 2 3\n1 2 3\n", "bad.target").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("bad.target:2:"), "{msg}");
        assert!(msg.contains("4 fields"), "{msg}");
    }

    #[test]
    fn non_number_and_non_finite_are_errors() {
        let msg = Target::parse("0 1 x 3\n", "f").unwrap_err().to_string();
        assert!(msg.contains("f:1:") && msg.contains("dy `x`"), "{msg}");
        let msg = Target::parse("0 1 2 inf\n", "f").unwrap_err().to_string();
        assert!(msg.contains("dz") && msg.contains("not finite"), "{msg}");
        let msg = Target::parse("-1 1 2 3\n", "f").unwrap_err().to_string();
        assert!(msg.contains("vertex index `-1`"), "{msg}");
    }

    #[test]
    fn out_of_range_index_is_a_validation_error() {
        let t = Target::parse("0 1 1 1\n7 1 1 1\n", "far.target").unwrap();
        assert!(t.validate(8).is_ok());
        let msg = t.validate(7).unwrap_err().to_string();
        assert!(
            msg.contains("far.target:2") && msg.contains("index 7"),
            "{msg}"
        );
        // Applying to a too-short mesh skips the index instead of panicking.
        let mut p = vec![Vec3::ZERO; 2];
        t.apply(&mut p, 1.0);
        assert_eq!(p[0], Vec3::splat(0.1));
    }
}
