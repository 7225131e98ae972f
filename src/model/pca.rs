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

use crate::error::{Classify, ErrorClass};
use crate::model::file::{ModelFile, ModelFileError, ModelFileWriter};
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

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

/// A provider of instance rows: `len()` instances of `dim()` features each.
///
/// Fitters call [`read_chunk`](InstanceSource::read_chunk) with consecutive
/// row ranges, possibly several times over (the randomised fitter makes
/// 3 + 2·power_iterations passes), so a source must return the same rows
/// every time.
pub trait InstanceSource {
    /// Number of instances K.
    fn len(&self) -> usize;
    /// Whether there are no instances.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Features per instance D.
    fn dim(&self) -> usize;
    /// Writes instances `start .. start + rows` into `out` (row-major,
    /// `out.len() == rows * dim()`). Errors as [`PcaError::Source`].
    fn read_chunk(&mut self, start: usize, rows: usize, out: &mut [f32]) -> Result<(), PcaError>;
}

/// Instances held in memory as one row-major `f32` buffer.
#[derive(Debug, Clone)]
pub struct InMemorySource {
    dim: usize,
    data: Vec<f32>,
}

impl InMemorySource {
    /// Wraps a row-major buffer of `data.len() / dim` instances.
    pub fn new(dim: usize, data: Vec<f32>) -> Result<Self, PcaError> {
        if dim == 0 {
            return Err(PcaError::EmptyDimension);
        }
        if !data.len().is_multiple_of(dim) {
            return Err(PcaError::Length {
                what: "in-memory instance buffer (a multiple of the dimension)",
                expected: (data.len() / dim + 1) * dim,
                found: data.len(),
            });
        }
        Ok(InMemorySource { dim, data })
    }

    /// Copies instances given as rows; every row must have the first one's
    /// length ([`PcaError::DimMismatch`] names the first that does not).
    pub fn from_rows<R: AsRef<[f32]>>(rows: &[R]) -> Result<Self, PcaError> {
        Self::collect(rows.iter().map(|r| r.as_ref().iter().copied()))
    }

    /// Like [`from_rows`](Self::from_rows) for `f64` rows (stored as `f32`).
    pub fn from_rows_f64<R: AsRef<[f64]>>(rows: &[R]) -> Result<Self, PcaError> {
        Self::collect(rows.iter().map(|r| r.as_ref().iter().map(|&x| x as f32)))
    }

    fn collect<I: ExactSizeIterator<Item = f32>>(
        rows: impl Iterator<Item = I>,
    ) -> Result<Self, PcaError> {
        let mut dim = None;
        let mut data = Vec::new();
        for (instance, row) in rows.enumerate() {
            let expected = *dim.get_or_insert(row.len());
            if row.len() != expected {
                return Err(PcaError::DimMismatch {
                    instance,
                    expected,
                    found: row.len(),
                });
            }
            data.extend(row);
        }
        Self::new(dim.unwrap_or(0), data)
    }

    /// Instance `k` (panics on an index past the end: caller's bug).
    pub fn row(&self, k: usize) -> &[f32] {
        &self.data[k * self.dim..(k + 1) * self.dim]
    }
}

impl InstanceSource for InMemorySource {
    fn len(&self) -> usize {
        self.data.len() / self.dim
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn read_chunk(&mut self, start: usize, rows: usize, out: &mut [f32]) -> Result<(), PcaError> {
        let range = start
            .checked_add(rows)
            .filter(|&end| end <= self.len())
            .map(|end| start * self.dim..end * self.dim)
            .ok_or_else(|| PcaError::Source {
                start,
                end: start.saturating_add(rows),
                reason: format!("past the last instance ({})", self.len()),
                class: ErrorClass::BadInput,
            })?;
        let src = &self.data[range];
        if out.len() != src.len() {
            return Err(PcaError::Length {
                what: "read_chunk output buffer",
                expected: src.len(),
                found: out.len(),
            });
        }
        out.copy_from_slice(src);
        Ok(())
    }
}

/// Seeded synthetic instances: x_k = μ + Σ_r c_kr b_r + noise, with
/// orthonormal directions b_r (columns of [`basis`](Self::basis)),
/// coefficients c_kr ~ N(0, std_devs[r]²) and uniform noise of standard
/// deviation `noise_std` per feature. Rows are generated on the fly, the
/// same every pass, so 10,000 × 120,000 instances need no 4.8 GB buffer.
#[derive(Debug, Clone)]
pub struct LowRankSource {
    instances: usize,
    dim: usize,
    mean: Vec<f32>,
    /// D × R, column-major.
    basis: Vec<f32>,
    std_devs: Vec<f64>,
    noise_std: f64,
    seed: u64,
}

impl LowRankSource {
    /// A source of `instances` rows of `dim` features with one direction per
    /// entry of `std_devs` (needs `std_devs.len() ≤ dim`).
    pub fn new(
        instances: usize,
        dim: usize,
        std_devs: &[f64],
        noise_std: f64,
        seed: u64,
    ) -> Result<Self, PcaError> {
        let rank = std_devs.len();
        if dim == 0 {
            return Err(PcaError::EmptyDimension);
        }
        if rank > dim {
            return Err(PcaError::Length {
                what: "LowRankSource std_devs (at most the dimension)",
                expected: dim,
                found: rank,
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mean: Vec<f32> = (0..dim).map(|_| StandardNormal.sample(&mut rng)).collect();
        let gauss = Mat::<f64>::from_fn(dim, rank, |_, _| StandardNormal.sample(&mut rng));
        let q = gauss.as_ref().qr().compute_thin_Q();
        let mut basis = Vec::with_capacity(dim * rank);
        for r in 0..rank {
            basis.extend(q.col(r).iter().map(|&v| v as f32));
        }
        Ok(LowRankSource {
            instances,
            dim,
            mean,
            basis,
            std_devs: std_devs.to_vec(),
            noise_std,
            seed,
        })
    }

    /// The orthonormal directions, D × R column-major (`f32`, so orthonormal
    /// to ~1e-7).
    pub fn basis(&self) -> &[f32] {
        &self.basis
    }

    /// The population mean μ (the sample mean differs by sampling error).
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }

    /// The coefficients c_k of instance `k` (deterministic in seed and k).
    pub fn coefficients(&self, k: usize) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x5EED_C0EF_F1C1_E575);
        rng.set_stream(k as u64);
        self.std_devs
            .iter()
            .map(|&s| {
                let z: f64 = StandardNormal.sample(&mut rng);
                (s * z) as f32
            })
            .collect()
    }
}

/// splitmix64: a counter-based hash for per-feature noise.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl InstanceSource for LowRankSource {
    fn len(&self) -> usize {
        self.instances
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn read_chunk(&mut self, start: usize, rows: usize, out: &mut [f32]) -> Result<(), PcaError> {
        let d = self.dim;
        let rank = self.std_devs.len();
        if start.saturating_add(rows) > self.instances {
            return Err(PcaError::Source {
                start,
                end: start.saturating_add(rows),
                reason: format!("past the last instance ({})", self.instances),
                class: ErrorClass::BadInput,
            });
        }
        if out.len() != rows * d {
            return Err(PcaError::Length {
                what: "read_chunk output buffer",
                expected: rows * d,
                found: out.len(),
            });
        }
        // out (row-major rows × D) is column-major D × rows: basis · coeffs.
        let mut coeffs = Vec::with_capacity(rank * rows);
        for k in start..start + rows {
            coeffs.extend(self.coefficients(k));
        }
        let c = MatRef::from_column_major_slice(&coeffs, rank, rows);
        let b = MatRef::from_column_major_slice(&self.basis, d, rank);
        let mut o = MatMut::from_column_major_slice_mut(out, d, rows);
        if rank == 0 {
            o.fill(0.0);
        } else {
            matmul(o.as_mut(), Accum::Replace, b, c, 1.0f32, par());
        }
        // Uniform noise on [-√3 σ, √3 σ] has standard deviation σ.
        let amp = (3.0f64.sqrt() * self.noise_std) as f32;
        let seed = splitmix64(self.seed);
        out.par_chunks_mut(d).enumerate().for_each(|(r, row)| {
            let base = ((start + r) as u64).wrapping_mul(d as u64);
            for (j, (x, &m)) in row.iter_mut().zip(&self.mean).enumerate() {
                let h = splitmix64(seed ^ base.wrapping_add(j as u64));
                let u = (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32) * 2.0 - 1.0;
                *x += m + amp * u;
            }
        });
        Ok(())
    }
}

/// Options of the randomised fitter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RandomizedOptions {
    /// Extra sample directions p beyond the M components (10 is usual).
    pub oversampling: usize,
    /// Power iterations q (each costs two passes; 2 suffices on a decaying spectrum).
    pub power_iterations: usize,
    /// Seed of the Gaussian test matrix.
    pub seed: u64,
}

impl Default for RandomizedOptions {
    fn default() -> Self {
        RandomizedOptions {
            oversampling: 10,
            power_iterations: 2,
            seed: 0,
        }
    }
}

/// How a PCA is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcaMethod {
    /// Exact, through the K × K Gram matrix ([`Pca::fit`]).
    Gram,
    /// Randomised and streaming ([`Pca::fit_randomized`]).
    Randomized(RandomizedOptions),
}

impl PcaMethod {
    /// Gram for at most [`GRAM_MAX_INSTANCES`] instances whose `f32` copy
    /// fits in [`GRAM_MAX_BYTES`]; randomised (default options, `seed`) above.
    pub fn choose(instances: usize, dim: usize, seed: u64) -> PcaMethod {
        let bytes = instances.checked_mul(dim).and_then(|n| n.checked_mul(4));
        if instances <= GRAM_MAX_INSTANCES && bytes.is_some_and(|b| b <= GRAM_MAX_BYTES) {
            PcaMethod::Gram
        } else {
            PcaMethod::Randomized(RandomizedOptions {
                seed,
                ..RandomizedOptions::default()
            })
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

/// Reads consecutive chunks, checks every value is finite and hands each
/// chunk to `f` as a row-major f64 matrix (centred on `mean` when given).
fn for_each_chunk<S: InstanceSource + ?Sized>(
    source: &mut S,
    mean: Option<&[f64]>,
    mut f: impl FnMut(usize, MatRef<'_, f64>),
) -> Result<(), PcaError> {
    let (k, d) = (source.len(), source.dim());
    let rows = (CHUNK_ELEMENTS / d).clamp(1, k.max(1));
    let mut buf32 = vec![0f32; rows * d];
    let mut buf64 = vec![0f64; rows * d];
    let mut start = 0;
    while start < k {
        let n = rows.min(k - start);
        read_checked(source, start, n, &mut buf32[..n * d])?;
        let b64 = &mut buf64[..n * d];
        match mean {
            Some(mu) => b64
                .par_chunks_mut(d)
                .zip(buf32.par_chunks(d))
                .for_each(|(o, i)| {
                    for ((o, &x), &m) in o.iter_mut().zip(i).zip(mu) {
                        *o = f64::from(x) - m;
                    }
                }),
            None => b64
                .par_iter_mut()
                .zip(buf32.par_iter())
                .for_each(|(o, &x)| *o = f64::from(x)),
        }
        f(start, MatRef::from_row_major_slice(b64, n, d));
        start += n;
    }
    Ok(())
}

/// `source.read_chunk` plus the finite check naming instance and feature.
fn read_checked<S: InstanceSource + ?Sized>(
    source: &mut S,
    start: usize,
    rows: usize,
    out: &mut [f32],
) -> Result<(), PcaError> {
    let d = source.dim();
    source.read_chunk(start, rows, out)?;
    if let Some(bad) = out.iter().position(|v| !v.is_finite()) {
        return Err(PcaError::NonFinite {
            instance: start + bad / d,
            feature: bad % d,
            value: f64::from(out[bad]),
        });
    }
    Ok(())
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

/// Orthonormal basis of the columns of `a` (thin Q of its QR).
fn orthonormal_columns(a: MatRef<'_, f64>) -> Mat<f64> {
    a.qr().compute_thin_Q()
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

impl Pca {
    /// Exact PCA through the K × K Gram matrix G = Xc Xcᵀ of the centred
    /// instances: G = U Λ Uᵀ, e_i = Xcᵀ u_i / √λ_i, variance_i = λ_i / (K − 1).
    /// Returns min(max_components, K − 1, D) components, fewer when the data's
    /// rank is lower (see [`RELATIVE_EIGEN_TOLERANCE`]). Holds the instances
    /// as `f32` (K·D·4 bytes, capped at [`GRAM_MAX_BYTES`]).
    pub fn fit<S: InstanceSource + ?Sized>(
        source: &mut S,
        max_components: usize,
    ) -> Result<Pca, PcaError> {
        let (k, d, m_max) = check_problem(source, max_components)?;
        let elements = k
            .checked_mul(d)
            .filter(|n| n.checked_mul(4).is_some_and(|b| b <= GRAM_MAX_BYTES))
            .ok_or_else(|| PcaError::TooLarge {
                instances: k,
                dim: d,
                reason: format!(
                    "the Gram path holds all instances as f32 and is capped at {GRAM_MAX_BYTES} bytes; \
                     use Pca::fit_randomized"
                ),
            })?;
        let mut data = vec![0f32; elements];
        let rows = (CHUNK_ELEMENTS / d).max(1);
        let mut start = 0;
        while start < k {
            let n = rows.min(k - start);
            read_checked(source, start, n, &mut data[start * d..(start + n) * d])?;
            start += n;
        }
        let mut mean = vec![0f64; d];
        for row in data.chunks_exact(d) {
            for (m, &x) in mean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        mean.iter_mut().for_each(|m| *m /= k as f64);

        // Column blocks of the centred data, K × B row-major f64.
        let bcols = (CHUNK_ELEMENTS / k).clamp(1, d);
        let mut block = vec![0f64; k * bcols];
        let fill = |block: &mut [f64], j0: usize, b: usize| {
            block
                .par_chunks_mut(b)
                .zip(data.par_chunks(d))
                .for_each(|(o, row)| {
                    for ((o, &x), &m) in o.iter_mut().zip(&row[j0..j0 + b]).zip(&mean[j0..j0 + b]) {
                        *o = f64::from(x) - m;
                    }
                });
        };
        let mut gram = Mat::<f64>::zeros(k, k);
        for j0 in (0..d).step_by(bcols) {
            let b = bcols.min(d - j0);
            fill(&mut block[..k * b], j0, b);
            let a = MatRef::from_row_major_slice(&block[..k * b], k, b);
            triangular::matmul(
                gram.as_mut(),
                BlockStructure::TriangularLower,
                Accum::Add,
                a,
                BlockStructure::Rectangular,
                a.transpose(),
                BlockStructure::Rectangular,
                1.0,
                par(),
            );
        }
        let total_variance = (0..k).map(|i| gram[(i, i)]).sum::<f64>() / (k - 1) as f64;
        let eig =
            gram.as_ref()
                .self_adjoint_eigen(Side::Lower)
                .map_err(|e| PcaError::Numerical {
                    step: "Gram eigendecomposition",
                    reason: format!("{e:?}"),
                })?;
        let s = eig.S().column_vector();
        let u = eig.U();
        // Ascending order: the largest eigenvalues are last.
        let lambda_max = s[k - 1].max(0.0);
        let kept: Vec<usize> = (0..k)
            .rev()
            .take(m_max)
            .take_while(|&i| s[i] > RELATIVE_EIGEN_TOLERANCE * lambda_max && s[i] > 0.0)
            .collect();
        let m = kept.len();
        let w = Mat::<f64>::from_fn(k, m, |r, c| u[(r, kept[c])] / s[kept[c]].sqrt());
        let mut components = vec![0f64; d * m];
        if m > 0 {
            let mut e = MatMut::from_column_major_slice_mut(&mut components, d, m);
            for j0 in (0..d).step_by(bcols) {
                let b = bcols.min(d - j0);
                fill(&mut block[..k * b], j0, b);
                let a = MatRef::from_row_major_slice(&block[..k * b], k, b);
                matmul(
                    e.as_mut().subrows_mut(j0, b),
                    Accum::Replace,
                    a.transpose(),
                    w.as_ref(),
                    1.0,
                    par(),
                );
            }
        }
        normalise_signs(&mut components, d);
        let variances = kept.iter().map(|&i| s[i] / (k - 1) as f64).collect();
        Ok(Pca {
            mean,
            components,
            variances,
            total_variance,
            instances: k,
        })
    }

    /// Randomised PCA (Halko, Martinsson & Tropp 2011, algorithm 4.4 with
    /// QR re-orthonormalisation), streaming over row chunks of the source:
    /// Y = Xc Ω (Ω Gaussian D × l, l = M + oversampling), then
    /// `power_iterations` × (Z = orth(Xcᵀ Q), Q = orth(Xc Z)), then the thin
    /// SVD of Bᵀ = Xcᵀ Q gives the components (its left singular vectors)
    /// and variances σ² / (K − 1). 3 + 2·q passes over the source; memory
    /// O((K + D)·l) plus one chunk. Returns at most min(components, K − 1, D).
    pub fn fit_randomized<S: InstanceSource + ?Sized>(
        source: &mut S,
        components: usize,
        oversampling: usize,
        power_iterations: usize,
        seed: u64,
    ) -> Result<Pca, PcaError> {
        let (k, d, m_max) = check_problem(source, components)?;
        let l = (m_max + oversampling).min(k).min(d);
        let too_large = || PcaError::TooLarge {
            instances: k,
            dim: d,
            reason: format!("{l} sample directions overflow the address space"),
        };
        d.checked_mul(l)
            .and_then(|n| n.checked_mul(8))
            .ok_or_else(too_large)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let omega = Mat::<f64>::from_fn(d, l, |_, _| StandardNormal.sample(&mut rng));

        // Pass 1: the mean and Y = X Ω together; then Y − 1 (μᵀ Ω) = Xc Ω.
        let mut mean = vec![0f64; d];
        let mut y = Mat::<f64>::zeros(k, l);
        for_each_chunk(source, None, |start, c| {
            for r in 0..c.nrows() {
                for (m, &x) in mean.iter_mut().zip(c.row(r).iter()) {
                    *m += x;
                }
            }
            matmul(
                y.as_mut().subrows_mut(start, c.nrows()),
                Accum::Replace,
                c,
                omega.as_ref(),
                1.0,
                par(),
            );
        })?;
        mean.iter_mut().for_each(|m| *m /= k as f64);
        let mu = MatRef::from_column_major_slice(&mean, d, 1);
        let mut mu_omega = Mat::<f64>::zeros(1, l);
        matmul(
            mu_omega.as_mut(),
            Accum::Replace,
            mu.transpose(),
            omega.as_ref(),
            1.0,
            par(),
        );
        drop(omega);
        for c in 0..l {
            for r in 0..k {
                y[(r, c)] -= mu_omega[(0, c)];
            }
        }
        let mut q = orthonormal_columns(y.as_ref());

        for _ in 0..power_iterations {
            let mut z = Mat::<f64>::zeros(d, l);
            for_each_chunk(source, Some(&mean), |start, c| {
                let qs = q.as_ref().subrows(start, c.nrows());
                matmul(z.as_mut(), Accum::Add, c.transpose(), qs, 1.0, par());
            })?;
            let z = orthonormal_columns(z.as_ref());
            for_each_chunk(source, Some(&mean), |start, c| {
                matmul(
                    y.as_mut().subrows_mut(start, c.nrows()),
                    Accum::Replace,
                    c,
                    z.as_ref(),
                    1.0,
                    par(),
                );
            })?;
            q = orthonormal_columns(y.as_ref());
        }

        // Bᵀ = Xcᵀ Q (D × l) and ‖Xc‖²_F for the total variance.
        let mut bt = Mat::<f64>::zeros(d, l);
        let mut sum_sq = 0.0;
        for_each_chunk(source, Some(&mean), |start, c| {
            let qs = q.as_ref().subrows(start, c.nrows());
            matmul(bt.as_mut(), Accum::Add, c.transpose(), qs, 1.0, par());
            for r in 0..c.nrows() {
                sum_sq += c.row(r).iter().map(|v| v * v).sum::<f64>();
            }
        })?;
        let svd = bt.as_ref().thin_svd().map_err(|e| PcaError::Numerical {
            step: "thin SVD of the projected data",
            reason: format!("{e:?}"),
        })?;
        let s = svd.S().column_vector();
        let u = svd.U();
        let sigma_max = if l > 0 { s[0] } else { 0.0 };
        let m = (0..m_max.min(l))
            .take_while(|&i| {
                s[i] > 0.0 && s[i] * s[i] > RELATIVE_EIGEN_TOLERANCE * sigma_max * sigma_max
            })
            .count();
        let mut comps = Vec::with_capacity(d * m);
        for i in 0..m {
            comps.extend(u.col(i).iter().copied());
        }
        normalise_signs(&mut comps, d);
        Ok(Pca {
            mean,
            components: comps,
            variances: (0..m).map(|i| s[i] * s[i] / (k - 1) as f64).collect(),
            total_variance: sum_sq / (k - 1) as f64,
            instances: k,
        })
    }

    /// Fits with `method`.
    pub fn fit_with<S: InstanceSource + ?Sized>(
        source: &mut S,
        max_components: usize,
        method: PcaMethod,
    ) -> Result<Pca, PcaError> {
        match method {
            PcaMethod::Gram => Pca::fit(source, max_components),
            PcaMethod::Randomized(o) => Pca::fit_randomized(
                source,
                max_components,
                o.oversampling,
                o.power_iterations,
                o.seed,
            ),
        }
    }

    /// Fits with the method [`PcaMethod::choose`] picks for the source's
    /// size, and returns which it was.
    pub fn fit_auto<S: InstanceSource + ?Sized>(
        source: &mut S,
        max_components: usize,
        seed: u64,
    ) -> Result<(Pca, PcaMethod), PcaError> {
        let method = PcaMethod::choose(source.len(), source.dim(), seed);
        Ok((Pca::fit_with(source, max_components, method)?, method))
    }

    /// Rebuilds a PCA from stored parts (e.g. a model file): `mean` (D),
    /// `components` (D × M column-major), `variances` (M, non-increasing,
    /// ≥ 0), `total_variance` (≥ Σ variances up to rounding), `instances` (K).
    pub fn from_parts(
        mean: Vec<f64>,
        components: Vec<f64>,
        variances: Vec<f64>,
        total_variance: f64,
        instances: usize,
    ) -> Result<Pca, PcaError> {
        let bad = |field, reason: String| Err(PcaError::BadParts { field, reason });
        let d = mean.len();
        if d == 0 {
            return bad("mean", "is empty".into());
        }
        if Some(components.len()) != variances.len().checked_mul(d) {
            return bad(
                "components",
                format!(
                    "has {} values, expected dimension {d} × {} components",
                    components.len(),
                    variances.len()
                ),
            );
        }
        for (field, v) in [
            ("mean", &mean),
            ("components", &components),
            ("variances", &variances),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return bad(field, format!("value {i} is {} (expected finite)", v[i]));
            }
        }
        if variances.iter().any(|&v| v < 0.0) || variances.windows(2).any(|w| w[1] > w[0]) {
            return bad(
                "variances",
                "must be non-negative and non-increasing".into(),
            );
        }
        if !(total_variance.is_finite() && total_variance >= 0.0) {
            return bad("total_variance", format!("{total_variance} (expected ≥ 0)"));
        }
        Ok(Pca {
            mean,
            components,
            variances,
            total_variance,
            instances,
        })
    }

    /// Feature dimension D.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }
    /// Number of components M.
    pub fn n_components(&self) -> usize {
        self.variances.len()
    }
    /// Instances the model was built from (K).
    pub fn instances(&self) -> usize {
        self.instances
    }
    /// The mean μ (D).
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
    /// Component i (D values, unit length). Panics if `i ≥ M` (caller's bug).
    pub fn component(&self, i: usize) -> &[f64] {
        &self.components[i * self.dim()..(i + 1) * self.dim()]
    }
    /// All components, D × M column-major.
    pub fn components(&self) -> &[f64] {
        &self.components
    }
    /// Variance along each component (units²), non-increasing.
    pub fn variances(&self) -> &[f64] {
        &self.variances
    }
    /// Standard deviation along each component (units).
    pub fn std_devs(&self) -> Vec<f64> {
        self.variances.iter().map(|v| v.sqrt()).collect()
    }
    /// Total variance of the data (trace of the sample covariance, units²).
    pub fn total_variance(&self) -> f64 {
        self.total_variance
    }
    /// Each component's variance / the total variance.
    pub fn explained_variance_ratio(&self) -> Vec<f64> {
        self.variances
            .iter()
            .map(|v| {
                if self.total_variance > 0.0 {
                    v / self.total_variance
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// x = μ + Σ χ_i e_i. `coeffs` may be shorter than M (missing χ are 0).
    pub fn synthesize(&self, coeffs: &[f64]) -> Result<Vec<f64>, PcaError> {
        if coeffs.len() > self.n_components() {
            return Err(PcaError::Length {
                what: "synthesis coefficients (at most the component count)",
                expected: self.n_components(),
                found: coeffs.len(),
            });
        }
        let mut x = self.mean.clone();
        for (i, &c) in coeffs.iter().enumerate() {
            for (xj, &e) in x.iter_mut().zip(self.component(i)) {
                *xj += c * e;
            }
        }
        Ok(x)
    }

    /// χ = Eᵀ (x − μ) (M coefficients, units).
    pub fn project(&self, x: &[f64]) -> Result<Vec<f64>, PcaError> {
        if x.len() != self.dim() {
            return Err(PcaError::Length {
                what: "projected instance",
                expected: self.dim(),
                found: x.len(),
            });
        }
        Ok((0..self.n_components())
            .map(|i| {
                self.component(i)
                    .iter()
                    .zip(x.iter().zip(&self.mean))
                    .map(|(e, (xj, m))| e * (xj - m))
                    .sum()
            })
            .collect())
    }

    /// χ → β = χ / √variance (standard deviations). Components of zero
    /// variance give β = 0.
    pub fn to_std_units(&self, chi: &[f64]) -> Vec<f64> {
        chi.iter()
            .zip(&self.variances)
            .map(|(c, v)| if *v > 0.0 { c / v.sqrt() } else { 0.0 })
            .collect()
    }

    /// β (standard deviations) → χ = β √variance.
    pub fn from_std_units(&self, beta: &[f64]) -> Vec<f64> {
        beta.iter()
            .zip(&self.variances)
            .map(|(b, v)| b * v.sqrt())
            .collect()
    }

    /// Synthesis from coefficients in standard deviations β.
    pub fn synthesize_std(&self, beta: &[f64]) -> Result<Vec<f64>, PcaError> {
        if beta.len() > self.n_components() {
            return Err(PcaError::Length {
                what: "synthesis coefficients in standard deviations",
                expected: self.n_components(),
                found: beta.len(),
            });
        }
        self.synthesize(&self.from_std_units(beta))
    }

    /// Stores the PCA in a model file: arrays `pca_mean` (f64, [D]),
    /// `pca_components` (f64, [M, D]: row i is component i), `pca_variances`
    /// (f64, [M]), `pca_total_variance` (f64, []) and metadata
    /// `pca` = {components, instances}.
    pub fn write_to(&self, writer: &mut ModelFileWriter) -> Result<(), ModelFileError> {
        let (d, m) = (self.dim(), self.n_components());
        writer.add_array("pca_mean", &[d], &self.mean)?;
        writer.add_array("pca_components", &[m, d], &self.components)?;
        writer.add_array("pca_variances", &[m], &self.variances)?;
        // An array, not JSON, so that the value round-trips bit-exactly.
        writer.add_array("pca_total_variance", &[], &[self.total_variance])?;
        writer.set_metadata(
            "pca",
            serde_json::json!({
                "components": m,
                "instances": self.instances,
            }),
        );
        Ok(())
    }

    /// Reads a PCA stored by [`write_to`](Self::write_to), checking shapes.
    pub fn read_from(file: &ModelFile) -> Result<Pca, ModelFileError> {
        let header_err = |field: &str, reason: String| ModelFileError::Header {
            file: file.path().to_path_buf(),
            field: field.to_string(),
            reason,
        };
        let meta = file
            .metadata()
            .get("pca")
            .ok_or_else(|| header_err("metadata.pca", "missing (not a PCA model)".into()))?;
        let instances = meta
            .get("instances")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| header_err("metadata.pca.instances", "expected an integer".into()))?;
        let total_variance = file.array_f64("pca_total_variance")?.data;
        let total_variance = match total_variance[..] {
            [t] => t,
            _ => {
                return Err(header_err(
                    "pca_total_variance.shape",
                    format!("{} values, expected a scalar", total_variance.len()),
                ));
            }
        };
        let mean = file.array_f64("pca_mean")?;
        let comps = file.array_f64("pca_components")?;
        let vars = file.array_f64("pca_variances")?;
        let d = mean.data.len();
        let m = vars.data.len();
        if comps.shape != [m, d] {
            return Err(header_err(
                "pca_components.shape",
                format!("{:?}, expected [{m}, {d}] (variances × mean)", comps.shape),
            ));
        }
        Pca::from_parts(
            mean.data,
            comps.data,
            vars.data,
            total_variance,
            instances as usize,
        )
        .map_err(|e| header_err("pca arrays", e.to_string()))
    }

    /// Projection to coefficients in standard deviations β.
    pub fn project_std(&self, x: &[f64]) -> Result<Vec<f64>, PcaError> {
        Ok(self.to_std_units(&self.project(x)?))
    }
}
