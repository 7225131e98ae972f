//! Where the fitters read instances from: the [`InstanceSource`] trait
//! (row `k` is instance `k`, `D` features as `f32`, the same rows on every
//! pass), [`InMemorySource`] (one row-major `f32` buffer), and the chunked
//! reading both fitters use (every value checked finite, each chunk handed
//! on as a row-major `f64` matrix, optionally centred on the mean).

use super::{CHUNK_ELEMENTS, PcaError};
use crate::error::ErrorClass;
use faer::MatRef;
use rayon::prelude::*;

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

/// Reads consecutive chunks, checks every value is finite and hands each
/// chunk to `f` as a row-major f64 matrix (centred on `mean` when given).
pub(super) fn for_each_chunk<S: InstanceSource + ?Sized>(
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
pub(super) fn read_checked<S: InstanceSource + ?Sized>(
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
