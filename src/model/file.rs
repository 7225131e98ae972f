//! The model file: one versioned, checksummed container for a statistical
//! body model (docs/model-format.md has the byte layout and a numpy reader).
//!
//! ```text
//! offset  size  field
//! 0       8     magic  b"SBMODEL\0"
//! 8       4     format version, u32 LE (this reader: 1)
//! 12      4     header length H in bytes, u32 LE
//! 16      8     file length in bytes, u64 LE (all of it, checksum included)
//! 24      H     header: UTF-8 JSON object
//!         ...   zero padding; each array starts at a multiple of 64 bytes
//! end-4   4     CRC-32 (IEEE, as zlib.crc32) of every byte before it, u32 LE
//! ```
//!
//! The header holds `encoding` (which encoding the arrays are in), `software`
//! (the writer's name and version), `metadata` (a free JSON object: skeleton,
//! weights lists, component count, …) and `arrays`: for each, `name`, `dtype`
//! (`f16`, `f32`, `f64`, `u32`, `i32`, `u8`), `shape`, `offset` (from the start of
//! the file) and `length` (bytes). Array data is little-endian, row-major.
//!
//! [`ModelFile::parse`] checks, in this order and before allocating anything
//! sized by the header: the minimum length, the magic, the checksum (a
//! truncated file is reported as truncated), the version, the header length,
//! the header JSON, and each array's dtype, shape (a product that overflows or
//! exceeds the file is refused), alignment and bounds. Every error names the
//! file and the field.

use crate::error::{Classify, ErrorClass, classify_io};
use crate::io::atomic::write_atomic;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The first 8 bytes of every model file.
pub const MAGIC: [u8; 8] = *b"SBMODEL\0";
/// The format version this code writes.
pub const FORMAT_VERSION: u32 = 1;
/// The format versions this code reads.
pub const SUPPORTED_VERSIONS: &[u32] = &[1];
/// Bytes before the header (magic, version, header length, file length).
pub const PREAMBLE_LEN: usize = 24;
/// Bytes of the trailing CRC-32.
pub const CHECKSUM_LEN: usize = 4;
/// Alignment of every array's offset (bytes).
pub const ALIGNMENT: usize = 64;
/// Largest JSON header accepted (bytes).
pub const MAX_HEADER_LEN: usize = 64 << 20;

/// Why a model file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// Reading or writing the file failed.
    #[error("{file}: {err}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        err: std::io::Error,
    },
    /// Shorter than the fixed preamble and checksum, or shorter than its
    /// declared length.
    #[error("{file}: truncated: {found} bytes, expected {expected} ({field})")]
    Truncated {
        /// The file.
        file: PathBuf,
        /// Which length was checked.
        field: &'static str,
        /// Bytes expected at least.
        expected: u64,
        /// Bytes found.
        found: u64,
    },
    /// Not a model file.
    #[error("{file}: magic bytes {found:?}, expected {:?} (not a scanbooth model file)", String::from_utf8_lossy(&MAGIC))]
    WrongMagic {
        /// The file.
        file: PathBuf,
        /// The first bytes found.
        found: String,
    },
    /// A format version this code does not read.
    #[error(
        "{file}: format version {found} is not supported (this build reads versions {supported:?})"
    )]
    UnsupportedVersion {
        /// The file.
        file: PathBuf,
        /// Version found.
        found: u32,
        /// Versions supported.
        supported: &'static [u32],
    },
    /// The stored CRC-32 does not match the contents (corrupt file).
    #[error(
        "{file}: checksum mismatch: stored CRC-32 {stored:#010x}, contents give {computed:#010x} (the file is corrupt)"
    )]
    ChecksumMismatch {
        /// The file.
        file: PathBuf,
        /// CRC stored in the last 4 bytes.
        stored: u32,
        /// CRC of the contents.
        computed: u32,
    },
    /// The header is larger than [`MAX_HEADER_LEN`].
    #[error("{file}: header_length {found} bytes exceeds the limit of {limit} bytes")]
    HeaderTooLarge {
        /// The file.
        file: PathBuf,
        /// Declared header length.
        found: u64,
        /// The limit.
        limit: u64,
    },
    /// A field of the header is malformed or inconsistent.
    #[error("{file}: header field `{field}`: {reason}")]
    Header {
        /// The file.
        file: PathBuf,
        /// JSON path of the field (`arrays[2].shape`).
        field: String,
        /// What was expected.
        reason: String,
    },
    /// An array's bytes lie outside the data region of the file.
    #[error(
        "{file}: array `{name}`: bytes {offset}..{end} lie outside the data region {start}..{limit}"
    )]
    OutOfBounds {
        /// The file.
        file: PathBuf,
        /// Array name.
        name: String,
        /// Declared offset.
        offset: u64,
        /// Declared end.
        end: u64,
        /// First byte after the header.
        start: u64,
        /// First byte of the checksum.
        limit: u64,
    },
    /// Shape × dtype size is not the declared byte length, overflows, or
    /// exceeds the file.
    #[error("{file}: array `{name}` field `shape`: {reason}")]
    BadShape {
        /// The file.
        file: PathBuf,
        /// Array name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// No array of that name.
    #[error("{file}: no array `{name}` (arrays: {available})")]
    MissingArray {
        /// The file.
        file: PathBuf,
        /// Requested name.
        name: String,
        /// Names present, comma-separated.
        available: String,
    },
    /// The array exists with another dtype.
    #[error("{file}: array `{name}` field `dtype` is {found}, expected {expected}")]
    WrongDtype {
        /// The file.
        file: PathBuf,
        /// Array name.
        name: String,
        /// Dtype stored.
        found: Dtype,
        /// Dtype requested.
        expected: Dtype,
    },
    /// The writer was given an inconsistent array or metadata.
    #[error("model writer: {reason}")]
    Writer {
        /// What is wrong.
        reason: String,
    },
}

impl Classify for ModelFileError {
    fn class(&self) -> ErrorClass {
        match self {
            ModelFileError::Io { err, .. } => classify_io(err),
            ModelFileError::Writer { .. } => ErrorClass::Runtime,
            _ => ErrorClass::BadInput,
        }
    }
}

/// Element type of an array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dtype {
    /// 16-bit IEEE float (binary16: 10-bit mantissa, relative rounding
    /// error ≤ 2⁻¹¹ in the normal range).
    F16,
    /// 32-bit IEEE float.
    F32,
    /// 64-bit IEEE float.
    F64,
    /// Unsigned 32-bit integer.
    U32,
    /// Signed 32-bit integer.
    I32,
    /// Byte.
    U8,
}

impl Dtype {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Dtype::F32 | Dtype::U32 | Dtype::I32 => 4,
            Dtype::F64 => 8,
            Dtype::F16 => 2,
            Dtype::U8 => 1,
        }
    }
    /// The name used in the header.
    pub fn name(self) -> &'static str {
        match self {
            Dtype::F16 => "f16",
            Dtype::F32 => "f32",
            Dtype::F64 => "f64",
            Dtype::U32 => "u32",
            Dtype::I32 => "i32",
            Dtype::U8 => "u8",
        }
    }
}

impl std::fmt::Display for Dtype {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An element type storable in a model file (f16, f32, f64, u32, i32, u8).
pub trait Element: Copy + sealed::Sealed {
    /// Its dtype.
    const DTYPE: Dtype;
    /// Appends the little-endian bytes of `self`.
    fn put_le(self, out: &mut Vec<u8>);
    /// Decodes one element from `Self::DTYPE.size()` little-endian bytes.
    fn get_le(bytes: &[u8]) -> Self;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for half::f16 {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
    impl Sealed for u32 {}
    impl Sealed for i32 {}
    impl Sealed for u8 {}
}

macro_rules! element {
    ($t:ty, $d:expr, $n:expr) => {
        impl Element for $t {
            const DTYPE: Dtype = $d;
            fn put_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get_le(bytes: &[u8]) -> Self {
                let mut b = [0u8; $n];
                b.copy_from_slice(&bytes[..$n]);
                <$t>::from_le_bytes(b)
            }
        }
    };
}
element!(half::f16, Dtype::F16, 2);
element!(f32, Dtype::F32, 4);
element!(f64, Dtype::F64, 8);
element!(u32, Dtype::U32, 4);
element!(i32, Dtype::I32, 4);
element!(u8, Dtype::U8, 1);

/// One entry of the header's array table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArrayEntry {
    /// Unique name.
    pub name: String,
    /// Element type.
    pub dtype: Dtype,
    /// Dimensions, row-major (empty = scalar).
    pub shape: Vec<u64>,
    /// Byte offset from the start of the file (a multiple of [`ALIGNMENT`]).
    pub offset: u64,
    /// Byte length (product of `shape` × dtype size).
    pub length: u64,
}

/// The JSON header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// The encoding the arrays hold (`vertex`, `global`, `local`, `scape`, …).
    pub encoding: String,
    /// Name and version of the writing software (`scanbooth 0.1.0`).
    pub software: String,
    /// Free metadata (skeleton, weights lists, component count, …).
    pub metadata: Map<String, Value>,
    /// The array table.
    pub arrays: Vec<ArrayEntry>,
}

/// A typed array read from a model file.
#[derive(Debug, Clone, PartialEq)]
pub struct ArrayData<T> {
    /// Dimensions, row-major.
    pub shape: Vec<usize>,
    /// Elements, row-major.
    pub data: Vec<T>,
}

/// Builds a model file in memory, then writes it atomically.
#[derive(Debug, Clone)]
pub struct ModelFileWriter {
    encoding: String,
    metadata: Map<String, Value>,
    /// (entry without offset, little-endian bytes).
    arrays: Vec<(ArrayEntry, Vec<u8>)>,
}

impl ModelFileWriter {
    /// A writer for arrays in `encoding`.
    pub fn new(encoding: &str) -> Self {
        ModelFileWriter {
            encoding: encoding.to_string(),
            metadata: Map::new(),
            arrays: Vec::new(),
        }
    }

    /// Sets metadata `key` (replacing an earlier value).
    pub fn set_metadata(&mut self, key: &str, value: Value) -> &mut Self {
        self.metadata.insert(key.to_string(), value);
        self
    }

    /// Adds an array of `shape` (row-major); refuses a duplicate name or a
    /// shape whose product is not `data.len()`.
    pub fn add_array<T: Element>(
        &mut self,
        name: &str,
        shape: &[usize],
        data: &[T],
    ) -> Result<&mut Self, ModelFileError> {
        let writer = |reason: String| ModelFileError::Writer { reason };
        if self.arrays.iter().any(|(e, _)| e.name == name) {
            return Err(writer(format!("array `{name}` added twice")));
        }
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &n| acc.checked_mul(n))
            .ok_or_else(|| writer(format!("array `{name}`: shape {shape:?} overflows")))?;
        if count != data.len() {
            return Err(writer(format!(
                "array `{name}`: shape {shape:?} holds {count} elements, data has {}",
                data.len()
            )));
        }
        let mut bytes = Vec::with_capacity(data.len() * T::DTYPE.size());
        for &v in data {
            v.put_le(&mut bytes);
        }
        let entry = ArrayEntry {
            name: name.to_string(),
            dtype: T::DTYPE,
            shape: shape.iter().map(|&n| n as u64).collect(),
            offset: 0,
            length: bytes.len() as u64,
        };
        self.arrays.push((entry, bytes));
        Ok(self)
    }

    /// The complete file as bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelFileError> {
        let writer = |reason: String| ModelFileError::Writer { reason };
        // The header's length depends on the offsets it lists, which depend
        // on the header's length: iterate until the padded length is stable.
        let mut data_start = align(PREAMBLE_LEN + 256);
        let (header_json, entries) = loop {
            let mut entries = Vec::with_capacity(self.arrays.len());
            let mut at = data_start;
            for (e, bytes) in &self.arrays {
                let mut e = e.clone();
                e.offset = at as u64;
                at = align(at + bytes.len());
                entries.push(e);
            }
            let header = Header {
                encoding: self.encoding.clone(),
                software: format!("scanbooth {}", env!("CARGO_PKG_VERSION")),
                metadata: self.metadata.clone(),
                arrays: entries.clone(),
            };
            let json =
                serde_json::to_vec(&header).map_err(|e| writer(format!("header JSON: {e}")))?;
            let needed = align(PREAMBLE_LEN + json.len());
            if needed <= data_start {
                break (json, entries);
            }
            data_start = needed;
        };
        if header_json.len() > MAX_HEADER_LEN {
            return Err(writer(format!(
                "header of {} bytes exceeds the limit of {MAX_HEADER_LEN}",
                header_json.len()
            )));
        }
        let end_of_data = entries
            .last()
            .map_or(data_start, |e| (e.offset + e.length) as usize);
        let file_len = end_of_data + CHECKSUM_LEN;
        let mut out = Vec::with_capacity(file_len);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(header_json.len() as u32).to_le_bytes());
        out.extend_from_slice(&(file_len as u64).to_le_bytes());
        out.extend_from_slice(&header_json);
        for (e, (_, bytes)) in entries.iter().zip(&self.arrays) {
            out.resize(e.offset as usize, 0);
            out.extend_from_slice(bytes);
        }
        out.resize(end_of_data, 0);
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }

    /// Writes the file atomically (temporary file, fsync, rename).
    pub fn write(&self, path: &Path) -> Result<(), ModelFileError> {
        let bytes = self.to_bytes()?;
        write_atomic(path, &bytes).map_err(|err| ModelFileError::Io {
            file: path.to_path_buf(),
            err,
        })
    }
}

fn align(n: usize) -> usize {
    n.div_ceil(ALIGNMENT) * ALIGNMENT
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// A parsed, verified model file.
#[derive(Debug, Clone)]
pub struct ModelFile {
    file: PathBuf,
    version: u32,
    header: Header,
    index: BTreeMap<String, usize>,
    bytes: Vec<u8>,
}

impl ModelFile {
    /// Reads and verifies `path` (see the module docs for the checks).
    pub fn read(path: &Path) -> Result<ModelFile, ModelFileError> {
        let bytes = std::fs::read(path).map_err(|err| ModelFileError::Io {
            file: path.to_path_buf(),
            err,
        })?;
        ModelFile::parse(bytes, path)
    }

    /// Whether `bytes` start with the model file magic (for file sniffing).
    pub fn has_magic(bytes: &[u8]) -> bool {
        bytes.starts_with(&MAGIC)
    }

    /// Verifies `bytes`, read from `source` (named in every error).
    pub fn parse(bytes: Vec<u8>, source: &Path) -> Result<ModelFile, ModelFileError> {
        let file = source.to_path_buf();
        let n = bytes.len();
        let min = PREAMBLE_LEN + CHECKSUM_LEN;
        if n < min {
            return Err(ModelFileError::Truncated {
                file,
                field: "preamble and checksum",
                expected: min as u64,
                found: n as u64,
            });
        }
        if bytes[..8] != MAGIC {
            return Err(ModelFileError::WrongMagic {
                file,
                found: String::from_utf8_lossy(&bytes[..8]).into_owned(),
            });
        }
        let declared_len = u64_at(&bytes, 16);
        let stored = u32_at(&bytes, n - CHECKSUM_LEN);
        let computed = crc32fast::hash(&bytes[..n - CHECKSUM_LEN]);
        if stored != computed {
            if declared_len > n as u64 {
                return Err(ModelFileError::Truncated {
                    file,
                    field: "file_length",
                    expected: declared_len,
                    found: n as u64,
                });
            }
            return Err(ModelFileError::ChecksumMismatch {
                file,
                stored,
                computed,
            });
        }
        let version = u32_at(&bytes, 8);
        if !SUPPORTED_VERSIONS.contains(&version) {
            return Err(ModelFileError::UnsupportedVersion {
                file,
                found: version,
                supported: SUPPORTED_VERSIONS,
            });
        }
        if declared_len != n as u64 {
            return Err(ModelFileError::Header {
                file,
                field: "file_length".into(),
                reason: format!("declares {declared_len} bytes, the file has {n}"),
            });
        }
        let header_len = u32_at(&bytes, 12) as usize;
        if header_len > MAX_HEADER_LEN {
            return Err(ModelFileError::HeaderTooLarge {
                file,
                found: header_len as u64,
                limit: MAX_HEADER_LEN as u64,
            });
        }
        let data_limit = n - CHECKSUM_LEN;
        let header_end = PREAMBLE_LEN + header_len;
        if header_end > data_limit {
            return Err(ModelFileError::Header {
                file,
                field: "header_length".into(),
                reason: format!("{header_len} bytes run past the data region (file of {n} bytes)"),
            });
        }
        let mut de = serde_json::Deserializer::from_slice(&bytes[PREAMBLE_LEN..header_end]);
        let header: Header =
            serde_path_to_error::deserialize(&mut de).map_err(|e| ModelFileError::Header {
                file: file.clone(),
                field: e.path().to_string(),
                reason: e.inner().to_string(),
            })?;
        let mut index = BTreeMap::new();
        for (i, a) in header.arrays.iter().enumerate() {
            check_entry(&file, i, a, header_end as u64, data_limit as u64)?;
            if index.insert(a.name.clone(), i).is_some() {
                return Err(ModelFileError::Header {
                    file,
                    field: format!("arrays[{i}].name"),
                    reason: format!("`{}` appears twice", a.name),
                });
            }
        }
        Ok(ModelFile {
            file,
            version,
            header,
            index,
            bytes,
        })
    }

    /// The file these bytes came from.
    pub fn path(&self) -> &Path {
        &self.file
    }
    /// The format version read.
    pub fn version(&self) -> u32 {
        self.version
    }
    /// The whole header.
    pub fn header(&self) -> &Header {
        &self.header
    }
    /// The encoding name.
    pub fn encoding(&self) -> &str {
        &self.header.encoding
    }
    /// The metadata object.
    pub fn metadata(&self) -> &Map<String, Value> {
        &self.header.metadata
    }
    /// The array table.
    pub fn arrays(&self) -> &[ArrayEntry] {
        &self.header.arrays
    }
    /// Total size of the file (bytes).
    pub fn len_bytes(&self) -> usize {
        self.bytes.len()
    }

    /// The table entry of array `name`.
    pub fn entry(&self, name: &str) -> Result<&ArrayEntry, ModelFileError> {
        self.index
            .get(name)
            .map(|&i| &self.header.arrays[i])
            .ok_or_else(|| ModelFileError::MissingArray {
                file: self.file.clone(),
                name: name.to_string(),
                available: self
                    .header
                    .arrays
                    .iter()
                    .map(|a| a.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Array `name` decoded as `T` (its dtype must be `T::DTYPE`).
    pub fn array<T: Element>(&self, name: &str) -> Result<ArrayData<T>, ModelFileError> {
        let e = self.entry(name)?;
        if e.dtype != T::DTYPE {
            return Err(ModelFileError::WrongDtype {
                file: self.file.clone(),
                name: name.to_string(),
                found: e.dtype,
                expected: T::DTYPE,
            });
        }
        // Offsets and lengths were checked against the file in `parse`.
        let raw = &self.bytes[e.offset as usize..(e.offset + e.length) as usize];
        Ok(ArrayData {
            shape: e.shape.iter().map(|&n| n as usize).collect(),
            data: raw.chunks_exact(T::DTYPE.size()).map(T::get_le).collect(),
        })
    }

    /// Array `name` as `f16`.
    pub fn array_f16(&self, name: &str) -> Result<ArrayData<half::f16>, ModelFileError> {
        self.array(name)
    }
    /// Array `name` as `f32`.
    pub fn array_f32(&self, name: &str) -> Result<ArrayData<f32>, ModelFileError> {
        self.array(name)
    }
    /// Array `name` as `f64`.
    pub fn array_f64(&self, name: &str) -> Result<ArrayData<f64>, ModelFileError> {
        self.array(name)
    }
    /// Array `name` as `u32`.
    pub fn array_u32(&self, name: &str) -> Result<ArrayData<u32>, ModelFileError> {
        self.array(name)
    }
    /// Array `name` as `i32`.
    pub fn array_i32(&self, name: &str) -> Result<ArrayData<i32>, ModelFileError> {
        self.array(name)
    }
    /// Array `name` as `u8`.
    pub fn array_u8(&self, name: &str) -> Result<ArrayData<u8>, ModelFileError> {
        self.array(name)
    }
}

/// Checks one array entry against the file: shape product × dtype size
/// (overflow, larger than the file, ≠ length), alignment and bounds.
fn check_entry(
    file: &Path,
    i: usize,
    a: &ArrayEntry,
    data_start: u64,
    data_limit: u64,
) -> Result<(), ModelFileError> {
    let bad_shape = |reason: String| ModelFileError::BadShape {
        file: file.to_path_buf(),
        name: a.name.clone(),
        reason,
    };
    let count = a
        .shape
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| {
            bad_shape(format!(
                "{:?}: the product of the dimensions overflows",
                a.shape
            ))
        })?;
    let bytes = count.checked_mul(a.dtype.size() as u64).ok_or_else(|| {
        bad_shape(format!(
            "{:?} × {} bytes overflows",
            a.shape,
            a.dtype.size()
        ))
    })?;
    if bytes > data_limit {
        return Err(bad_shape(format!(
            "{:?} declares {count} {} elements ({bytes} bytes) but the file holds only {data_limit} bytes of data",
            a.shape, a.dtype
        )));
    }
    if bytes != a.length {
        return Err(bad_shape(format!(
            "{:?} × {} bytes = {bytes} bytes, but `arrays[{i}].length` is {}",
            a.shape,
            a.dtype.size(),
            a.length
        )));
    }
    if !a.offset.is_multiple_of(ALIGNMENT as u64) {
        return Err(ModelFileError::Header {
            file: file.to_path_buf(),
            field: format!("arrays[{i}].offset"),
            reason: format!("{} is not a multiple of {ALIGNMENT}", a.offset),
        });
    }
    let end = a.offset.checked_add(a.length);
    if a.offset < data_start || end.is_none_or(|e| e > data_limit) {
        return Err(ModelFileError::OutOfBounds {
            file: file.to_path_buf(),
            name: a.name.clone(),
            offset: a.offset,
            end: end.unwrap_or(u64::MAX),
            start: data_start,
            limit: data_limit,
        });
    }
    Ok(())
}
