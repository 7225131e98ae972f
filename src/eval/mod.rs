//! The paper's evaluation (Colaianni et al. 2014, §3 and §4.1; DESIGN.md §6):
//! generalization of the vertex, global, local and SCAPE encodings under
//! k-fold cross-validation, the variance of posed vs pose-normalised data,
//! the pose invariance of the local encoding, and clustering along the first
//! eigenvector for sizes. `docs/evaluation.md` has the figures.
//!
//! - [`context`]: the model pieces every evaluation shares (template, cmu_mb
//!   skeleton embedding, the four encodings), built from the MakeHuman assets;
//! - [`data`]: the instances (a folder of PLY meshes, or a seeded population
//!   posed with the paper's relaxed-pose variation);
//! - [`generalization`], [`variance`], [`pose_invariance`], [`clustering`]:
//!   one evaluation each, returning a serialisable report;
//! - [`output`]: CSV / JSON writing; [`plot`]: the PNG plots;
//! - [`accuracy`]: the product's accuracy benchmark on the evaluation
//!   population (`scanbooth eval accuracy`), replaying synthetic sessions
//!   through the booth's own code path.
//!
//! Units: metres in the library's meshes and features; the reports give
//! distances in millimetres (`_mm`) and variances in m² (`_m2`) or mm²
//! (`_mm2`), as their field names say.

pub mod accuracy;
pub mod clustering;
pub mod context;
pub mod data;
pub mod generalization;
pub mod output;
pub mod plot;
pub mod pose_invariance;
pub mod robustness;
pub mod variance;

use crate::body::assets::BodyError;
use crate::body::pose::PoseError;
use crate::error::{Classify, ErrorClass};
use crate::io::ply::PlyError;
use crate::measure::MeasureError;
use crate::model::encoding::EncodingError;
use crate::model::pca::PcaError;
use crate::model::scape::ScapeError;
use std::path::PathBuf;

/// A progress sink: each call is one line for a human (the CLI prints it on
/// stderr; tests pass a no-op).
pub type Progress<'a> = &'a (dyn Fn(&str) + Sync);

/// A progress sink that drops every message.
pub fn quiet(_: &str) {}

/// Errors of the evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Loading the template, targets or rigs failed.
    #[error(transparent)]
    Body(#[from] BodyError),
    /// Posing a generated body failed.
    #[error(transparent)]
    Pose(#[from] PoseError),
    /// An encoding failed on an instance.
    #[error(transparent)]
    Encoding(#[from] EncodingError),
    /// The SCAPE encoding failed on an instance.
    #[error(transparent)]
    Scape(#[from] ScapeError),
    /// A PCA failed.
    #[error(transparent)]
    Pca(#[from] PcaError),
    /// A measurement of a decoded body failed.
    #[error(transparent)]
    Measure(#[from] MeasureError),
    /// An instance mesh could not be read.
    #[error(transparent)]
    Ply(#[from] PlyError),
    /// Reading a folder or writing a result failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The data (a folder of meshes, an option) does not fit the evaluation.
    #[error("{source_name}: {field}: {reason}")]
    BadData {
        /// Where the data came from (a folder, a file, `options`).
        source_name: String,
        /// The field (`vertex count`, `folds`).
        field: String,
        /// What was expected and found.
        reason: String,
    },
    /// Recording a benchmark session failed.
    #[error(transparent)]
    Scan(#[from] crate::synth::scan::ScanError),
    /// Drawing a plot failed.
    #[error("plot {name}: {reason}")]
    Plot {
        /// The plot file.
        name: String,
        /// What failed.
        reason: String,
    },
}

impl Classify for EvalError {
    fn class(&self) -> ErrorClass {
        match self {
            EvalError::Body(e) => e.class(),
            EvalError::Pose(e) => e.class(),
            EvalError::Encoding(e) => e.class(),
            EvalError::Scape(e) => e.class(),
            EvalError::Pca(e) => e.class(),
            EvalError::Measure(e) => e.class(),
            EvalError::Ply(e) => e.class(),
            EvalError::Scan(e) => e.class(),
            EvalError::BadData { .. } => ErrorClass::BadInput,
            EvalError::Io { .. } | EvalError::Plot { .. } => ErrorClass::Runtime,
        }
    }
}

/// A bad-data error.
/// The local encoding of `model`, which the fit needs; else an error naming
/// the model's kind.
pub(crate) fn local_encoding(
    model: &crate::model::Model,
) -> Result<&crate::model::local::LocalEncoding, EvalError> {
    model.local().ok_or_else(|| {
        bad(
            "model",
            "encoding",
            format!(
                "the fit needs a local-encoding model, this one is `{}`",
                model.kind().name()
            ),
        )
    })
}

pub(crate) fn bad(
    source_name: impl Into<String>,
    field: impl Into<String>,
    reason: impl Into<String>,
) -> EvalError {
    EvalError::BadData {
        source_name: source_name.into(),
        field: field.into(),
        reason: reason.into(),
    }
}

/// Mean per-vertex distance between two meshes of the same topology (mm).
/// Lengths must agree (the callers decode from the same encoding).
pub fn mean_distance_mm(a: &[glam::Vec3], b: &[glam::Vec3]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.as_dvec3() - q.as_dvec3()).length())
        .sum::<f64>()
        / a.len() as f64
        * 1e3
}
