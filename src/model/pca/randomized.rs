//! [`Pca::fit_randomized`]: the Halko-Martinsson-Tropp randomised range
//! finder with power iterations and QR re-orthonormalisation, streaming
//! over row chunks of the source (3 + 2·q passes); memory
//! O((K + D)·(M + p)) `f64` plus one chunk, never K × D.

use super::source::for_each_chunk;
use super::{
    InstanceSource, Pca, PcaError, RELATIVE_EIGEN_TOLERANCE, check_problem, normalise_signs, par,
};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Orthonormal basis of the columns of `a` (thin Q of its QR).
fn orthonormal_columns(a: MatRef<'_, f64>) -> Mat<f64> {
    a.qr().compute_thin_Q()
}

impl Pca {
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
}
