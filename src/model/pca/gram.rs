//! [`Pca::fit`]: exact PCA through the K × K Gram matrix G = Xc Xcᵀ of the
//! centred instances (accumulated in `f64` over column blocks, lower
//! triangle), faer's symmetric eigensolver, components e_i = Xcᵀ u_i / √λ_i
//! and variances λ_i / (K − 1). Holds the instances as `f32` (K·D·4 bytes).

use super::source::read_checked;
use super::{
    CHUNK_ELEMENTS, GRAM_MAX_BYTES, InstanceSource, Pca, PcaError, RELATIVE_EIGEN_TOLERANCE,
    check_problem, normalise_signs, par,
};
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, MatMut, MatRef, Side};
use rayon::prelude::*;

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
}
