//! The error of the instance skeleton and the encodings ([`EncodingError`])
//! and the input checks that raise it (slice lengths, finite positions and
//! features). Its own file so that the instance skeleton and the
//! [`Encoding`](super::encoding::Encoding) abstraction built on it share it
//! without depending on each other.

use crate::body::assets::BodyError;
use crate::body::skeleton::SkeletonError;
use crate::error::{Classify, ErrorClass};
use glam::Vec3;

/// Errors of the instance skeleton and the encodings.
#[derive(Debug, thiserror::Error)]
pub enum EncodingError {
    /// The joint regressor or the template failed.
    #[error(transparent)]
    Body(#[from] BodyError),
    /// Skeleton or skin weights failed.
    #[error(transparent)]
    Skeleton(#[from] SkeletonError),
    /// Two inputs that must agree in length do not.
    #[error("{what}: expected {expected}, found {found}")]
    CountMismatch {
        /// What was counted (`body positions`, `features`, `frames`).
        what: &'static str,
        /// Expected count.
        expected: usize,
        /// Given count.
        found: usize,
    },
    /// A bone frame cannot be built on this mesh (zero-length bone, or the
    /// roll reference parallel to the bone).
    #[error("bone `{bone}`: cannot build its frame: {reason}")]
    DegenerateFrame {
        /// Bone name.
        bone: String,
        /// What degenerated.
        reason: String,
    },
    /// A value is NaN or infinite.
    #[error("{what}: expected finite values, found a NaN or infinity at index {index}")]
    NonFinite {
        /// Which input (`body positions`, `features`).
        what: &'static str,
        /// The first bad index.
        index: usize,
    },
    /// Stored model data (an embedding, an offset regressor, weight lists)
    /// is inconsistent.
    #[error("{source_name}: field `{field}`: {reason}")]
    BadData {
        /// Where the data came from (a file name or `embedding`).
        source_name: String,
        /// The field (`roll_refs[3]`, `offsets.bones[5]`).
        field: String,
        /// What was expected and found.
        reason: String,
    },
    /// A fit (roll references, offset regressor) has no solution.
    #[error("fit of {what}: {reason}")]
    Fit {
        /// What was fitted.
        what: String,
        /// Why it failed.
        reason: String,
    },
}

impl Classify for EncodingError {
    fn class(&self) -> ErrorClass {
        match self {
            EncodingError::Body(e) => e.class(),
            EncodingError::Skeleton(e) => e.class(),
            _ => ErrorClass::BadInput,
        }
    }
}

/// Checks a slice length.
pub(crate) fn check_len(
    what: &'static str,
    expected: usize,
    found: usize,
) -> Result<(), EncodingError> {
    if expected == found {
        Ok(())
    } else {
        Err(EncodingError::CountMismatch {
            what,
            expected,
            found,
        })
    }
}

/// Checks positions for NaN / infinity.
pub(crate) fn check_finite_positions(positions: &[Vec3]) -> Result<(), EncodingError> {
    match positions.iter().position(|p| !p.is_finite()) {
        Some(index) => Err(EncodingError::NonFinite {
            what: "body positions",
            index,
        }),
        None => Ok(()),
    }
}

/// Checks features for NaN / infinity.
pub(crate) fn check_finite_features(features: &[f64]) -> Result<(), EncodingError> {
    match features.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(EncodingError::NonFinite {
            what: "features",
            index,
        }),
        None => Ok(()),
    }
}
