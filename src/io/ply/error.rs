//! The error of PLY reading and writing.
use crate::error::{Classify, ErrorClass, classify_io};
use crate::geom::GeomError;

/// A PLY read or write failure, naming the file (or the source name given to
/// [`super::parse_ply`]) and what was wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {kind}")]
pub struct PlyError {
    /// The path or source name the data came from or was meant for.
    pub file: String,
    /// What went wrong (boxed: the error travels in every `Result`).
    pub kind: Box<PlyErrorKind>,
}

impl PlyError {
    pub(crate) fn new(file: &str, kind: PlyErrorKind) -> Self {
        PlyError {
            file: file.to_owned(),
            kind: Box::new(kind),
        }
    }

    /// What went wrong.
    pub fn kind(&self) -> &PlyErrorKind {
        &self.kind
    }
}

/// What went wrong with a PLY file.
#[derive(Debug, thiserror::Error)]
pub enum PlyErrorKind {
    /// The file could not be read or written.
    #[error("{0}")]
    Io(#[source] std::io::Error),
    /// The file has no bytes at all.
    #[error("empty file (expected a PLY header starting with `ply`)")]
    Empty,
    /// The header does not parse (the parser's message, with its line).
    #[error("bad header: {0}")]
    Header(String),
    /// A required element is not declared.
    #[error("the header declares no `{0}` element")]
    MissingElement(&'static str),
    /// A required property of an element is not declared.
    #[error("element `{element}` has no property `{property}`")]
    MissingProperty {
        /// Element name (`vertex`, `face`).
        element: String,
        /// Property that was expected.
        property: &'static str,
    },
    /// A property we read has a type we do not accept.
    #[error("property `{element}.{property}` is declared as {found}, expected {expected}")]
    PropertyType {
        /// Element name.
        element: String,
        /// Property name.
        property: String,
        /// The declared type, as in the header.
        found: String,
        /// What we accept.
        expected: &'static str,
    },
    /// The header declares more elements than the bytes after it can hold
    /// (checked before anything is allocated).
    #[error(
        "the header declares {count} `{element}` elements needing at least {needed_bytes} bytes, \
         but only {available_bytes} bytes follow the header (truncated file?)"
    )]
    TooShort {
        /// The first element that does not fit.
        element: String,
        /// Its declared count.
        count: usize,
        /// Bytes needed at the least for all elements up to this one.
        needed_bytes: u128,
        /// Bytes after `end_header`.
        available_bytes: usize,
    },
    /// The data ended inside an element.
    #[error("truncated while reading `{element}` elements: {detail}")]
    Truncated {
        /// Element being read.
        element: String,
        /// The parser's message.
        detail: String,
    },
    /// An element's data does not parse (bad number, bad list length).
    #[error("bad `{element}` data: {detail}")]
    Payload {
        /// Element being read.
        element: String,
        /// The parser's message.
        detail: String,
    },
    /// Vertices with NaN or infinite coordinates (refused unless
    /// [`super::ReadOptions::allow_non_finite`]).
    #[error("{count} vertices have NaN or infinite coordinates (first: vertex {first})")]
    NonFinite {
        /// How many vertices.
        count: usize,
        /// Index of the first one.
        first: usize,
    },
    /// A face references a vertex that does not exist.
    #[error("face {face} references vertex {index} but there are {vertex_count} vertices")]
    FaceIndex {
        /// Face index (in file order).
        face: usize,
        /// The offending index as written.
        index: i64,
        /// Number of vertices in the file.
        vertex_count: usize,
    },
    /// A face with fewer than three vertices.
    #[error("face {face} has {len} vertices, expected at least 3")]
    FaceTooShort {
        /// Face index (in file order).
        face: usize,
        /// Its number of vertices.
        len: usize,
    },
    /// More vertices than 32-bit triangle indices can address.
    #[error("{count} vertices: more than the {max} that 32-bit face indices can address")]
    TooManyVertices {
        /// Vertex count.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// The cloud or mesh given to a writer is inconsistent.
    #[error("cannot write: {0}")]
    Invalid(#[source] GeomError),
}

impl Classify for PlyError {
    fn class(&self) -> ErrorClass {
        match self.kind() {
            PlyErrorKind::Io(e) => classify_io(e),
            _ => ErrorClass::BadInput,
        }
    }
}
