//! [`ReplayError`]: what can fail in a replay or a fit-to-outputs run, and
//! its class (bad input or a runtime failure) for the exit code.

use std::path::PathBuf;

use crate::error::{Classify, ErrorClass, classify_io};
use crate::fit::FitError;
use crate::fit::refine::RefineError;
use crate::io::gltf::GltfError;
use crate::io::obj::ObjError;
use crate::io::ply::PlyError;
use crate::io::session::SessionError;
use crate::measure::MeasureError;
use crate::model::encoding::EncodingError;
use crate::model::statistical::ModelError;
use crate::register::RegisterError;
use crate::render::RenderError;

/// Errors of a replay or a fit-to-outputs run; each names what failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The session could not be opened or read.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// Processing or merging the views failed.
    #[error(transparent)]
    Merge(#[from] RegisterError),
    /// The model is not usable (not a local-encoding model, corrupt).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The fit failed.
    #[error(transparent)]
    Fit(#[from] FitError),
    /// Every fit tried failed its self-check; the best one's preview and
    /// fit.json are in `out`.
    #[error(
        "{source}; what the fit found is in {}: preview.png and fit.json (verdict `rejected`, every check)",
        out.display()
    )]
    Rejected {
        /// The output folder holding the diagnostics.
        out: PathBuf,
        /// The fit's refusal.
        source: FitError,
    },
    /// The optional refinement failed.
    #[error(transparent)]
    Refine(#[from] RefineError),
    /// The skeleton of the fitted body could not be embedded.
    #[error(transparent)]
    Encoding(#[from] EncodingError),
    /// A measurement could not be taken on the fitted body.
    #[error(transparent)]
    Measure(#[from] MeasureError),
    /// Writing the GLB failed.
    #[error(transparent)]
    Gltf(#[from] GltfError),
    /// Rendering the preview failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// Encoding a PLY failed.
    #[error(transparent)]
    Ply(#[from] PlyError),
    /// Encoding an OBJ failed.
    #[error(transparent)]
    Obj(#[from] ObjError),
    /// Writing an output file or creating the folder failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An argument is out of range.
    #[error("{field}: {reason}")]
    Argument {
        /// The option (`shot`, `model`).
        field: &'static str,
        /// What was expected.
        reason: String,
    },
}

impl Classify for ReplayError {
    fn class(&self) -> ErrorClass {
        match self {
            ReplayError::Session(e) => e.class(),
            ReplayError::Merge(e) => e.class(),
            ReplayError::Model(e) => e.class(),
            ReplayError::Fit(e) => e.class(),
            ReplayError::Rejected { source, .. } => source.class(),
            ReplayError::Refine(e) => e.class(),
            ReplayError::Encoding(e) => e.class(),
            ReplayError::Measure(e) => e.class(),
            ReplayError::Gltf(e) => e.class(),
            ReplayError::Render(e) => e.class(),
            ReplayError::Ply(e) => e.class(),
            ReplayError::Obj(e) => e.class(),
            ReplayError::Io { source, .. } => match classify_io(source) {
                // An output folder we cannot write is a runtime failure.
                ErrorClass::BadInput if source.kind() != std::io::ErrorKind::AlreadyExists => {
                    ErrorClass::Runtime
                }
                c => c,
            },
            ReplayError::Argument { .. } => ErrorClass::BadInput,
        }
    }
}
