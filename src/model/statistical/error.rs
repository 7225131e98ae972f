//! Errors of building, reading and using a statistical [`Model`](super::Model):
//! the container's, the PCA's, the encodings' and the MakeHuman assets'
//! errors wrapped, and the model's own (a bad training instance, model data
//! that does not fit together, a wrong caller argument).

use crate::body::assets::BodyError;
use crate::body::pose::PoseError;
use crate::error::{Classify, ErrorClass};
use crate::model::encoding::EncodingError;
use crate::model::file::ModelFileError;
use crate::model::pca::PcaError;
use crate::model::scape::ScapeError;
use std::path::PathBuf;

/// Errors of building, reading and using a [`Model`](super::Model).
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The container could not be read or written.
    #[error(transparent)]
    File(#[from] ModelFileError),
    /// The PCA failed.
    #[error("PCA: {0}")]
    Pca(#[from] PcaError),
    /// Encoding or decoding failed.
    #[error(transparent)]
    Encoding(#[from] EncodingError),
    /// The SCAPE encoder failed.
    #[error("SCAPE: {0}")]
    Scape(#[from] ScapeError),
    /// The MakeHuman assets could not be loaded (only when building an
    /// encoder from them).
    #[error("MakeHuman assets: {0} (run fixtures/makehuman/fetch)")]
    Body(#[from] BodyError),
    /// The rig could not be loaded (only when building from the assets).
    #[error("MakeHuman rig: {0}")]
    Pose(#[from] PoseError),
    /// One training instance could not be used.
    #[error("instance {index}: {reason}")]
    Instance {
        /// Index of the instance in the input.
        index: usize,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// The model file is a valid container but its model data is not.
    #[error("{file}: field `{field}`: {reason}")]
    Data {
        /// The file (or `embedded default model`).
        file: PathBuf,
        /// The field (`metadata.model.kind`, `skin_weight_bone`).
        field: String,
        /// What was expected and found.
        reason: String,
    },
    /// A caller argument is wrong (options, coefficients, pose).
    #[error("{what}: {reason}")]
    Argument {
        /// Which argument.
        what: String,
        /// What was expected.
        reason: String,
    },
}

impl Classify for ModelError {
    fn class(&self) -> ErrorClass {
        match self {
            ModelError::File(e) => e.class(),
            ModelError::Pca(e) => e.class(),
            ModelError::Encoding(e) => e.class(),
            ModelError::Scape(e) => e.class(),
            ModelError::Body(e) => e.class(),
            ModelError::Pose(e) => e.class(),
            ModelError::Instance { .. } | ModelError::Data { .. } | ModelError::Argument { .. } => {
                ErrorClass::BadInput
            }
        }
    }
}
