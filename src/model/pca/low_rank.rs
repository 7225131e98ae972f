//! [`LowRankSource`]: seeded synthetic instances x_k = μ + Σ_r c_kr b_r +
//! noise (orthonormal directions b_r, Gaussian coefficients, uniform
//! per-feature noise from a counter-based hash), generated on the fly and
//! the same on every pass: tests, benchmarks and the scaling example.

use super::{InstanceSource, PcaError, par};
use crate::error::ErrorClass;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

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
