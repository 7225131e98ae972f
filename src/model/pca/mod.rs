//! Principal component analysis over encoded instances (paper §2.2,
//! DESIGN.md §5): mean μ, orthonormal components E (D × M), variances
//! (eigenvalues of the sample covariance, i.e. divided by K − 1), synthesis
//! x = μ + Σ χ_i e_i and projection χ = Eᵀ(x − μ).
//!
//! Two fitters read the instances through an [`InstanceSource`] (row `k` is
//! instance `k`, `D` features as `f32`), so no caller has to hold all
//! instances as one `Vec<Vec<f64>>`; every sum is accumulated in `f64`:
//!
//! - [`Pca::fit`]: the K × K Gram matrix of the centred data (K instances ≪ D
//!   dimensions), faer's symmetric eigensolver, components e_i = Xcᵀ u_i / √λ_i.
//!   Holds the instances as `f32` (K·D·4 bytes): for K up to a few thousand.
//! - [`Pca::fit_randomized`]: Halko-Martinsson-Tropp randomised range finder
//!   with power iterations, streaming over row chunks; memory is
//!   O((K + D)·(M + p)) `f64` plus one chunk, never K × D.
//!
//! [`Pca::fit_auto`] picks one ([`PcaMethod::choose`]). Units are those of the
//! features (metres for vertex and bone-local encodings); variances are in
//! units², coefficients χ in units, β = χ / √variance in standard deviations.
//!
//! [`LowRankSource`] is a seeded synthetic low-rank + noise source that
//! generates its rows on the fly (tests, benchmarks, the scaling example).
//!
//! The pieces, one idea per file:
//! - `source`: the [`InstanceSource`] trait, [`InMemorySource`] and the
//!   checked chunked reading both fitters use;
//! - `low_rank`: [`LowRankSource`];
//! - `gram`: [`Pca::fit`];
//! - `randomized`: [`Pca::fit_randomized`];
//! - `method`: [`PcaMethod`] (which fitter for which size) and
//!   [`RandomizedOptions`];
//! - `basis`: a fitted PCA used: its parts, synthesis, projection and the
//!   standard-deviation units;
//! - `model_file`: the PCA's arrays and metadata in a model file.
//!
//! This file: the limits, [`PcaError`], [`Pca`] and the checks and sign
//! convention both fitters share.

mod basis;
mod gram;
mod low_rank;
mod method;
mod model_file;
mod randomized;
mod source;

pub use low_rank::LowRankSource;
pub use method::{PcaMethod, RandomizedOptions};
pub use source::{InMemorySource, InstanceSource};

use crate::error::{Classify, ErrorClass};
use faer::Par;

/// [`PcaMethod::choose`] uses the Gram path up to this many instances.
pub const GRAM_MAX_INSTANCES: usize = 2000;

/// The Gram path holds K × D `f32`; above this many bytes it is refused by
/// [`PcaMethod::choose`] (and by [`Pca::fit`], which would need the memory).
pub const GRAM_MAX_BYTES: usize = 8 << 30;

/// Eigen/singular values at or below this fraction of the largest one are
/// treated as zero: their components are noise of the arithmetic (e.g. the
/// f32 rounding of exactly low-rank data) and are not returned.
pub const RELATIVE_EIGEN_TOLERANCE: f64 = 1e-10;

/// Elements per streamed chunk (f32 read buffer plus its f64 copy: 96 MiB).
const CHUNK_ELEMENTS: usize = 1 << 23;

/// faer parallelism of the dense products (both cores; see docs/model.md for
/// the Seq vs Rayon measurement).
fn par() -> Par {
    Par::rayon(2)
}

/// Why a PCA could not be built or used.
#[derive(Debug, thiserror::Error)]
pub enum PcaError {
    /// Fewer than two instances: no variance to analyse.
    #[error("PCA needs at least 2 instances, got {found}")]
    TooFewInstances {
        /// Instances given.
        found: usize,
    },
    /// Instances of dimension 0.
    #[error("PCA needs instances with at least one feature (dimension is 0)")]
    EmptyDimension,
    /// An instance's length differs from the first instance's.
    #[error("instance {instance}: dimension {found}, expected {expected} (the first instance's)")]
    DimMismatch {
        /// Index of the offending instance.
        instance: usize,
        /// Dimension of instance 0.
        expected: usize,
        /// Its dimension.
        found: usize,
    },
    /// A feature is NaN or infinite.
    #[error("instance {instance}: feature {feature} is {value} (expected a finite number)")]
    NonFinite {
        /// Index of the offending instance.
        instance: usize,
        /// Index of the feature within the instance.
        feature: usize,
        /// The value found.
        value: f64,
    },
    /// `max_components` (or `components`) was 0.
    #[error("the number of components must be at least 1")]
    NoComponents,
    /// A vector of the wrong length was passed to synthesis/projection.
    #[error("{what}: length {found}, expected {expected}")]
    Length {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length found.
        found: usize,
    },
    /// The problem does not fit (overflowing sizes or the Gram memory cap).
    #[error("{instances} instances × {dim} dimensions: {reason}")]
    TooLarge {
        /// Instances.
        instances: usize,
        /// Dimension.
        dim: usize,
        /// What does not fit.
        reason: String,
    },
    /// The instance source failed to deliver rows.
    #[error("instance source, instances {start}..{end}: {reason}")]
    Source {
        /// First instance requested.
        start: usize,
        /// One past the last instance requested.
        end: usize,
        /// What went wrong.
        reason: String,
        /// Whether it is the input's fault or the run's.
        class: ErrorClass,
    },
    /// A dense factorisation failed (should not happen on finite input).
    #[error("{step} failed: {reason}")]
    Numerical {
        /// Which factorisation.
        step: &'static str,
        /// faer's report.
        reason: String,
    },
    /// [`Pca::from_parts`] was given inconsistent parts.
    #[error("PCA parts: `{field}`: {reason}")]
    BadParts {
        /// The offending part.
        field: &'static str,
        /// What was expected.
        reason: String,
    },
}

impl Classify for PcaError {
    fn class(&self) -> ErrorClass {
        match self {
            PcaError::Source { class, .. } => *class,
            PcaError::Numerical { .. } => ErrorClass::Runtime,
            _ => ErrorClass::BadInput,
        }
    }
}

/// A fitted PCA: mean μ (D), components E (D × M, orthonormal columns,
/// ordered by decreasing variance; the largest-magnitude entry of each is
/// positive), variances (eigenvalues of the sample covariance, ÷ (K − 1)).
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    mean: Vec<f64>,
    /// D × M column-major.
    components: Vec<f64>,
    variances: Vec<f64>,
    total_variance: f64,
    instances: usize,
}

/// Validates K, D and the component count; returns (K, D, M).
fn check_problem<S: InstanceSource + ?Sized>(
    source: &S,
    components: usize,
) -> Result<(usize, usize, usize), PcaError> {
    let (k, d) = (source.len(), source.dim());
    if k < 2 {
        return Err(PcaError::TooFewInstances { found: k });
    }
    if d == 0 {
        return Err(PcaError::EmptyDimension);
    }
    if components == 0 {
        return Err(PcaError::NoComponents);
    }
    Ok((k, d, components.min(k - 1).min(d)))
}

/// Flips each column (D rows) so its largest-magnitude entry is positive.
fn normalise_signs(components: &mut [f64], d: usize) {
    for col in components.chunks_exact_mut(d) {
        let pivot = col.iter().copied().fold(
            0.0f64,
            |best, v| if v.abs() > best.abs() { v } else { best },
        );
        if pivot < 0.0 {
            col.iter_mut().for_each(|v| *v = -*v);
        }
    }
}
