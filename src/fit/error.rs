//! Errors of the model fit.

use crate::error::{Classify, ErrorClass};
use crate::model::encoding::EncodingError;

/// Why a fit could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The scan has no points.
    #[error("fit input `scan.positions`: the cloud is empty; expected a merged booth cloud")]
    EmptyCloud,
    /// The scan has no normals, or not one per point.
    #[error(
        "fit input `scan.normals`: {found} normals for {points} points; expected one unit normal per point (merge the views with normals)"
    )]
    NoNormals {
        /// Points in the cloud.
        points: usize,
        /// Normals given (0 when absent).
        found: usize,
    },
    /// A coordinate or normal is NaN or infinite.
    #[error("fit input `{field}[{index}]`: expected finite values, found a NaN or infinity")]
    NonFinite {
        /// `scan.positions` or `scan.normals`.
        field: &'static str,
        /// First bad index.
        index: usize,
    },
    /// The model's parts disagree in size.
    #[error("fit model: {what}: expected {expected}, found {found}")]
    ModelMismatch {
        /// What was counted (`pca.dim vs encoding.dim`, `triangles`…).
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Found count.
        found: usize,
    },
    /// An option is outside its domain.
    #[error("fit option `{field}`: expected {expected}, got {got}")]
    Option {
        /// The option (`stages[2].max_dist`).
        field: String,
        /// What is accepted.
        expected: &'static str,
        /// What was given.
        got: String,
    },
    /// The model could not be evaluated (a degenerate skeleton); the
    /// encoding's message.
    #[error("fit model evaluation: {reason}")]
    Model {
        /// The encoding error's message.
        reason: String,
    },
    /// The fit ended far from the scan: not a standing person, or not in
    /// the booth frame.
    #[error(
        "fit did not converge to anything plausible: {reason} (is the cloud a person standing in the booth, world frame, +Y up?)"
    )]
    Implausible {
        /// What was measured against which bound.
        reason: String,
    },
    /// Every fit tried failed a plausibility check ([`crate::fit::check`]);
    /// [`crate::fit::fit_body_inspect`] returns the best of them.
    #[error(
        "the fit was refused after {attempts} tries: {reason} (check that the cloud is one person standing in the booth, world frame, +Y up, floor at y = 0, and that every camera saw them)"
    )]
    Rejected {
        /// The failed checks of the best fit, in the operator's words.
        reason: String,
        /// Fits tried.
        attempts: usize,
    },
}

impl From<EncodingError> for FitError {
    fn from(e: EncodingError) -> Self {
        FitError::Model {
            reason: e.to_string(),
        }
    }
}

impl Classify for FitError {
    fn class(&self) -> ErrorClass {
        // Every case is a property of the cloud, the model file or the
        // options the user gave; none is an I/O failure.
        ErrorClass::BadInput
    }
}
